// libFuzzer target: the capture-file reader (drivers::parse_pcap: classic pcap and pcapng, every
// link type it reads), which `lidar-hil-replay` runs on files from other tools. Property beyond
// "no crash": any bytes give a PcapFile or a std::runtime_error naming the problem, nothing else;
// and every frame read holds no more than the input did.
#include <cstdlib>
#include <stdexcept>

#include "drivers/recording/capture.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const lidar_hil::drivers::PcapFile f = lidar_hil::drivers::parse_pcap({data, size}, "input");
    std::size_t bytes = 0;
    for (const lidar_hil::drivers::CapturedFrame& frame : f.frames) bytes += frame.payload.size();
    if (bytes > size) std::abort();
  } catch (const std::runtime_error&) {
    // a bad file, named: what the reader must do
  }
  return 0;
}

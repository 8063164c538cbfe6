// Encode and decode throughput of sample blocks on each link, in samples/s on one core (Google
// Benchmark). The issue asks for far above 10 000 samples/s and aims at >= 50 M samples/s
// decode. With --json it prints one JSON object per line (DESIGN.md); the CRC-32C case compares
// the SSE4.2 path with the portable slicing-by-8 path and carries both figures and their ratio.
//
//   protocols_bench [--json] [Google Benchmark flags]
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#include "bench/benchmark_main.hpp"
#include "protocols/body_codec.hpp"
#include "protocols/can_link.hpp"
#include "protocols/ccsds.hpp"
#include "protocols/crc.hpp"
#include "protocols/quantization.hpp"
#include "protocols/test_messages.hpp"
#include "protocols/usb_framing.hpp"

namespace lidar_hil::bench_protocols {
namespace {

using namespace lidar_hil::protocols;

constexpr std::uint32_t kScanSamples = 10000;

// A 100 x 100 Table-1 scan of flat ground 500 m below, with noise (fixed seed).
const std::vector<SampleCode>& scan() {
  static const std::vector<SampleCode> s = [] {
    const ScanHeader h = examples::scan_header();
    const CompactScanContext ctx = CompactScanContext::from(h);
    std::mt19937_64 rng(99);
    std::normal_distribution<double> noise(0.0, 0.02);
    std::uniform_int_distribution<int> dev(-2, 2);
    std::vector<SampleCode> v(kScanSamples);
    for (std::uint32_t k = 0; k < kScanSamples; ++k) {
      const double t = ctx.nominal_theta_code(k) * h.quantization.angle_lsb_rad;
      const double p = ctx.nominal_phi_code(k) * h.quantization.angle_lsb_rad;
      v[k] = sample_to_code(500.0 / (std::cos(t) * std::cos(p)) + noise(rng), t, p, 0.5,
                            static_cast<std::uint8_t>(k % 50 == 0 ? kFlagNoReturn : 0),
                            h.quantization);
      v[k].theta += dev(rng);
      v[k].phi += dev(rng);
    }
    return v;
  }();
  return s;
}

Message block_message(std::uint32_t first, std::size_t count) {
  SampleBlock b;
  b.scan_id = 7;
  b.first_sample_index = first;
  b.count = static_cast<std::uint16_t>(count);
  for (std::size_t i = 0; i < count; ++i) b.samples[i] = scan()[first + i];
  Message m;
  m.body = b;
  return m;
}

void BM_udp_encode(benchmark::State& state) {
  const Message m = block_message(0, kUdpSamplesPerBlock);
  std::vector<std::uint8_t> out(kMaxDatagramBytes);
  for (auto _ : state) {
    std::size_t n = 0;
    benchmark::DoNotOptimize(encode_datagram(m, out, n));
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(kUdpSamplesPerBlock));
}

void BM_udp_decode(benchmark::State& state) {
  const Message m = block_message(0, kUdpSamplesPerBlock);
  std::vector<std::uint8_t> d(kMaxDatagramBytes);
  std::size_t n = 0;
  (void)encode_datagram(m, d, n);
  Message out;
  out.body = SampleBlock{};
  for (auto _ : state) {
    benchmark::DoNotOptimize(decode_datagram({d.data(), n}, out));
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(kUdpSamplesPerBlock));
}

void BM_usb_encode(benchmark::State& state) {
  const Message m = block_message(0, kUsbSamplesPerBlock);
  std::vector<std::uint8_t> out(kUsbMaxFrameBytes);
  for (auto _ : state) {
    std::size_t n = 0;
    benchmark::DoNotOptimize(encode_usb_frame(m, out, n));
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(kUsbSamplesPerBlock));
}

// A whole scan's frames in 16 KB transfers, pushed through the deframer.
void BM_usb_decode(benchmark::State& state) {
  std::vector<std::uint8_t> stream;
  std::vector<std::uint8_t> frame(kUsbMaxFrameBytes);
  for (std::uint32_t k = 0; k < kScanSamples; k += kUsbSamplesPerBlock) {
    const Message m =
        block_message(k, std::min<std::size_t>(kUsbSamplesPerBlock, kScanSamples - k));
    std::size_t n = 0;
    (void)encode_usb_frame(m, frame, n);
    stream.insert(stream.end(), frame.begin(), frame.begin() + static_cast<long>(n));
  }
  UsbDeframer d;
  Message out;
  out.body = SampleBlock{};
  constexpr std::size_t kTransfer = 16384;
  for (auto _ : state) {
    d.reset();
    std::size_t samples = 0;
    for (std::size_t off = 0; off < stream.size(); off += kTransfer) {
      std::span<const std::uint8_t> in(stream.data() + off,
                                       std::min(kTransfer, stream.size() - off));
      while (!in.empty()) {
        in = in.subspan(d.push(in));
        while (d.poll(out) == DecodeStatus::kOk) samples += std::get<SampleBlock>(out.body).count;
      }
    }
    if (samples != kScanSamples) state.SkipWithError("lost samples");
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * kScanSamples));
}

void BM_canfd_encode(benchmark::State& state) {
  std::vector<Message> blocks;
  for (std::uint32_t k = 0; k < kScanSamples; k += kCanFdSamplesPerFrame) {
    blocks.push_back(
        block_message(k, std::min<std::size_t>(kCanFdSamplesPerFrame, kScanSamples - k)));
  }
  CanFrame f;
  for (auto _ : state) {
    std::uint8_t seq = 0;
    for (const Message& m : blocks) {
      benchmark::DoNotOptimize(encode_canfd_sample_frame(std::get<SampleBlock>(m.body), seq++, f));
      benchmark::DoNotOptimize(f.data.data());
    }
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * kScanSamples));
}

void BM_canfd_decode(benchmark::State& state) {
  std::vector<CanFrame> frames;
  std::uint8_t seq = 0;
  for (std::uint32_t k = 0; k < kScanSamples; k += kCanFdSamplesPerFrame) {
    const Message m =
        block_message(k, std::min<std::size_t>(kCanFdSamplesPerFrame, kScanSamples - k));
    CanFrame f;
    (void)encode_canfd_sample_frame(std::get<SampleBlock>(m.body), seq++, f);
    frames.push_back(f);
  }
  Message out;
  out.body = SampleBlock{};
  for (auto _ : state) {
    for (const CanFrame& f : frames) benchmark::DoNotOptimize(decode_canfd_sample_frame(f, out));
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * kScanSamples));
}

void BM_can_classic_encode(benchmark::State& state) {
  const CompactScanContext ctx = CompactScanContext::from(examples::scan_header());
  const auto& s = scan();
  CanFrame f;
  for (auto _ : state) {
    for (std::uint32_t k = 0; k < kScanSamples; k += 2) {
      benchmark::DoNotOptimize(encode_compact_sample_frame(ctx, k, std::span(s.data() + k, 2), f));
      benchmark::DoNotOptimize(f.data.data());
    }
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * kScanSamples));
}

void BM_can_classic_decode(benchmark::State& state) {
  const CompactScanContext ctx = CompactScanContext::from(examples::scan_header());
  const auto& s = scan();
  std::vector<CanFrame> frames(kScanSamples / 2);
  for (std::uint32_t k = 0; k < kScanSamples; k += 2) {
    (void)encode_compact_sample_frame(ctx, k, std::span(s.data() + k, 2), frames[k / 2]);
  }
  CompactSampleDecoder dec;
  Message out;
  out.body = SampleBlock{};
  for (auto _ : state) {
    dec.start_scan(ctx);
    for (const CanFrame& f : frames) benchmark::DoNotOptimize(dec.decode(f, out));
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * kScanSamples));
}

void BM_quantize_samples(benchmark::State& state) {
  const SampleQuantization q;
  std::vector<double> r(kScanSamples);
  for (std::uint32_t k = 0; k < kScanSamples; ++k) r[k] = 500.0 + 0.001 * k;
  std::vector<SampleCode> out(kScanSamples);
  for (auto _ : state) {
    for (std::uint32_t k = 0; k < kScanSamples; ++k) {
      out[k] = sample_to_code(r[k], 0.01, -0.02, 0.5, 0, q);
    }
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * kScanSamples));
}

void BM_crc32c(benchmark::State& state) {
  const bool hardware = state.range(0) != 0;
  if (hardware && !crc32c_hardware_available()) {
    state.SkipWithError("no SSE4.2");
    return;
  }
  std::vector<std::uint8_t> data(1466);
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = static_cast<std::uint8_t>(i * 131);
  for (auto _ : state) {
    benchmark::DoNotOptimize(hardware ? crc32c(data)
                                      : crc32c_finish(crc32c_update_portable(kCrc32cInit, data)));
  }
  state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(data.size()));
}

BENCHMARK(BM_udp_encode);
BENCHMARK(BM_udp_decode);
BENCHMARK(BM_usb_encode);
BENCHMARK(BM_usb_decode);
BENCHMARK(BM_canfd_encode);
BENCHMARK(BM_canfd_decode);
BENCHMARK(BM_can_classic_encode);
BENCHMARK(BM_can_classic_decode);
BENCHMARK(BM_quantize_samples);
BENCHMARK(BM_crc32c)->Arg(1)->Arg(0);

constexpr double kDecodeTarget = 50e6;  // samples/s

class JsonLines : public benchmark::BenchmarkReporter {
 public:
  bool ReportContext(const Context&) override { return true; }
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& run : runs) {
      const std::string name = run.benchmark_name();
      if (run.error_occurred) {
        std::printf("{\"bench\": \"protocols\", \"case\": \"%s\", \"error\": \"%s\"}\n",
                    name.c_str(), run.error_message.c_str());
        continue;
      }
      if (name.rfind("BM_crc32c", 0) == 0) {
        const double bps = run.counters.at("bytes_per_second").value;
        crc_[name == "BM_crc32c/1" ? "hardware" : "portable"] = bps;
        if (crc_.size() == 2) {
          std::printf(
              "{\"bench\": \"protocols\", \"case\": \"crc32c_1466_bytes\", \"metric\": "
              "\"throughput\", \"value\": %.4g, \"unit\": \"bytes/s\", \"hardware\": %.4g, "
              "\"portable\": %.4g, \"ratio\": %.2f}\n",
              crc_["hardware"], crc_["hardware"], crc_["portable"],
              crc_["hardware"] / crc_["portable"]);
        }
        continue;
      }
      const double rate = run.counters.at("items_per_second").value;
      const bool decode = name.find("decode") != std::string::npos;
      std::printf(
          "{\"bench\": \"protocols\", \"case\": \"%s\", \"metric\": \"throughput\", \"value\": "
          "%.4g, \"unit\": \"samples/s\", \"iterations\": %lld%s}\n",
          name.substr(3).c_str(), rate, static_cast<long long>(run.iterations),
          decode ? (rate >= kDecodeTarget ? ", \"target\": 5e7, \"meets_target\": true"
                                          : ", \"target\": 5e7, \"meets_target\": false")
                 : "");
    }
  }

 private:
  std::map<std::string, double> crc_;
};

}  // namespace
}  // namespace lidar_hil::bench_protocols

int main(int argc, char** argv) {
  lidar_hil::bench_protocols::JsonLines reporter;
  return lidar_hil::bench::run_benchmarks(argc, argv, reporter);
}

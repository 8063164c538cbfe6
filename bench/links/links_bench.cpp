// Link benchmarks (issue 5): for each link, the sustained rate of sample frames with zero loss
// (the sender honours back-pressure; a run counts only if every frame arrived, in order), the
// one-way latency p50/p99 of a message at a light load, CPU per message, a two-second run at
// exactly the target (10 000 samples/s) that must lose nothing, and on the CAN links the bus
// load at 10 000 samples/s against the protocol's bus-load arithmetic.
//
//   links_bench [--json] [--vm] [--case NAME]... [--repeat N]
// --vm adds vcan (classic, FD) and USB (FunctionFS gadget through dummy_hcd); those need the
// VM rig's kernel and every figure then carries "environment": "under emulation".
// Samples per frame follow the protocol's packing: 2 per classic CAN frame, 7 per 64-byte CAN FD
// frame; 8 bytes per sample on UDP (1024-byte datagrams: 128) and USB (4096-byte messages: 512).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <sys/resource.h>

#include "drivers/link/loopback_link.hpp"
#include "drivers/socketcan/socketcan_link.hpp"
#include "drivers/udp/udp_link.hpp"
#include "drivers/usb/usb_device_link.hpp"
#include "drivers/usb/usb_gadget.hpp"
#include "drivers/usb/usb_host_link.hpp"
#include "protocols/bus_load.hpp"

namespace {

using namespace lidar_hil::drivers;
namespace proto = lidar_hil::protocols;

bool g_json = false;
std::string g_env = "host";
std::string g_run;  // ", \"run\": k" when --repeat runs the cases more than once

void emit(const std::string& bench, const std::string& c, const std::string& metric, double value,
          const std::string& unit, const std::string& extra = "") {
  if (g_json) {
    std::printf(
        "{\"bench\": \"%s\", \"case\": \"%s\", \"metric\": \"%s\", \"value\": %.6g, \"unit\": "
        "\"%s\", "
        "\"environment\": \"%s\"%s%s}\n",
        bench.c_str(), c.c_str(), metric.c_str(), value, unit.c_str(), g_env.c_str(), g_run.c_str(),
        extra.c_str());
  } else {
    std::printf("%-10s %-22s %-28s %14.4g %s\n", bench.c_str(), c.c_str(), metric.c_str(), value,
                unit.c_str());
  }
  std::fflush(stdout);
}

struct Pair {
  std::unique_ptr<Link> a;
  std::unique_ptr<Link> b;
  std::function<void()> teardown;
  LoopbackLink* loopback = nullptr;
};

struct Case {
  std::string name;
  std::function<Pair()> make;
  std::uint32_t id = 0;
  std::uint32_t flags = 0;
  std::size_t payload = 8;
  std::size_t samples_per_frame = 1;
  std::size_t frames = 20'000;
  bool can = false;
  bool fd = false;
  bool loopback_bus = false;
  bool kernel_drops =
      false;  // no back-pressure across the kernel (UDP, SocketCAN): pace to find the rate
  CanBitRates rates{};
};

// Frame contents: the sequence number, then bytes that vary with it (CAN stuffing depends on them).
void fill(std::vector<std::uint8_t>& p, std::uint32_t seq) {
  for (std::size_t i = 0; i < p.size(); ++i)
    p[i] = static_cast<std::uint8_t>(seq * 2654435761U >> (i % 24));
  std::memcpy(p.data(), &seq, 4);
}

double cpu_s() {
  rusage r{};
  getrusage(RUSAGE_SELF, &r);
  return static_cast<double>(r.ru_utime.tv_sec + r.ru_stime.tv_sec) +
         static_cast<double>(r.ru_utime.tv_usec + r.ru_stime.tv_usec) * 1e-6;
}

// Pacing and back-pressure. A paced sender releases frames in blocks: every frame due by the end
// of the current tick, then one sleep to the next tick (the bridge releases sample blocks the
// same way). Sleeping before every frame costs a wake-up per frame, which under emulation (a
// timer interrupt and a context switch of an emulated CPU: 50-200 us) is most of the frame
// period at 5 000 frames/s and was why paced vcan runs missed their rate inside the VM.
// A sender answered would_block/queue_full waits kBackPressureWait instead of spinning on
// yield(), which in a 2-vCPU guest took the CPU the receiving thread needed to drain the queue.
constexpr std::chrono::microseconds kPacingTick{1'000};
constexpr double kTargetSamplesPerS = 10'000.0;  // issue 5: every link, zero loss
constexpr std::chrono::microseconds kBackPressureWait{100};

// Sends `n` frames as fast as back-pressure allows (or paced at `rate_fps` > 0); the receiver
// thread checks order. Returns received count; fills latency samples [us] when paced.
struct RunResult {
  std::size_t sent = 0;
  std::size_t received = 0;
  std::uint64_t dropped = 0;
  double elapsed_s = 0.0;
  double cpu_s = 0.0;
  std::vector<double> latency_us;
  bool in_order = true;
  std::uint64_t rx_waits = 0;     // wait_readable calls of the receiving thread
  std::uint64_t tx_sleeps = 0;    // pacing sleeps of the sender
  std::uint64_t tx_refusals = 0;  // send() answers would_block / queue_full
};

// Send times by sequence number: the receiver looks its frame up (works for 8-byte frames too).
std::vector<std::atomic<std::int64_t>> g_sent_at(1 << 17);

RunResult run(const Case& c, Pair& p, std::size_t n, double rate_fps) {
  RunResult r;
  std::atomic<bool> stop{false};
  std::thread rx([&] {
    std::vector<std::uint8_t> buf(65536);
    ReceivedFrame f;
    std::uint32_t expect = 0;
    auto last = std::chrono::steady_clock::now();
    while (r.received < n && !stop) {
      if (p.b->receive(buf, f) == LinkStatus::ok) {
        const std::int64_t now = realtime_now_ns();
        std::uint32_t seq = 0;
        std::memcpy(&seq, buf.data(), 4);
        if (seq != expect) r.in_order = false;
        expect = seq + 1;
        if (rate_fps > 0 && seq < g_sent_at.size()) {
          r.latency_us.push_back(static_cast<double>(now - g_sent_at[seq].load()) * 1e-3);
        }
        ++r.received;
        last = std::chrono::steady_clock::now();
      } else {
        ++r.rx_waits;
        static_cast<void>(p.b->wait_readable(std::chrono::milliseconds(5)));
        if (std::chrono::steady_clock::now() - last > std::chrono::seconds(3)) break;
      }
    }
  });
  std::vector<std::uint8_t> payload(c.payload);
  const double c0 = cpu_s();
  const auto t0 = std::chrono::steady_clock::now();
  for (std::uint32_t i = 0; i < n; ++i) {
    if (rate_fps > 0) {
      const auto due = t0 + std::chrono::nanoseconds(static_cast<std::int64_t>(1e9 * i / rate_fps));
      const auto now = std::chrono::steady_clock::now();
      if (due > now) {
        // Sleep to the first tick boundary at or after this frame's time; the frames due by then
        // go out together.
        const auto ticks = (due - t0 + kPacingTick - std::chrono::nanoseconds(1)) / kPacingTick;
        std::this_thread::sleep_until(t0 + ticks * kPacingTick);
        ++r.tx_sleeps;
      }
    }
    fill(payload, i);
    for (;;) {
      if (i < g_sent_at.size()) g_sent_at[i] = realtime_now_ns();
      const LinkStatus s = p.a->send(Frame{c.id, c.flags, payload});
      if (s == LinkStatus::ok) break;
      if (s != LinkStatus::would_block && s != LinkStatus::queue_full) {
        std::fprintf(stderr, "links_bench %s: send: %s\n", c.name.c_str(),
                     std::string(to_string(s)).c_str());
        stop = true;
        rx.join();
        return r;
      }
      ++r.tx_refusals;
      std::this_thread::sleep_for(kBackPressureWait);
    }
    ++r.sent;
  }
  rx.join();
  r.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.cpu_s = cpu_s() - c0;
  r.dropped = p.b->counters().dropped;
  return r;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

void bench_case(const Case& c) {
  double max_fps = 0.0;
  {
    Pair p = c.make();
    RunResult r = run(c, p, c.frames, 0.0);
    bool zero_loss = r.received == c.frames && r.dropped == 0 && r.in_order;
    double fps = static_cast<double>(r.received) / r.elapsed_s;
    const double cpu_saturated =
        r.cpu_s / static_cast<double>(std::max<std::size_t>(r.received, 1)) * 1e6;
    if (p.teardown) p.teardown();
    if (c.kernel_drops) {
      // The kernel drops what the receiver's socket cannot hold, and the sender is not told, so
      // an unpaced run may measure loss, not the rate (and, sharing the CPUs with the reader,
      // may run slower than a paced one). Pace as well: from 1 000 frames/s up by factors of
      // 1.5 while a run of half a second (at least 1 000 frames) loses nothing and the sender
      // keeps the pace; the figure is the best zero-loss rate of both ways.
      if (!zero_loss) {
        emit("links", c.name, "unpaced_rate_with_loss", static_cast<double>(r.sent) / r.elapsed_s,
             "frames/s", ", \"lost\": " + std::to_string(r.sent - r.received));
        fps = 0.0;
      }
      // A step counts when one of two attempts passes: one stall of the emulated CPUs (the host
      // runs other jobs) must not end the search; the target itself is checked apart, below,
      // by a longer run at exactly 10 000 samples/s.
      std::string stop_reason = "reached the ramp's end";
      double stop_rate = 0.0;
      int failed_attempts = 0;
      for (double rate = 1'000.0; rate < 2.0e6; rate *= 1.5) {
        const auto n = static_cast<std::size_t>(std::clamp(rate * 0.5, 1'000.0, 100'000.0));
        bool passed = false;
        for (int attempt = 0; attempt < 2 && !passed; ++attempt) {
          Pair q = c.make();
          const RunResult t = run(c, q, n, rate);
          if (q.teardown) q.teardown();
          const double achieved = static_cast<double>(t.received) / t.elapsed_s;
          stop_reason = t.dropped != 0          ? "kernel dropped frames (receive queue full)"
                        : t.received != n       ? "frames missing"
                        : !t.in_order           ? "frames out of order"
                        : achieved < 0.9 * rate ? "sender could not keep the pace"
                                                : "";
          passed = stop_reason.empty();
          if (passed) {
            fps = std::max(fps, achieved);
          } else {
            ++failed_attempts;
          }
        }
        if (!passed) {
          stop_rate = rate;
          break;
        }
      }
      emit("links", c.name, "paced_ramp_stop_rate", stop_rate, "frames/s",
           ", \"reason\": \"" + stop_reason +
               "\", \"failed_attempts\": " + std::to_string(failed_attempts));
      zero_loss = fps > 0.0;
    }
    max_fps = fps;
    emit("links", c.name, "zero_loss", zero_loss ? 1.0 : 0.0, "bool");
    emit("links", c.name, "max_sustained_frames", fps, "frames/s");
    emit("links", c.name, "max_sustained_samples", fps * static_cast<double>(c.samples_per_frame),
         "samples/s",
         ", \"target\": 10000, \"ratio_to_target\": " +
             std::to_string(fps * static_cast<double>(c.samples_per_frame) / 10000.0));
    emit("links", c.name, "cpu_per_message_saturated", cpu_saturated, "us/message",
         ", \"note\": \"send + receive, both ends in one process, unpaced sender retrying on "
         "back-pressure\"");
  }
  {
    // Latency and CPU at a light, paced load, so that no queue builds up: 1 000 frames/s, or
    // half the link's zero-loss rate if that is lower (USB under emulation); 1 000 frames.
    Pair p = c.make();
    const double rate = std::min(1'000.0, 0.5 * max_fps);
    const RunResult r = run(c, p, 1'000, rate);
    const std::string load = ", \"load_frames_per_s\": " + std::to_string(rate);
    emit("links", c.name, "latency_p50", percentile(r.latency_us, 0.5), "us", load);
    emit("links", c.name, "latency_p99", percentile(r.latency_us, 0.99), "us", load);
    emit("links", c.name, "cpu_per_message",
         r.cpu_s / static_cast<double>(std::max<std::size_t>(r.received, 1)) * 1e6, "us/message",
         load + ", \"note\": \"send + receive, both ends in one process, paced\"");
    if (p.teardown) p.teardown();
  }
  {
    // The target itself: 10 000 samples/s for two seconds (at least 200 frames), paced in blocks
    // as the bridge sends them. On the CAN links the same run gives the bus load: measured on
    // the loopback's virtual bus (busy time / elapsed), or from the frames vcan carried (the
    // exact bit count of each / elapsed), against the protocol's arithmetic for the same bytes
    // and its worst case.
    Pair p = c.make();
    const double fps = kTargetSamplesPerS / static_cast<double>(c.samples_per_frame);
    const auto n = std::max<std::size_t>(200, static_cast<std::size_t>(2.0 * fps));
    const std::int64_t busy0 = p.loopback != nullptr ? p.loopback->bus_stats().busy_ns : 0;
    const RunResult r = run(c, p, n, fps);
    const bool target_met = r.received == n && r.dropped == 0 && r.in_order;
    const double achieved_samples =
        static_cast<double>(r.received * c.samples_per_frame) / r.elapsed_s;
    emit("links", c.name, "zero_loss_at_10000_samples_per_s", target_met ? 1.0 : 0.0, "bool",
         ", \"frames_sent\": " + std::to_string(r.sent) + ", \"frames_received\": " +
             std::to_string(r.received) + ", \"kernel_dropped\": " + std::to_string(r.dropped) +
             ", \"achieved_samples_per_s\": " + std::to_string(achieved_samples) +
             ", \"receiver_waits_per_frame\": " +
             std::to_string(static_cast<double>(r.rx_waits) / static_cast<double>(n)) +
             ", \"sender_sleeps_per_frame\": " +
             std::to_string(static_cast<double>(r.tx_sleeps) / static_cast<double>(n)) +
             ", \"sender_refusals\": " + std::to_string(r.tx_refusals));
    emit("links", c.name, "cpu_per_message_at_10000_samples_per_s",
         r.cpu_s / static_cast<double>(std::max<std::size_t>(r.received, 1)) * 1e6, "us/message",
         ", \"note\": \"send + receive, both ends in one process, paced in 1 ms blocks\"");
    if (c.can) {
      double protocol_exact_s = 0.0;
      std::uint64_t protocol_bits = 0;
      std::vector<std::uint8_t> payload(c.payload);
      for (std::uint32_t i = 0; i < n; ++i) {
        fill(payload, i);  // the same bytes the run sent
        proto::CanFrame f;
        f.id = c.id;
        f.fd = c.fd;
        f.brs = c.fd;
        f.len = static_cast<std::uint8_t>(c.payload);
        std::copy(payload.begin(), payload.end(), f.data.begin());
        const proto::CanFrameBits bits = proto::frame_bits(f);
        protocol_exact_s +=
            proto::duration_s(bits, f.brs, c.rates.nominal_bit_rate_bps, c.rates.data_bit_rate_bps);
        protocol_bits += bits.total();
      }
      emit("bus_load", c.name, "bits_per_frame_protocol_exact",
           static_cast<double>(protocol_bits) / static_cast<double>(n), "bits",
           ", \"protocol_worst_case\": " +
               std::to_string(proto::worst_case_frame_bits(c.payload, c.fd, false).total()));
      const double measured =
          p.loopback != nullptr
              ? static_cast<double>(p.loopback->bus_stats().busy_ns - busy0) * 1e-9 / r.elapsed_s
              : protocol_exact_s * static_cast<double>(r.received) / static_cast<double>(n) /
                    r.elapsed_s;
      const double protocol_worst_s =
          static_cast<double>(n) *
          proto::duration_s(proto::worst_case_frame_bits(c.payload, c.fd, false), c.fd,
                            c.rates.nominal_bit_rate_bps, c.rates.data_bit_rate_bps);
      const double offered_s = static_cast<double>(n) / fps;
      const double offered_exact = protocol_exact_s / offered_s;
      emit("bus_load", c.name, "at_10000_samples_per_s_measured", measured, "fraction",
           ", \"protocol_exact\": " + std::to_string(offered_exact) +
               ", \"ratio\": " + std::to_string(measured / offered_exact) +
               ", \"protocol_worst_case\": " + std::to_string(protocol_worst_s / offered_s) +
               ", \"frames\": " + std::to_string(r.received) +
               ", \"achieved_samples_per_s\": " + std::to_string(achieved_samples));
    }
    if (p.teardown) p.teardown();
  }
}

Case loopback_case(std::string name, BusModel bus, std::size_t payload, std::size_t spf,
                   double nominal, double data, std::uint32_t id, std::uint32_t flags,
                   std::size_t frames) {
  Case c;
  c.name = std::move(name);
  c.payload = payload;
  c.samples_per_frame = spf;
  c.frames = frames;
  c.id = id;
  c.flags = flags;
  c.can = bus != BusModel::none;
  c.fd = bus == BusModel::can_fd;
  c.loopback_bus = c.can;
  c.rates = CanBitRates{nominal, data};
  c.make = [bus, payload, nominal, data] {
    LoopbackConfig cfg;
    cfg.capacity = 256;
    cfg.max_payload_bytes = std::max<std::size_t>(payload, 8);
    cfg.bus = bus;
    cfg.rates = CanBitRates{nominal, data};
    LoopbackPair lp = make_loopback_pair(cfg);
    Pair p;
    p.loopback = lp.a.get();
    p.a = std::move(lp.a);
    p.b = std::move(lp.b);
    return p;
  };
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  bool vm = false;
  std::vector<std::string> only;
  int repeat = 1;
  const char* usage =
      "usage: links_bench [--json] [--vm] [--case NAME]... [--repeat N]\n"
      "  --vm      add vcan0 (classic, FD) and USB through dummy_hcd (inside the VM rig)\n"
      "  --case    run only the named cases (loopback, loopback_can_1M, loopback_canfd_1M_5M,\n"
      "            udp_127.0.0.1, vcan_classic, vcan_fd, usb_dummy_hcd; and, only when named,\n"
      "            vcan_classic_recvmsg: vcan_classic with one recvmsg per frame)\n"
      "  --repeat  run every case N times (1 to 100), each figure tagged with its run\n";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--json") {
      g_json = true;
    } else if (a == "--vm") {
      vm = true;
    } else if (a == "--case" && i + 1 < argc) {
      only.emplace_back(argv[++i]);
    } else if (a == "--repeat" && i + 1 < argc) {
      char* end = nullptr;
      const long v = std::strtol(argv[++i], &end, 10);
      if (end == argv[i] || *end != '\0' || v < 1 || v > 100) {
        std::fprintf(stderr, "links_bench: --repeat must be 1 to 100, got '%s'\n%s", argv[i],
                     usage);
        return 2;
      }
      repeat = static_cast<int>(v);
    } else {
      std::fprintf(stderr, "links_bench: unknown or incomplete argument '%s'\n%s", a.c_str(),
                   usage);
      return 2;
    }
  }
  if (vm) g_env = "under emulation";
  // Under emulation everything runs 20-50 times slower: smaller unpaced runs keep the VM rig short.
  const std::size_t big = vm ? 10'000 : 50'000;
  std::vector<Case> cases;
  cases.push_back(loopback_case("loopback", BusModel::none, 1024, 128, 1, 1, 0, 0, big));
  cases.push_back(
      loopback_case("loopback_can_1M", BusModel::classic_can, 8, 2, 1e6, 1e6, 0x123, 0, 8'000));
  cases.push_back(loopback_case("loopback_canfd_1M_5M", BusModel::can_fd, 64, 7, 1e6, 5e6, 0x123,
                                kFrameCanFd | kFrameBitRateSwitch, 8'000));
  {
    Case c;
    c.name = "udp_127.0.0.1";
    c.payload = 1024;
    c.samples_per_frame = 128;
    c.frames = big;
    c.kernel_drops = true;
    c.make = [] {
      UdpLinkConfig cfg;
      cfg.receive_buffer_bytes = 4 << 20;
      auto a = std::make_unique<UdpLink>(cfg);
      auto b = std::make_unique<UdpLink>(cfg);
      a->set_peer_port(b->local_port());
      b->set_peer_port(a->local_port());
      Pair p;
      p.a = std::move(a);
      p.b = std::move(b);
      return p;
    };
    cases.push_back(c);
  }
  if (vm) {
    // vcan_classic_recvmsg: the classic case with one recvmsg per frame (receive_batch 1), to
    // set the recvmmsg batching against it inside the same run.
    for (const auto& [fd, batch] :
         {std::pair{false, std::size_t{16}}, std::pair{true, std::size_t{16}},
          std::pair{false, std::size_t{1}}}) {
      Case c;
      c.name = fd ? "vcan_fd" : (batch == 1 ? "vcan_classic_recvmsg" : "vcan_classic");
      c.can = true;
      c.fd = fd;
      c.id = 0x123;
      c.flags = fd ? (kFrameCanFd | kFrameBitRateSwitch) : 0U;
      c.payload = fd ? 64 : 8;
      c.samples_per_frame = fd ? 7 : 2;
      c.frames = 20'000;
      c.kernel_drops = true;
      c.rates = fd ? CanBitRates{1e6, 5e6} : CanBitRates{1e6, 1e6};
      c.make = [fd, batch] {
        SocketCanConfig cfg;
        cfg.interface = "vcan0";
        cfg.fd = fd;
        cfg.receive_batch = batch;
        // 4 MB (the kernel doubles it): ~5 000 classic frames, a second at the target rate, for a
        // reader descheduled under emulation while the unpaced sender runs at full speed.
        cfg.receive_buffer_bytes = 4 << 20;
        Pair p;
        p.a = std::make_unique<SocketCanLink>(cfg);
        p.b = std::make_unique<SocketCanLink>(cfg);
        return p;
      };
      cases.push_back(c);
    }
    Case c;
    c.name = "usb_dummy_hcd";
    c.payload = 4096;
    c.samples_per_frame = 512;
    c.frames = 5'000;
    c.make = [] {
      auto gadget = std::make_shared<UsbGadget>(UsbGadgetConfig{});
      UsbDeviceConfig dc;
      dc.ffs_mount = gadget->ffs_mount();
      dc.max_payload_bytes = 4096;  // the case's payload, twice the ICD's largest frame
      auto device = std::make_unique<UsbDeviceLink>(dc);
      gadget->bind();
      UsbHostConfig hc;
      hc.max_payload_bytes = dc.max_payload_bytes;
      auto host = std::make_unique<UsbHostLink>(hc);
      static_cast<void>(device->wait_enabled(std::chrono::seconds(5)));
      Pair p;
      p.a = std::move(device);  // the lidar streams samples to the flight computer
      p.b = std::move(host);
      Link* a = p.a.get();
      Link* b = p.b.get();
      p.teardown = [gadget, a, b] {
        b->close();
        a->close();
      };
      return p;
    };
    cases.push_back(c);
  }
  // Opt-in cases (a comparison for the report, not needed in every CI run): only when named.
  const std::vector<std::string> opt_in = {"vcan_classic_recvmsg"};
  auto selected = [&](const Case& c) {
    if (only.empty()) return std::find(opt_in.begin(), opt_in.end(), c.name) == opt_in.end();
    return std::find(only.begin(), only.end(), c.name) != only.end();
  };
  for (const std::string& name : only) {
    if (std::none_of(cases.begin(), cases.end(), [&](const Case& c) { return c.name == name; })) {
      std::fprintf(stderr, "links_bench: no case '%s'%s\n%s", name.c_str(),
                   vm ? "" : " (vcan and USB cases need --vm)", usage);
      return 2;
    }
  }
  try {
    for (int run_index = 0; run_index < repeat; ++run_index) {
      if (repeat > 1) g_run = ", \"run\": " + std::to_string(run_index + 1);
      for (const Case& c : cases) {
        if (selected(c)) bench_case(c);
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "links_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}

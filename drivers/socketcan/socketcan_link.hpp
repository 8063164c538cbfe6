// A link over a Linux SocketCAN raw socket (a real controller, or vcan/vxcan in tests).
//
// - Classic CAN and CAN FD (CAN_RAW_FD_FRAMES; the interface must have mtu 72 for FD).
// - Receive filters: (id, mask) pairs given to the kernel (CAN_RAW_FILTER); frames that do not
//   pass never reach this socket. No filter: everything.
// - Our own frames are not looped back to this socket (CAN_RAW_RECV_OWN_MSGS off).
// - Kernel receive timestamps (SO_TIMESTAMPNS); kernel receive-queue overflow counted in
//   `dropped` (SO_RXQ_OVFL).
// - Frames are read from the kernel in batches (recvmmsg, `receive_batch` at a time) and handed
//   out one per receive(): a reader that fell behind catches up with one system call per batch
//   instead of one per frame. wait_readable() answers true while a batch is not used up.
// - Error frames: the kernel passes those whose class (CAN_ERR_* bits of the id) meets
//   `error_mask` (CAN_RAW_ERR_FILTER); each is counted in `errors` and in stats(), remembered
//   (last_error_class()), and, with `deliver_error_frames`, returned with kFrameErrorReport, the
//   class as id and the 8 error bytes (linux/can/error.h) as payload.
// - A full transmit queue (ENOBUFS: the controller's queue or its qdisc cannot take more; EAGAIN:
//   the socket's send buffer is full): send() answers would_block and arms a back-off, `backoff`
//   at first and doubling with every refusal in a row up to `max_backoff`; a send that goes
//   through resets it. Sends inside the back-off answer would_block at once without a system
//   call, so a sender that retries in a loop never spins on the kernel. Counted in
//   `backpressure` and stats().
// - Bus-off (an error frame with CAN_ERR_BUSOFF, read by receive()): sends answer would_block
//   without a system call for `bus_off_backoff`, then probe the controller again (with the
//   queue back-off above if it still refuses). The bus-off state lasts until an error frame with
//   CAN_ERR_RESTARTED arrives or a data frame is received (a controller in bus-off receives
//   nothing). The link learns of error frames only by reading: the receiving side must run.
// - The interface going down (ENETDOWN) is reported as closed: CAN has no peer to lose, the
//   medium itself is what goes away.
// Thread use: one sending and one receiving thread may run at once (they take separate locks);
// close() must not race them.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "drivers/link/link.hpp"

namespace lidar_hil::drivers {

struct CanFilter {
  std::uint32_t id = 0;
  std::uint32_t mask = 0;  // bits of the id that must match; include CAN_EFF_FLAG to tell 11/29 bit
  bool extended = false;   // the filter is for 29-bit ids
};

struct SocketCanConfig {
  std::string interface = "vcan0";
  bool fd = false;  // accept and send CAN FD frames (payload up to 64)
  std::vector<CanFilter> filters;
  bool deliver_error_frames = false;
  // CAN_ERR_* classes to receive (linux/can/error.h; within CAN_ERR_MASK); 0: none.
  std::uint32_t error_mask = 0x1FFFFFFFU;
  std::chrono::microseconds backoff{500};              // first back-off after ENOBUFS/EAGAIN, > 0
  std::chrono::microseconds max_backoff{32'000};       // longest (doubling) back-off, >= backoff
  std::chrono::microseconds bus_off_backoff{100'000};  // sends held after a bus-off report, > 0
  int receive_buffer_bytes = 0;  // [bytes] SO_RCVBUF(FORCE); 0 keeps the kernel default
  // Frames taken from the kernel per recvmmsg call, 1 to 64 (1: one recvmsg per frame).
  std::size_t receive_batch = 16;
};

// What the link saw of the bus and of its transmit path (beyond LinkCounters).
struct SocketCanStats {
  std::uint64_t error_frames = 0;       // error frames received (each also counted in `errors`)
  std::uint64_t bus_off_reports = 0;    // of them with CAN_ERR_BUSOFF
  std::uint64_t restarted_reports = 0;  // of them with CAN_ERR_RESTARTED
  std::uint64_t receive_calls = 0;      // recvmmsg system calls made (each up to receive_batch)
  std::uint64_t send_calls = 0;         // send system calls made
  std::uint64_t tx_no_buffer = 0;    // of them refused with ENOBUFS (controller queue/qdisc full)
  std::uint64_t tx_would_block = 0;  // of them refused with EAGAIN (socket send buffer full)
  std::uint64_t tx_held = 0;         // send() answered would_block inside a back-off, no call made
  bool bus_off = false;              // a bus-off was reported and not yet cleared
  std::chrono::microseconds next_backoff{0};  // the back-off the next refusal arms
};

class SocketCanLink final : public Link {
 public:
  // Throws std::system_error naming what failed (no AF_CAN in this kernel, no such interface,
  // FD not supported), std::invalid_argument for a bad config field.
  explicit SocketCanLink(const SocketCanConfig& config);
  ~SocketCanLink() override;

  [[nodiscard]] LinkStatus send(const Frame& frame) override;
  [[nodiscard]] LinkStatus receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) override;
  [[nodiscard]] bool wait_readable(std::chrono::nanoseconds timeout) override;
  [[nodiscard]] LinkCounters counters() const override;
  [[nodiscard]] std::size_t max_payload_bytes() const override;
  void close() override;

  // The CAN_ERR_* class bits of the last error frame seen (0: none).
  [[nodiscard]] std::uint32_t last_error_class() const;
  [[nodiscard]] SocketCanStats stats() const;
  [[nodiscard]] int native_handle() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Brings a network interface up or down (SIOCSIFFLAGS; needs CAP_NET_ADMIN). Throws
// std::system_error naming the interface.
void set_interface_up(const std::string& interface, bool up);

}  // namespace lidar_hil::drivers

#include "drivers/socketcan/socketcan_link.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <mutex>
#include <poll.h>
#include <stdexcept>
#include <string>
#include <unistd.h>

#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <system_error>

namespace lidar_hil::drivers {

namespace {
constexpr std::int64_t kNsPerS = 1'000'000'000;
constexpr std::size_t kControlBytes = 256;
constexpr std::size_t kClassicMax = CAN_MAX_DLEN;
constexpr std::size_t kFdMax = CANFD_MAX_DLEN;
constexpr std::size_t kMaxReceiveBatch = 64;

bool valid_fd_length(std::size_t n) {
  return n <= 8 || n == 12 || n == 16 || n == 20 || n == 24 || n == 32 || n == 48 || n == 64;
}
}  // namespace

struct SocketCanLink::Impl {
  int fd = -1;
  SocketCanConfig config;
  std::atomic<bool> open{true};

  // Sending and receiving take separate locks, so that a sending and a receiving thread do not
  // wait on each other's system calls (on vcan a send delivers the frame to every reader inside
  // the call). Lock order: rx_mutex before tx_mutex (an error frame read changes the send state).
  mutable std::mutex tx_mutex;
  LinkCounters tx_counters;  // sent, backpressure, errors of send()
  SocketCanStats tx_stats;   // send_calls, tx_*, bus_off, next_backoff
  std::chrono::steady_clock::time_point backoff_until{};

  mutable std::mutex rx_mutex;
  LinkCounters rx_counters;  // received, dropped, rejected, errors of receive()
  SocketCanStats rx_stats;   // error_frames, bus_off_reports, restarted_reports
  std::uint32_t last_overflow = 0;
  std::uint32_t last_error_class = 0;
  // recvmmsg batch: frames taken from the kernel in one call and handed out one per receive().
  std::array<canfd_frame, kMaxReceiveBatch> frames{};
  struct alignas(cmsghdr) ControlBuffer {
    std::array<std::uint8_t, kControlBytes> bytes;
  };
  std::array<ControlBuffer, kMaxReceiveBatch> control{};
  std::array<iovec, kMaxReceiveBatch> iov{};
  std::array<mmsghdr, kMaxReceiveBatch> msgs{};
  std::size_t batch_count = 0;
  std::size_t batch_next = 0;

  // With tx_mutex: a refusal by the kernel holds sends for the current back-off and doubles the
  // next one.
  void back_off(std::chrono::steady_clock::time_point now) {
    backoff_until = std::max(backoff_until, now + tx_stats.next_backoff);
    tx_stats.next_backoff = std::min(2 * tx_stats.next_backoff, config.max_backoff);
  }

  // With rx_mutex: takes up to receive_batch frames from the kernel.
  LinkStatus refill() {
    for (;;) {
      for (std::size_t i = 0; i < config.receive_batch; ++i) {
        iov[i] = iovec{&frames[i], sizeof(canfd_frame)};
        msghdr& h = msgs[i].msg_hdr;
        h = msghdr{};
        h.msg_iov = &iov[i];
        h.msg_iovlen = 1;
        h.msg_control = control[i].bytes.data();
        h.msg_controllen = control[i].bytes.size();
        msgs[i].msg_len = 0;
      }
      ++rx_stats.receive_calls;
      const int n = recvmmsg(fd, msgs.data(), static_cast<unsigned>(config.receive_batch),
                             MSG_DONTWAIT, nullptr);
      if (n > 0) {
        batch_count = static_cast<std::size_t>(n);
        batch_next = 0;
        return LinkStatus::ok;
      }
      const int e = errno;
      if (n == 0 || e == EAGAIN || e == EWOULDBLOCK) return LinkStatus::would_block;
      if (e == EINTR) continue;
      if (e == ENETDOWN || e == ENODEV) return LinkStatus::closed;
      ++rx_counters.errors;
      return LinkStatus::io_error;
    }
  }

  // With rx_mutex: what an error frame says about the controller, for the sending side.
  void note_error_frame(std::uint32_t error_class) {
    ++rx_counters.errors;
    ++rx_stats.error_frames;
    last_error_class = error_class;
    std::lock_guard tx(tx_mutex);
    if ((error_class & CAN_ERR_RESTARTED) != 0) {
      ++rx_stats.restarted_reports;
      tx_stats.bus_off = false;
      backoff_until = {};  // the controller is back: send at once
      tx_stats.next_backoff = config.backoff;
    }
    if ((error_class & CAN_ERR_BUSOFF) != 0) {
      ++rx_stats.bus_off_reports;
      tx_stats.bus_off = true;
      backoff_until = std::chrono::steady_clock::now() + config.bus_off_backoff;
    }
  }
  void note_data_frame() {
    std::lock_guard tx(tx_mutex);
    if (tx_stats.bus_off) {
      tx_stats.bus_off = false;  // a controller in bus-off receives nothing: it is back
      backoff_until = {};
    }
  }
};

SocketCanLink::SocketCanLink(const SocketCanConfig& config) : impl_(std::make_unique<Impl>()) {
  if (config.interface.empty() || config.interface.size() >= IFNAMSIZ) {
    throw std::invalid_argument("SocketCanConfig.interface must be 1 to 15 characters, got '" +
                                config.interface + "'");
  }
  if (config.backoff.count() <= 0) {
    throw std::invalid_argument("SocketCanConfig.backoff must be > 0 us, got " +
                                std::to_string(config.backoff.count()));
  }
  if (config.max_backoff < config.backoff) {
    throw std::invalid_argument("SocketCanConfig.max_backoff must be >= backoff (" +
                                std::to_string(config.backoff.count()) + " us), got " +
                                std::to_string(config.max_backoff.count()) + " us");
  }
  if (config.bus_off_backoff.count() <= 0) {
    throw std::invalid_argument("SocketCanConfig.bus_off_backoff must be > 0 us, got " +
                                std::to_string(config.bus_off_backoff.count()));
  }
  if ((config.error_mask & ~CAN_ERR_MASK) != 0) {
    throw std::invalid_argument(
        "SocketCanConfig.error_mask must be within CAN_ERR_MASK (0x1FFFFFFF), got " +
        std::to_string(config.error_mask));
  }
  if (config.receive_batch < 1 || config.receive_batch > kMaxReceiveBatch) {
    throw std::invalid_argument("SocketCanConfig.receive_batch must be 1 to 64 frames, got " +
                                std::to_string(config.receive_batch));
  }
  Impl& m = *impl_;
  m.config = config;
  m.tx_stats.next_backoff = config.backoff;
  m.fd = socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC | SOCK_NONBLOCK, CAN_RAW);
  if (m.fd < 0) {
    throw std::system_error(errno, std::generic_category(),
                            "SocketCanLink: socket(PF_CAN, SOCK_RAW, CAN_RAW) (does this kernel "
                            "have CAN and can-raw loaded?)");
  }
  auto fail = [&](const std::string& what) {
    const int e = errno;
    ::close(m.fd);
    m.fd = -1;
    throw std::system_error(e, std::generic_category(), "SocketCanLink: " + what);
  };
  const int on = 1;
  const int off = 0;
  if (config.fd && setsockopt(m.fd, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof on) != 0) {
    fail("CAN_RAW_FD_FRAMES");
  }
  if (setsockopt(m.fd, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &off, sizeof off) != 0) {
    fail("CAN_RAW_RECV_OWN_MSGS");
  }
  if (!config.filters.empty()) {
    std::vector<can_filter> f;
    for (const CanFilter& c : config.filters) {
      can_filter k{};
      k.can_id = c.id | (c.extended ? CAN_EFF_FLAG : 0U);
      k.can_mask = c.mask | CAN_EFF_FLAG | CAN_RTR_FLAG;  // 11 vs 29 bit always told apart, no RTR
      f.push_back(k);
    }
    if (setsockopt(m.fd, SOL_CAN_RAW, CAN_RAW_FILTER, f.data(),
                   static_cast<socklen_t>(f.size() * sizeof(can_filter))) != 0) {
      fail("CAN_RAW_FILTER");
    }
  }
  const can_err_mask_t err_mask = config.error_mask;
  if (setsockopt(m.fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask) != 0) {
    fail("CAN_RAW_ERR_FILTER");
  }
  if (setsockopt(m.fd, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof on) != 0 ||
      setsockopt(m.fd, SOL_SOCKET, SO_RXQ_OVFL, &on, sizeof on) != 0) {
    fail("SO_TIMESTAMPNS/SO_RXQ_OVFL");
  }
  // SO_RCVBUFFORCE goes past net.core.rmem_max where we may (CAP_NET_ADMIN); else SO_RCVBUF,
  // which the kernel caps there.
  if (config.receive_buffer_bytes > 0 &&
      setsockopt(m.fd, SOL_SOCKET, SO_RCVBUFFORCE, &config.receive_buffer_bytes,
                 sizeof config.receive_buffer_bytes) != 0 &&
      setsockopt(m.fd, SOL_SOCKET, SO_RCVBUF, &config.receive_buffer_bytes,
                 sizeof config.receive_buffer_bytes) != 0) {
    fail("SO_RCVBUF");
  }
  const unsigned index = if_nametoindex(config.interface.c_str());
  if (index == 0) {
    fail("no CAN interface '" + config.interface + "'");
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(index);
  if (bind(m.fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    fail("bind to " + config.interface);
  }
}

SocketCanLink::~SocketCanLink() { close(); }

int SocketCanLink::native_handle() const { return impl_->fd; }

LinkStatus SocketCanLink::send(const Frame& frame) {
  Impl& m = *impl_;
  std::lock_guard lock(m.tx_mutex);
  const std::size_t max = m.config.fd ? kFdMax : kClassicMax;
  LinkStatus check = check_frame(frame, max);
  const bool is_fd = (frame.flags & kFrameCanFd) != 0;
  if (check == LinkStatus::ok &&
      ((is_fd && !m.config.fd) || (!is_fd && frame.payload.size() > kClassicMax) ||
       (is_fd && !valid_fd_length(frame.payload.size())))) {
    check = (!is_fd && frame.payload.size() > kClassicMax) ? LinkStatus::oversized
                                                           : LinkStatus::malformed;
  }
  if (check != LinkStatus::ok) {
    ++m.tx_counters.errors;
    return check;
  }
  if (!m.open) {
    return LinkStatus::closed;
  }
  const auto now = std::chrono::steady_clock::now();
  if (now < m.backoff_until) {
    ++m.tx_counters.backpressure;
    ++m.tx_stats.tx_held;
    return LinkStatus::would_block;
  }
  canfd_frame f{};
  f.can_id = frame.id | ((frame.flags & kFrameExtendedId) != 0 ? CAN_EFF_FLAG : 0U);
  f.len = static_cast<std::uint8_t>(frame.payload.size());
  if (is_fd && (frame.flags & kFrameBitRateSwitch) != 0) {
    f.flags = CANFD_BRS;
  }
  if (!frame.payload.empty()) {
    std::memcpy(f.data, frame.payload.data(), frame.payload.size());
  }
  const std::size_t mtu = is_fd ? CANFD_MTU : CAN_MTU;
  ++m.tx_stats.send_calls;
  const ssize_t n = ::send(m.fd, &f, mtu, MSG_DONTWAIT);
  if (n == static_cast<ssize_t>(mtu)) {
    ++m.tx_counters.sent;
    m.tx_stats.next_backoff = m.config.backoff;
    return LinkStatus::ok;
  }
  const int e = errno;
  if (e == EAGAIN || e == ENOBUFS) {
    ++(e == ENOBUFS ? m.tx_stats.tx_no_buffer : m.tx_stats.tx_would_block);
    m.back_off(now);
    ++m.tx_counters.backpressure;
    return LinkStatus::would_block;
  }
  if (e == ENETDOWN || e == ENXIO || e == ENODEV) {
    return LinkStatus::closed;
  }
  ++m.tx_counters.errors;
  return LinkStatus::io_error;
}

LinkStatus SocketCanLink::receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) {
  Impl& m = *impl_;
  std::lock_guard lock(m.rx_mutex);
  if (!m.open) {
    return LinkStatus::closed;
  }
  for (;;) {
    if (m.batch_next == m.batch_count) {
      const LinkStatus s = m.refill();
      if (s != LinkStatus::ok) return s;
    }
    const std::size_t i = m.batch_next++;
    const canfd_frame& f = m.frames[i];
    msghdr& msg = m.msgs[i].msg_hdr;
    const auto n = static_cast<std::size_t>(m.msgs[i].msg_len);
    std::int64_t stamp_ns = 0;
    for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_TIMESTAMPNS) {
        timespec ts{};
        std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
        stamp_ns = static_cast<std::int64_t>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
      } else if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL) {
        std::uint32_t overflow = 0;
        std::memcpy(&overflow, CMSG_DATA(c), sizeof overflow);
        m.rx_counters.dropped += overflow - m.last_overflow;
        m.last_overflow = overflow;
      }
    }
    const bool fd_frame = n == CANFD_MTU;
    if (n != CAN_MTU && !fd_frame) {
      ++m.rx_counters.errors;  // not a frame this API knows
      continue;
    }
    std::uint32_t flags = fd_frame ? kFrameCanFd : 0U;
    if (fd_frame && (f.flags & CANFD_BRS) != 0) flags |= kFrameBitRateSwitch;
    if ((f.can_id & CAN_EFF_FLAG) != 0) flags |= kFrameExtendedId;
    if ((f.can_id & CAN_ERR_FLAG) != 0) {
      m.note_error_frame(f.can_id & CAN_ERR_MASK);
      if (!m.config.deliver_error_frames) continue;
      flags |= kFrameErrorReport;
    } else {
      m.note_data_frame();
    }
    if (f.len > buffer.size()) {
      ++m.rx_counters.rejected;
      return LinkStatus::oversized;
    }
    std::memcpy(buffer.data(), f.data, f.len);
    out.id = f.can_id & ((f.can_id & CAN_EFF_FLAG) != 0 ? CAN_EFF_MASK : CAN_SFF_MASK);
    if ((flags & kFrameErrorReport) != 0) out.id = f.can_id & CAN_ERR_MASK;
    out.flags = flags;
    out.size = f.len;
    out.rx_time_ns = stamp_ns != 0 ? stamp_ns : realtime_now_ns();
    out.kernel_timestamp = stamp_ns != 0;
    ++m.rx_counters.received;
    return LinkStatus::ok;
  }
}

bool SocketCanLink::wait_readable(std::chrono::nanoseconds timeout) {
  Impl& m = *impl_;
  {
    std::lock_guard lock(m.rx_mutex);
    if (!m.open || m.batch_next < m.batch_count) return true;
  }
  pollfd p{m.fd, POLLIN, 0};
  const auto ms = std::chrono::ceil<std::chrono::milliseconds>(timeout).count();
  return poll(&p, 1, static_cast<int>(ms)) > 0;
}

LinkCounters SocketCanLink::counters() const {
  const Impl& m = *impl_;
  std::lock_guard rx(m.rx_mutex);
  std::lock_guard tx(m.tx_mutex);
  LinkCounters c = m.rx_counters;
  c.sent = m.tx_counters.sent;
  c.backpressure = m.tx_counters.backpressure;
  c.errors += m.tx_counters.errors;
  return c;
}

std::size_t SocketCanLink::max_payload_bytes() const {
  return impl_->config.fd ? kFdMax : kClassicMax;
}

std::uint32_t SocketCanLink::last_error_class() const {
  std::lock_guard lock(impl_->rx_mutex);
  return impl_->last_error_class;
}

SocketCanStats SocketCanLink::stats() const {
  const Impl& m = *impl_;
  std::lock_guard rx(m.rx_mutex);
  std::lock_guard tx(m.tx_mutex);
  SocketCanStats s = m.tx_stats;
  s.error_frames = m.rx_stats.error_frames;
  s.bus_off_reports = m.rx_stats.bus_off_reports;
  s.restarted_reports = m.rx_stats.restarted_reports;
  s.receive_calls = m.rx_stats.receive_calls;
  return s;
}

void SocketCanLink::close() {
  Impl& m = *impl_;
  std::lock_guard rx(m.rx_mutex);
  std::lock_guard tx(m.tx_mutex);
  m.batch_next = m.batch_count = 0;
  if (m.open) {
    m.open = false;
    ::close(m.fd);
    m.fd = -1;
  }
}

void set_interface_up(const std::string& interface, bool up) {
  const int s = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (s < 0) {
    throw std::system_error(errno, std::generic_category(), "set_interface_up: socket");
  }
  ifreq ifr{};
  std::strncpy(ifr.ifr_name, interface.c_str(), IFNAMSIZ - 1);
  if (ioctl(s, SIOCGIFFLAGS, &ifr) != 0) {
    const int e = errno;
    ::close(s);
    throw std::system_error(e, std::generic_category(),
                            "set_interface_up: SIOCGIFFLAGS " + interface);
  }
  if (up) {
    ifr.ifr_flags = static_cast<short>(ifr.ifr_flags | IFF_UP);
  } else {
    ifr.ifr_flags = static_cast<short>(ifr.ifr_flags & ~IFF_UP);
  }
  if (ioctl(s, SIOCSIFFLAGS, &ifr) != 0) {
    const int e = errno;
    ::close(s);
    throw std::system_error(e, std::generic_category(),
                            "set_interface_up: SIOCSIFFLAGS " + interface);
  }
  ::close(s);
}

}  // namespace lidar_hil::drivers

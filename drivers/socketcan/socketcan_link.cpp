#include "drivers/socketcan/socketcan_link.hpp"

#include <algorithm>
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

bool valid_fd_length(std::size_t n) {
  return n <= 8 || n == 12 || n == 16 || n == 20 || n == 24 || n == 32 || n == 48 || n == 64;
}
}  // namespace

struct SocketCanLink::Impl {
  int fd = -1;
  SocketCanConfig config;
  mutable std::mutex mutex;
  LinkCounters counters;
  std::uint32_t last_overflow = 0;
  std::uint32_t last_error_class = 0;
  SocketCanStats stats;
  std::chrono::steady_clock::time_point backoff_until{};
  bool open = true;

  // A refusal by the kernel: hold sends for the current back-off, double the next one.
  void back_off(std::chrono::steady_clock::time_point now) {
    backoff_until = std::max(backoff_until, now + stats.next_backoff);
    stats.next_backoff = std::min(2 * stats.next_backoff, config.max_backoff);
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
  Impl& m = *impl_;
  m.config = config;
  m.stats.next_backoff = config.backoff;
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
  std::lock_guard lock(m.mutex);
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
    ++m.counters.errors;
    return check;
  }
  if (!m.open) {
    return LinkStatus::closed;
  }
  const auto now = std::chrono::steady_clock::now();
  if (now < m.backoff_until) {
    ++m.counters.backpressure;
    ++m.stats.tx_held;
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
  ++m.stats.send_calls;
  const ssize_t n = ::send(m.fd, &f, mtu, MSG_DONTWAIT);
  if (n == static_cast<ssize_t>(mtu)) {
    ++m.counters.sent;
    m.stats.next_backoff = m.config.backoff;
    return LinkStatus::ok;
  }
  const int e = errno;
  if (e == EAGAIN || e == ENOBUFS) {
    ++(e == ENOBUFS ? m.stats.tx_no_buffer : m.stats.tx_would_block);
    m.back_off(now);
    ++m.counters.backpressure;
    return LinkStatus::would_block;
  }
  if (e == ENETDOWN || e == ENXIO || e == ENODEV) {
    return LinkStatus::closed;
  }
  ++m.counters.errors;
  return LinkStatus::io_error;
}

LinkStatus SocketCanLink::receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) {
  Impl& m = *impl_;
  std::lock_guard lock(m.mutex);
  if (!m.open) {
    return LinkStatus::closed;
  }
  for (;;) {
    canfd_frame f{};
    std::uint8_t control[kControlBytes];
    iovec iov{&f, sizeof f};
    msghdr msg{};
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control;
    msg.msg_controllen = sizeof control;
    const ssize_t n = recvmsg(m.fd, &msg, MSG_DONTWAIT);
    if (n < 0) {
      const int e = errno;
      if (e == EAGAIN || e == EWOULDBLOCK) return LinkStatus::would_block;
      if (e == EINTR) continue;
      if (e == ENETDOWN || e == ENODEV) return LinkStatus::closed;
      ++m.counters.errors;
      return LinkStatus::io_error;
    }
    std::int64_t stamp_ns = 0;
    for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_TIMESTAMPNS) {
        timespec ts{};
        std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
        stamp_ns = static_cast<std::int64_t>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
      } else if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL) {
        std::uint32_t overflow = 0;
        std::memcpy(&overflow, CMSG_DATA(c), sizeof overflow);
        m.counters.dropped += overflow - m.last_overflow;
        m.last_overflow = overflow;
      }
    }
    const bool fd_frame = n == static_cast<ssize_t>(CANFD_MTU);
    if (n != static_cast<ssize_t>(CAN_MTU) && !fd_frame) {
      ++m.counters.errors;  // not a frame this API knows
      continue;
    }
    std::uint32_t flags = fd_frame ? kFrameCanFd : 0U;
    if (fd_frame && (f.flags & CANFD_BRS) != 0) flags |= kFrameBitRateSwitch;
    if ((f.can_id & CAN_EFF_FLAG) != 0) flags |= kFrameExtendedId;
    if ((f.can_id & CAN_ERR_FLAG) != 0) {
      ++m.counters.errors;
      ++m.stats.error_frames;
      m.last_error_class = f.can_id & CAN_ERR_MASK;
      if ((m.last_error_class & CAN_ERR_RESTARTED) != 0) {
        ++m.stats.restarted_reports;
        m.stats.bus_off = false;
        m.backoff_until = {};  // the controller is back: send at once
        m.stats.next_backoff = m.config.backoff;
      }
      if ((m.last_error_class & CAN_ERR_BUSOFF) != 0) {
        ++m.stats.bus_off_reports;
        m.stats.bus_off = true;
        m.backoff_until = std::chrono::steady_clock::now() + m.config.bus_off_backoff;
      }
      if (!m.config.deliver_error_frames) continue;
      flags |= kFrameErrorReport;
    } else if (m.stats.bus_off) {
      m.stats.bus_off = false;  // a controller in bus-off receives nothing: it is back
      m.backoff_until = {};
    }
    if (f.len > buffer.size()) {
      ++m.counters.rejected;
      return LinkStatus::oversized;
    }
    std::memcpy(buffer.data(), f.data, f.len);
    out.id = f.can_id & ((f.can_id & CAN_EFF_FLAG) != 0 ? CAN_EFF_MASK : CAN_SFF_MASK);
    if ((flags & kFrameErrorReport) != 0) out.id = f.can_id & CAN_ERR_MASK;
    out.flags = flags;
    out.size = f.len;
    out.rx_time_ns = stamp_ns != 0 ? stamp_ns : realtime_now_ns();
    out.kernel_timestamp = stamp_ns != 0;
    ++m.counters.received;
    return LinkStatus::ok;
  }
}

bool SocketCanLink::wait_readable(std::chrono::nanoseconds timeout) {
  Impl& m = *impl_;
  {
    std::lock_guard lock(m.mutex);
    if (!m.open) return true;
  }
  pollfd p{m.fd, POLLIN, 0};
  const auto ms = std::chrono::ceil<std::chrono::milliseconds>(timeout).count();
  return poll(&p, 1, static_cast<int>(ms)) > 0;
}

LinkCounters SocketCanLink::counters() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->counters;
}

std::size_t SocketCanLink::max_payload_bytes() const {
  return impl_->config.fd ? kFdMax : kClassicMax;
}

std::uint32_t SocketCanLink::last_error_class() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->last_error_class;
}

SocketCanStats SocketCanLink::stats() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->stats;
}

void SocketCanLink::close() {
  Impl& m = *impl_;
  std::lock_guard lock(m.mutex);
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

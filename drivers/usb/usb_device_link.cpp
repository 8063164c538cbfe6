#include "drivers/usb/usb_device_link.hpp"

#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <endian.h>
#include <fcntl.h>
#include <mutex>
#include <poll.h>
#include <stdexcept>
#include <thread>
#include <unistd.h>
#include <utility>
#include <vector>

#include <linux/aio_abi.h>
#include <linux/usb/ch9.h>
#include <linux/usb/functionfs.h>
#include <sys/eventfd.h>
#include <sys/ioctl.h>
#include <sys/syscall.h>
#include <system_error>

#include "drivers/usb/usb_queues.hpp"

namespace lidar_hil::drivers {

namespace {

constexpr std::uint16_t kFullSpeedBulk = 64;   // [bytes] bulk max packet, full speed
constexpr std::uint16_t kHighSpeedBulk = 512;  // [bytes] bulk max packet, high speed
constexpr int kPollMs = 50;
constexpr char kInterfaceName[] = "lidar-hil samples";

struct __attribute__((packed)) InterfaceDescs {
  usb_interface_descriptor intf;
  usb_endpoint_descriptor_no_audio out;  // ep1: host to device
  usb_endpoint_descriptor_no_audio in;   // ep2: device to host
};

struct __attribute__((packed)) Descriptors {
  usb_functionfs_descs_head_v2 header;
  std::uint32_t fs_count;
  std::uint32_t hs_count;
  InterfaceDescs fs;
  InterfaceDescs hs;
};

struct __attribute__((packed)) Strings {
  usb_functionfs_strings_head header;
  std::uint16_t code;
  char str[sizeof kInterfaceName];
};

InterfaceDescs interface_descs(std::uint16_t max_packet) {
  InterfaceDescs d{};
  d.intf.bLength = sizeof d.intf;
  d.intf.bDescriptorType = USB_DT_INTERFACE;
  d.intf.bNumEndpoints = 2;
  d.intf.bInterfaceClass = USB_CLASS_VENDOR_SPEC;
  d.intf.iInterface = 1;
  d.out.bLength = sizeof d.out;
  d.out.bDescriptorType = USB_DT_ENDPOINT;
  d.out.bEndpointAddress = 1 | USB_DIR_OUT;
  d.out.bmAttributes = USB_ENDPOINT_XFER_BULK;
  d.out.wMaxPacketSize = max_packet;
  d.in.bLength = sizeof d.in;
  d.in.bDescriptorType = USB_DT_ENDPOINT;
  d.in.bEndpointAddress = 2 | USB_DIR_IN;
  d.in.bmAttributes = USB_ENDPOINT_XFER_BULK;
  d.in.wMaxPacketSize = max_packet;
  return d;
}

long io_setup(unsigned n, aio_context_t* ctx) { return syscall(SYS_io_setup, n, ctx); }
long io_destroy(aio_context_t ctx) { return syscall(SYS_io_destroy, ctx); }
long io_submit(aio_context_t ctx, long n, iocb** cbs) {
  return syscall(SYS_io_submit, ctx, n, cbs);
}
long io_getevents(aio_context_t ctx, long min, long max, io_event* ev, timespec* t) {
  return syscall(SYS_io_getevents, ctx, min, max, ev, t);
}

}  // namespace

struct UsbDeviceLink::Impl {
  // Reads use the buffer, the state and `cb` only; writes are send slots.
  struct Slot : SendSlot {
    iocb cb{};
    iocb zero_cb{};        // writes: the zero-length packet after a transfer of whole packets
    unsigned pending = 0;  // writes: iocbs in flight
    bool complete = true;  // writes: each iocb so far did all it was asked (and all went)
  };

  UsbDeviceConfig config;
  int ep0 = -1;
  int ep_out = -1;
  int ep_in = -1;
  int event_fd = -1;
  aio_context_t aio = 0;
  mutable std::mutex mutex;
  mutable std::condition_variable changed;
  std::vector<Slot> reads;
  std::vector<Slot> writes;
  MessageRing rx{1, 1};  // sized by the constructor
  std::uint64_t next_order = 0;
  LinkCounters counters;
  UsbDeviceStats stats;
  bool open = true;
  bool enabled = false;
  std::atomic<bool> stop{false};
  std::thread service;

  std::size_t reads_in_flight() const {
    std::size_t n = 0;
    for (const Slot& s : reads) n += s.state == Slot::State::in_flight ? 1U : 0U;
    return n;
  }
  void prepare(iocb& cb, Slot& s, int fd, std::uint16_t opcode, std::size_t bytes) {
    std::memset(&cb, 0, sizeof cb);
    cb.aio_data = reinterpret_cast<std::uint64_t>(&s);
    cb.aio_lio_opcode = opcode;
    cb.aio_fildes = static_cast<std::uint32_t>(fd);
    cb.aio_buf = reinterpret_cast<std::uint64_t>(s.buffer.data());
    cb.aio_nbytes = bytes;
    cb.aio_flags = IOCB_FLAG_RESFD;
    cb.aio_resfd = static_cast<std::uint32_t>(event_fd);
  }
  bool submit_read(Slot& s) {
    prepare(s.cb, s, ep_out, IOCB_CMD_PREAD,
            usb_read_bytes(config.max_payload_bytes, stats.max_packet_out));
    iocb* p = &s.cb;
    if (io_submit(aio, 1, &p) != 1) {
      ++counters.errors;
      return false;
    }
    s.state = Slot::State::in_flight;
    return true;
  }
  // The message's write and, when it is a whole number of packets, a zero-length write behind it
  // (io_submit queues them on the endpoint in this order, before anything submitted later).
  bool submit_write(Slot& s) {
    prepare(s.cb, s, ep_in, IOCB_CMD_PWRITE, s.length);
    iocb* cbs[2] = {&s.cb, &s.zero_cb};
    long n = 1;
    if (usb_needs_zero_length_packet(s.length, stats.max_packet_in)) {
      prepare(s.zero_cb, s, ep_in, IOCB_CMD_PWRITE, 0);
      n = 2;
    }
    const long submitted = io_submit(aio, n, cbs);
    if (submitted <= 0) {
      ++counters.errors;
      return false;
    }
    // The write without its zero-length packet: not acknowledged when it comes back, so it is
    // written again, with one.
    if (submitted < n) ++counters.errors;
    s.pending = static_cast<unsigned>(submitted);
    s.complete = submitted == n;
    s.state = Slot::State::in_flight;
    return true;
  }
  // The current speed's wMaxPacketSize of both endpoints into stats. False when the endpoints
  // went again since the ENABLE (a DISABLE, or another ENABLE, is on its way): O_NONBLOCK makes
  // FunctionFS answer that instead of waiting for the next ENABLE with our mutex held.
  bool read_max_packets() {
    for (const auto& [fd, packet] :
         {std::pair{ep_in, &stats.max_packet_in}, std::pair{ep_out, &stats.max_packet_out}}) {
      const int flags = fcntl(fd, F_GETFL);
      static_cast<void>(fcntl(fd, F_SETFL, flags | O_NONBLOCK));
      usb_endpoint_descriptor d{};
      const int r = ioctl(fd, FUNCTIONFS_ENDPOINT_DESC, &d);
      const int e = errno;
      static_cast<void>(fcntl(fd, F_SETFL, flags));
      if (r == 0) {
        *packet = le16toh(d.wMaxPacketSize);
      } else if (e == EAGAIN || e == ESHUTDOWN) {
        return false;
      } else {
        ++counters.errors;
        *packet = 0;  // not known: usb_queues.hpp's rules for that
      }
    }
    return true;
  }
  // With the mutex held: keep reads in flight while the queue has room, writes in order.
  void pump() {
    if (!enabled) return;
    for (Slot& s : reads) {
      if (s.state != Slot::State::free) continue;
      if (rx.size() + reads_in_flight() >= rx.capacity()) break;
      if (!submit_read(s)) break;
    }
    for (;;) {
      Slot* next = next_queued(writes);
      if (next == nullptr) break;
      if (!submit_write(*next)) break;
    }
  }
  void completed(Slot* s, const iocb* cb, std::int64_t res) {
    const bool is_read = s >= reads.data() && s < reads.data() + reads.size();
    if (is_read) {
      s->state = Slot::State::free;
      // 0: a zero-length packet, which ends a transfer and carries nothing; < 0: shut down by a
      // disable, nothing was delivered.
      if (res <= 0) return;
      // The transfer's bytes as they are. Room was reserved at submission: the push cannot fail.
      static_cast<void>(
          rx.push({s->buffer.data(), static_cast<std::size_t>(res)}, realtime_now_ns()));
    } else {
      const std::int64_t wanted = cb == &s->zero_cb ? 0 : static_cast<std::int64_t>(s->length);
      if (res != wanted) s->complete = false;
      if (--s->pending > 0) return;
      // Not acknowledged: written again after the next ENABLE.
      settle(*s, s->complete, stats.acknowledged, stats.rewritten);
    }
    changed.notify_all();
  }
  void on_event(const usb_functionfs_event& e) {
    switch (e.type) {
      case FUNCTIONFS_ENABLE:
        // Gone again already: no I/O until the next ENABLE (the DISABLE may have been dropped).
        if (!read_max_packets()) {
          enabled = false;
          break;
        }
        enabled = true;
        ++stats.enables;
        break;
      case FUNCTIONFS_DISABLE:
      case FUNCTIONFS_UNBIND:
        if (enabled) ++stats.disables;
        enabled = false;
        break;
      case FUNCTIONFS_SETUP:
        // No vendor requests are defined: stall (read for IN-direction, write for OUT).
        if ((e.u.setup.bRequestType & USB_DIR_IN) != 0) {
          static_cast<void>(::read(ep0, nullptr, 0));
        } else {
          static_cast<void>(::write(ep0, nullptr, 0));
        }
        break;
      default:
        break;
    }
    changed.notify_all();
  }
  void run() {
    while (!stop) {
      pollfd p[2] = {{ep0, POLLIN, 0}, {event_fd, POLLIN, 0}};
      poll(p, 2, kPollMs);
      std::lock_guard lock(mutex);
      if ((p[0].revents & POLLIN) != 0) {
        usb_functionfs_event events[4];
        const ssize_t n = ::read(ep0, events, sizeof events);
        for (ssize_t i = 0; n > 0 && i < n / static_cast<ssize_t>(sizeof(usb_functionfs_event));
             ++i) {
          on_event(events[i]);
        }
      }
      if ((p[1].revents & POLLIN) != 0) {
        std::uint64_t ticks = 0;
        static_cast<void>(::read(event_fd, &ticks, sizeof ticks));
        io_event ev[16];
        timespec zero{0, 0};
        long got = 0;
        while ((got = io_getevents(aio, 0, 16, ev, &zero)) > 0) {
          for (long i = 0; i < got; ++i) {
            completed(reinterpret_cast<Slot*>(ev[i].data), reinterpret_cast<const iocb*>(ev[i].obj),
                      ev[i].res);
          }
        }
      }
      pump();
    }
  }
  void fail(const std::string& what) {
    const int e = errno;
    cleanup();
    throw std::system_error(e, std::generic_category(), "UsbDeviceLink: " + what);
  }
  void cleanup() {
    if (aio != 0) io_destroy(aio);  // waits for and cancels what is in flight
    aio = 0;
    for (int* fd : {&ep_in, &ep_out, &ep0, &event_fd}) {
      if (*fd >= 0) ::close(*fd);
      *fd = -1;
    }
  }
};

UsbDeviceLink::UsbDeviceLink(const UsbDeviceConfig& config) : impl_(std::make_unique<Impl>()) {
  if (config.max_payload_bytes < 1 || config.max_payload_bytes > kUsbMaxPayloadBytes) {
    throw std::invalid_argument("UsbDeviceConfig.max_payload_bytes must be in [1, " +
                                std::to_string(kUsbMaxPayloadBytes) + "], got " +
                                std::to_string(config.max_payload_bytes));
  }
  if (config.reads_in_flight < 1 || config.write_slots < 1 ||
      config.receive_queue < config.reads_in_flight) {
    throw std::invalid_argument(
        "UsbDeviceConfig: reads_in_flight and write_slots must be >= 1, receive_queue >= "
        "reads_in_flight");
  }
  Impl& m = *impl_;
  m.config = config;
  const std::size_t read_bytes = usb_read_capacity(config.max_payload_bytes);
  m.reads.resize(config.reads_in_flight);
  for (auto& s : m.reads) s.buffer.resize(read_bytes);
  m.writes.resize(config.write_slots);
  for (auto& s : m.writes) s.buffer.resize(config.max_payload_bytes);
  m.rx = MessageRing(config.receive_queue, read_bytes);

  const std::string ep0_path = config.ffs_mount + "/ep0";
  m.ep0 = ::open(ep0_path.c_str(), O_RDWR | O_CLOEXEC);
  if (m.ep0 < 0) m.fail("open " + ep0_path);
  Descriptors d{};
  d.header.magic = FUNCTIONFS_DESCRIPTORS_MAGIC_V2;
  d.header.flags = FUNCTIONFS_HAS_FS_DESC | FUNCTIONFS_HAS_HS_DESC;
  d.header.length = sizeof d;
  d.fs_count = 3;
  d.hs_count = 3;
  d.fs = interface_descs(kFullSpeedBulk);
  d.hs = interface_descs(kHighSpeedBulk);
  if (::write(m.ep0, &d, sizeof d) != static_cast<ssize_t>(sizeof d))
    m.fail("write descriptors to " + ep0_path);
  Strings s{};
  s.header.magic = FUNCTIONFS_STRINGS_MAGIC;
  s.header.length = sizeof s;
  s.header.str_count = 1;
  s.header.lang_count = 1;
  s.code = 0x0409;  // en-US
  std::memcpy(s.str, kInterfaceName, sizeof kInterfaceName);
  if (::write(m.ep0, &s, sizeof s) != static_cast<ssize_t>(sizeof s))
    m.fail("write strings to " + ep0_path);
  if (fcntl(m.ep0, F_SETFL, fcntl(m.ep0, F_GETFL) | O_NONBLOCK) != 0) m.fail("O_NONBLOCK on ep0");
  const std::string out_path = config.ffs_mount + "/ep1";
  const std::string in_path = config.ffs_mount + "/ep2";
  m.ep_out = ::open(out_path.c_str(), O_RDWR | O_CLOEXEC);
  if (m.ep_out < 0) m.fail("open " + out_path);
  m.ep_in = ::open(in_path.c_str(), O_RDWR | O_CLOEXEC);
  if (m.ep_in < 0) m.fail("open " + in_path);
  m.event_fd = eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
  if (m.event_fd < 0) m.fail("eventfd");
  // Each write slot may have its zero-length packet in flight too.
  if (io_setup(static_cast<unsigned>(config.reads_in_flight + 2 * config.write_slots), &m.aio) != 0)
    m.fail("io_setup");
  m.service = std::thread([&m] { m.run(); });
}

UsbDeviceLink::~UsbDeviceLink() { close(); }

LinkStatus UsbDeviceLink::send(const Frame& frame) {
  Impl& m = *impl_;
  std::lock_guard lock(m.mutex);
  const LinkStatus check = check_frame(frame, m.config.max_payload_bytes);
  if (check != LinkStatus::ok || frame.id != 0 || frame.flags != 0) {
    ++m.counters.errors;
    return check != LinkStatus::ok ? check : LinkStatus::malformed;
  }
  if (!m.open) return LinkStatus::closed;
  if (!m.enabled) return LinkStatus::peer_closed;
  if (queue_message(m.writes, frame.payload, m.next_order) == nullptr) {
    ++m.counters.backpressure;
    return LinkStatus::would_block;
  }
  ++m.counters.sent;
  m.pump();
  return LinkStatus::ok;
}

LinkStatus UsbDeviceLink::receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) {
  Impl& m = *impl_;
  std::lock_guard lock(m.mutex);
  if (!m.open) return LinkStatus::closed;
  if (m.rx.empty()) return m.enabled ? LinkStatus::would_block : LinkStatus::peer_closed;
  const LinkStatus popped = m.rx.pop(buffer, out);
  m.pump();  // room again: another read may go out
  if (popped == LinkStatus::oversized) {
    ++m.counters.rejected;
    return LinkStatus::oversized;
  }
  ++m.counters.received;
  return LinkStatus::ok;
}

bool UsbDeviceLink::wait_readable(std::chrono::nanoseconds timeout) {
  Impl& m = *impl_;
  std::unique_lock lock(m.mutex);
  return m.changed.wait_for(lock, timeout, [&] { return !m.open || !m.rx.empty() || !m.enabled; });
}

bool UsbDeviceLink::wait_enabled(std::chrono::nanoseconds timeout) const {
  Impl& m = *impl_;
  std::unique_lock lock(m.mutex);
  return m.changed.wait_for(lock, timeout, [&] { return m.enabled; });
}

LinkCounters UsbDeviceLink::counters() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->counters;
}

UsbDeviceStats UsbDeviceLink::stats() const {
  std::lock_guard lock(impl_->mutex);
  UsbDeviceStats s = impl_->stats;
  s.enabled = impl_->enabled;
  return s;
}

std::size_t UsbDeviceLink::max_payload_bytes() const { return impl_->config.max_payload_bytes; }

void UsbDeviceLink::close() {
  Impl& m = *impl_;
  {
    std::lock_guard lock(m.mutex);
    if (!m.open) return;
    m.open = false;
    m.changed.notify_all();
  }
  m.stop = true;
  if (m.service.joinable()) m.service.join();
  m.cleanup();
}

}  // namespace lidar_hil::drivers

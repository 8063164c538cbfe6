#include "drivers/usb/usb_device_link.hpp"

#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <fcntl.h>
#include <mutex>
#include <poll.h>
#include <stdexcept>
#include <thread>
#include <unistd.h>
#include <vector>

#include <linux/aio_abi.h>
#include <linux/usb/ch9.h>
#include <linux/usb/functionfs.h>
#include <sys/eventfd.h>
#include <sys/syscall.h>
#include <system_error>

#include "drivers/usb/usb_framing.hpp"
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
  // Reads use the buffer and state only; writes are send slots.
  struct Slot : SendSlot {
    iocb cb{};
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
  void prepare(Slot& s, int fd, std::uint16_t opcode, std::size_t bytes) {
    std::memset(&s.cb, 0, sizeof s.cb);
    s.cb.aio_data = reinterpret_cast<std::uint64_t>(&s);
    s.cb.aio_lio_opcode = opcode;
    s.cb.aio_fildes = static_cast<std::uint32_t>(fd);
    s.cb.aio_buf = reinterpret_cast<std::uint64_t>(s.buffer.data());
    s.cb.aio_nbytes = bytes;
    s.cb.aio_flags = IOCB_FLAG_RESFD;
    s.cb.aio_resfd = static_cast<std::uint32_t>(event_fd);
  }
  bool submit(Slot& s) {
    iocb* p = &s.cb;
    if (io_submit(aio, 1, &p) != 1) {
      ++counters.errors;
      return false;
    }
    s.state = Slot::State::in_flight;
    return true;
  }
  // With the mutex held: keep reads in flight while the queue has room, writes in order.
  void pump() {
    if (!enabled) return;
    for (Slot& s : reads) {
      if (s.state != Slot::State::free) continue;
      if (rx.size() + reads_in_flight() >= rx.capacity()) break;
      prepare(s, ep_out, IOCB_CMD_PREAD, s.buffer.size());
      if (!submit(s)) break;
    }
    for (;;) {
      Slot* next = next_queued(writes);
      if (next == nullptr) break;
      prepare(*next, ep_in, IOCB_CMD_PWRITE, next->length);
      if (!submit(*next)) break;
    }
  }
  void completed(Slot* s, std::int64_t res) {
    const bool is_read = s >= reads.data() && s < reads.data() + reads.size();
    if (is_read) {
      s->state = Slot::State::free;
      if (res <= 0) return;  // shut down by a disable: nothing was delivered
      std::span<const std::uint8_t> payload;
      if (!usb_unframe({s->buffer.data(), static_cast<std::size_t>(res)}, payload)) {
        ++stats.malformed_transfers;
        ++counters.errors;
        return;
      }
      // Room was reserved at submission, so the push cannot fail.
      static_cast<void>(rx.push(payload, realtime_now_ns()));
    } else {
      // Not acknowledged: written again after the next ENABLE.
      settle(*s, res == static_cast<std::int64_t>(s->length), stats.acknowledged,
             stats.rewritten);
    }
    changed.notify_all();
  }
  void on_event(const usb_functionfs_event& e) {
    switch (e.type) {
      case FUNCTIONFS_ENABLE:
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
            completed(reinterpret_cast<Slot*>(ev[i].data), ev[i].res);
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
    throw std::invalid_argument("UsbDeviceConfig.max_payload_bytes must be in [1, 65530], got " +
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
  const std::size_t transfer_bytes = usb_transfer_bytes(config.max_payload_bytes);
  m.reads.resize(config.reads_in_flight);
  for (auto& s : m.reads) s.buffer.resize(transfer_bytes);
  m.writes.resize(config.write_slots);
  for (auto& s : m.writes) s.buffer.resize(transfer_bytes);
  m.rx = MessageRing(config.receive_queue, config.max_payload_bytes);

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
  if (io_setup(static_cast<unsigned>(config.reads_in_flight + config.write_slots), &m.aio) != 0)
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

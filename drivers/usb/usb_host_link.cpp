#include "drivers/usb/usb_host_link.hpp"

#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

#include <libusb.h>

#include "drivers/usb/usb_queues.hpp"

namespace lidar_hil::drivers {

namespace {
constexpr auto kReopenPeriod = std::chrono::milliseconds(100);
constexpr int kEventTimeoutUs = 50'000;

std::string hex4(std::uint16_t v) {
  char b[8];
  std::snprintf(b, sizeof b, "%04x", v);
  return b;
}
}  // namespace

struct UsbHostLink::Impl {
  struct InSlot {
    libusb_transfer* transfer = nullptr;
    std::vector<std::uint8_t> buffer;
    bool submitted = false;
    bool held = false;             // completed with bytes that found the receive queue full
    std::uint64_t held_order = 0;  // when it was held: held transfers go in oldest first
  };
  struct OutSlot : SendSlot {
    libusb_transfer* transfer = nullptr;
  };

  UsbHostConfig config;
  libusb_context* ctx = nullptr;
  libusb_device_handle* handle = nullptr;
  libusb_hotplug_callback_handle hotplug = 0;
  bool hotplug_registered = false;
  std::uint8_t ep_in = 0;
  std::uint8_t ep_out = 0;

  mutable std::mutex mutex;
  mutable std::condition_variable changed;
  std::vector<InSlot> in;
  std::vector<OutSlot> out;
  MessageRing rx{1, 1};  // received IN transfers, sized by the constructor
  std::uint64_t next_order = 0;
  std::uint64_t next_held = 0;
  LinkCounters counters;
  UsbHostStats stats;
  bool open = true;
  bool connected = false;
  bool ever_connected = false;
  std::string last_open_failure = "never tried";
  int wrapped_fd = -1;  // usbfs node we opened for libusb_wrap_sys_device
  std::atomic<bool> departed{false};
  std::atomic<bool> stop{false};
  std::thread events;

  static void LIBUSB_CALL on_in(libusb_transfer* t) {
    static_cast<Impl*>(t->user_data)->in_done(t);
  }
  static void LIBUSB_CALL on_out(libusb_transfer* t) {
    static_cast<Impl*>(t->user_data)->out_done(t);
  }
  static int LIBUSB_CALL on_hotplug(libusb_context*, libusb_device*, libusb_hotplug_event event,
                                    void* user) {
    if (event == LIBUSB_HOTPLUG_EVENT_DEVICE_LEFT) static_cast<Impl*>(user)->departed = true;
    return 0;
  }

  // --- called with the mutex held -----------------------------------------------------------
  void submit_in(InSlot& s) {
    if (!connected || s.submitted) return;
    // Whole packets: a longer device transfer then fills this one and goes on in the next.
    const std::size_t length = usb_read_bytes(config.max_payload_bytes, stats.max_packet_in);
    libusb_fill_bulk_transfer(s.transfer, handle, ep_in, s.buffer.data(), static_cast<int>(length),
                              on_in, this, 0);
    if (libusb_submit_transfer(s.transfer) == 0) {
      s.submitted = true;
    } else {
      lose_device();
    }
  }
  void submit_out_in_order() {
    if (!connected) return;
    for (;;) {
      OutSlot* next = next_queued(out);
      if (next == nullptr) return;
      libusb_fill_bulk_transfer(next->transfer, handle, ep_out, next->buffer.data(),
                                static_cast<int>(next->length), on_out, this, 0);
      // A transfer of whole packets ends with a zero-length packet (ICD §7), which the host
      // controller sends when usbfs passes it URB_ZERO_PACKET.
      next->transfer->flags = usb_needs_zero_length_packet(next->length, stats.max_packet_out)
                                  ? std::uint8_t{LIBUSB_TRANSFER_ADD_ZERO_PACKET}
                                  : std::uint8_t{0};
      if (libusb_submit_transfer(next->transfer) != 0) {
        lose_device();
        return;
      }
      next->state = OutSlot::State::in_flight;
    }
  }
  void lose_device() {
    if (!connected) return;
    connected = false;
    ++stats.disconnects;
    for (InSlot& s : in) {
      if (s.submitted) libusb_cancel_transfer(s.transfer);
    }
    for (OutSlot& s : out) {
      if (s.state == OutSlot::State::in_flight) libusb_cancel_transfer(s.transfer);
    }
    changed.notify_all();
  }
  bool push_rx(std::span<const std::uint8_t> bytes) {
    if (!rx.push(bytes, realtime_now_ns())) return false;
    changed.notify_all();
    return true;
  }

  // --- libusb callbacks (event thread) ------------------------------------------------------
  void in_done(libusb_transfer* t) {
    std::lock_guard lock(mutex);
    InSlot* slot = nullptr;
    for (InSlot& s : in) {
      if (s.transfer == t) slot = &s;
    }
    slot->submitted = false;
    if (t->status == LIBUSB_TRANSFER_COMPLETED) {
      // Every transfer's bytes as they are; a zero-length packet ended one with none.
      if (t->actual_length > 0 &&
          !push_rx({t->buffer, static_cast<std::size_t>(t->actual_length)})) {
        slot->held = true;  // resubmitted by receive() once there is room
        slot->held_order = next_held++;
        return;
      }
      submit_in(*slot);
    } else if (t->status != LIBUSB_TRANSFER_CANCELLED && t->status != LIBUSB_TRANSFER_TIMED_OUT) {
      lose_device();
    }
  }
  void out_done(libusb_transfer* t) {
    std::lock_guard lock(mutex);
    for (OutSlot& s : out) {
      if (s.transfer != t) continue;
      const bool acknowledged =
          t->status == LIBUSB_TRANSFER_COMPLETED && t->actual_length == static_cast<int>(s.length);
      // Not acknowledged: queued again, goes out again after the reconnection.
      settle(s, acknowledged, stats.acknowledged, stats.retransmitted);
      if (!acknowledged) lose_device();
    }
    changed.notify_all();
  }

  // --- event thread ---------------------------------------------------------------------------
  bool any_submitted() const {
    for (const InSlot& s : in) {
      if (s.submitted) return true;
    }
    for (const OutSlot& s : out) {
      if (s.state == OutSlot::State::in_flight) return true;
    }
    return false;
  }
  void close_handle_locked(std::unique_lock<std::mutex>& lock) {
    // Wait for every cancelled transfer to come back before the handle goes.
    while (any_submitted()) {
      lock.unlock();
      timeval tv{0, kEventTimeoutUs};
      libusb_handle_events_timeout_completed(ctx, &tv, nullptr);
      lock.lock();
    }
    if (handle != nullptr) {
      libusb_device_handle* h = handle;
      handle = nullptr;
      lock.unlock();
      libusb_release_interface(h, config.interface_number);
      libusb_close(h);
      lock.lock();
      close_wrapped_fd();
    }
  }
  void close_wrapped_fd() {
    if (wrapped_fd >= 0) ::close(wrapped_fd);
    wrapped_fd = -1;
  }
  // libusb keeps its device list current through hotplug events; where those do not arrive (no
  // udev, as in the VM rig) a device that appeared after libusb_init is never listed. Then find
  // it in sysfs, open its usbfs node ourselves and hand the descriptor to libusb.
  libusb_device_handle* open_through_sysfs() {
    namespace fs = std::filesystem;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator("/sys/bus/usb/devices", ec)) {
      auto read_hex = [&](const char* name) {
        std::ifstream f(e.path() / name);
        unsigned v = 0;
        f >> std::hex >> v;
        return f ? v : 0xFFFFFFFFU;
      };
      auto read_dec = [&](const char* name) {
        std::ifstream f(e.path() / name);
        unsigned v = 0;
        f >> v;
        return f ? v : 0U;
      };
      if (read_hex("idVendor") != config.vendor_id || read_hex("idProduct") != config.product_id)
        continue;
      char node[64];
      std::snprintf(node, sizeof node, "/dev/bus/usb/%03u/%03u", read_dec("busnum"),
                    read_dec("devnum"));
      const int fd = ::open(node, O_RDWR | O_CLOEXEC);
      if (fd < 0) {
        note(std::string("open ") + node + ": " + std::strerror(errno));
        continue;
      }
      libusb_device_handle* h = nullptr;
      if (const int r = libusb_wrap_sys_device(ctx, static_cast<intptr_t>(fd), &h); r != 0) {
        note(std::string("libusb_wrap_sys_device: ") + libusb_error_name(r));
        ::close(fd);
        continue;
      }
      wrapped_fd = fd;
      return h;
    }
    return nullptr;
  }
  void register_hotplug() {
    if (libusb_has_capability(LIBUSB_CAP_HAS_HOTPLUG) != 0) {
      hotplug_registered =
          libusb_hotplug_register_callback(
              ctx, LIBUSB_HOTPLUG_EVENT_DEVICE_LEFT, LIBUSB_HOTPLUG_NO_FLAGS, config.vendor_id,
              config.product_id, LIBUSB_HOTPLUG_MATCH_ANY, &Impl::on_hotplug, this, &hotplug) == 0;
    }
  }
  // Opens the device if present; called without the mutex.
  void note(const std::string& why) {
    std::lock_guard lock(mutex);
    last_open_failure = why;
  }
  bool try_open() {
    libusb_device** list = nullptr;
    const ssize_t n = libusb_get_device_list(ctx, &list);
    libusb_device_handle* h = nullptr;
    int open_error = 0;
    bool seen = false;
    for (ssize_t i = 0; i < n && h == nullptr; ++i) {
      libusb_device_descriptor dd{};
      if (libusb_get_device_descriptor(list[i], &dd) != 0) continue;
      if (dd.idVendor != config.vendor_id || dd.idProduct != config.product_id) continue;
      seen = true;
      open_error = libusb_open(list[i], &h);
    }
    if (list != nullptr) libusb_free_device_list(list, 1);
    if (h == nullptr && !seen) h = open_through_sysfs();
    if (h == nullptr) {
      note(!seen ? "not in libusb's device list (" + std::to_string(n) + " devices) nor in sysfs"
                 : std::string("libusb_open: ") + libusb_error_name(open_error));
      return false;
    }
    libusb_set_auto_detach_kernel_driver(h, 1);
    if (const int e = libusb_claim_interface(h, config.interface_number); e != 0) {
      note(std::string("libusb_claim_interface: ") + libusb_error_name(e));
      libusb_close(h);
      close_wrapped_fd();
      return false;
    }
    libusb_config_descriptor* cd = nullptr;
    std::uint8_t found_in = 0;
    std::uint8_t found_out = 0;
    std::uint16_t packet_in = 0;
    std::uint16_t packet_out = 0;
    if (libusb_get_active_config_descriptor(libusb_get_device(h), &cd) == 0) {
      for (int i = 0; i < cd->bNumInterfaces; ++i) {
        const libusb_interface& itf = cd->interface[i];
        for (int a = 0; a < itf.num_altsetting; ++a) {
          const libusb_interface_descriptor& d = itf.altsetting[a];
          if (d.bInterfaceNumber != config.interface_number) continue;
          for (int e = 0; e < d.bNumEndpoints; ++e) {
            const libusb_endpoint_descriptor& ep = d.endpoint[e];
            if ((ep.bmAttributes & LIBUSB_TRANSFER_TYPE_MASK) != LIBUSB_TRANSFER_TYPE_BULK)
              continue;
            if ((ep.bEndpointAddress & LIBUSB_ENDPOINT_IN) != 0) {
              found_in = ep.bEndpointAddress;
              packet_in = ep.wMaxPacketSize;
            } else {
              found_out = ep.bEndpointAddress;
              packet_out = ep.wMaxPacketSize;
            }
          }
        }
      }
      libusb_free_config_descriptor(cd);
    }
    if (found_in == 0 || found_out == 0) {
      note("no bulk IN and OUT endpoints in the active configuration");
      libusb_release_interface(h, config.interface_number);
      libusb_close(h);
      close_wrapped_fd();
      return false;
    }
    const int libusb_speed = libusb_get_device_speed(libusb_get_device(h));
    const UsbSpeed speed = libusb_speed >= LIBUSB_SPEED_LOW && libusb_speed <= LIBUSB_SPEED_SUPER
                               ? static_cast<UsbSpeed>(libusb_speed)
                               : UsbSpeed::unknown;
    std::lock_guard lock(mutex);
    handle = h;
    ep_in = found_in;
    ep_out = found_out;
    stats.speed = speed;
    stats.max_packet_in = packet_in;
    stats.max_packet_out = packet_out;
    connected = true;
    departed = false;
    if (ever_connected) ++stats.reconnects;
    ever_connected = true;
    for (InSlot& s : in) {
      if (!s.held) submit_in(s);
    }
    submit_out_in_order();
    changed.notify_all();
    return true;
  }
  void run() {
    auto last_try = std::chrono::steady_clock::now() - kReopenPeriod;
    while (!stop) {
      timeval tv{0, kEventTimeoutUs};
      libusb_handle_events_timeout_completed(ctx, &tv, nullptr);
      std::unique_lock lock(mutex);
      if (departed && connected) lose_device();
      if (!connected && handle != nullptr) close_handle_locked(lock);
      if (!connected && open && std::chrono::steady_clock::now() - last_try >= kReopenPeriod) {
        last_try = std::chrono::steady_clock::now();
        lock.unlock();
        static_cast<void>(try_open());
      }
    }
  }
};

UsbHostLink::UsbHostLink(const UsbHostConfig& config) : impl_(std::make_unique<Impl>()) {
  if (config.max_payload_bytes < 1 || config.max_payload_bytes > kUsbMaxPayloadBytes) {
    throw std::invalid_argument("UsbHostConfig.max_payload_bytes must be in [1, " +
                                std::to_string(kUsbMaxPayloadBytes) + "], got " +
                                std::to_string(config.max_payload_bytes));
  }
  if (config.in_flight_in < 1 || config.out_slots < 1 || config.receive_queue < 1) {
    throw std::invalid_argument(
        "UsbHostConfig.in_flight_in, out_slots and receive_queue must be >= 1");
  }
  Impl& m = *impl_;
  m.config = config;
  if (libusb_init(&m.ctx) != 0) throw std::runtime_error("UsbHostLink: libusb_init failed");
  const std::size_t read_bytes = usb_read_capacity(config.max_payload_bytes);
  m.in.resize(config.in_flight_in);
  for (Impl::InSlot& s : m.in) {
    s.transfer = libusb_alloc_transfer(0);
    s.buffer.resize(read_bytes);
  }
  m.out.resize(config.out_slots);
  for (Impl::OutSlot& s : m.out) {
    s.transfer = libusb_alloc_transfer(0);
    s.buffer.resize(config.max_payload_bytes);
  }
  m.rx = MessageRing(config.receive_queue, read_bytes);
  m.register_hotplug();
  m.events = std::thread([&m] { m.run(); });
  if (!wait_connected(config.open_timeout)) {
    const std::string why = [&m] {
      std::lock_guard lock(m.mutex);
      return m.last_open_failure;
    }();
    close();
    m.last_open_failure = why;
    throw std::runtime_error("UsbHostLink: no USB device " + hex4(config.vendor_id) + ":" +
                             hex4(config.product_id) + " with bulk IN and OUT on interface " +
                             std::to_string(config.interface_number) + " appeared within " +
                             std::to_string(config.open_timeout.count()) +
                             " ms (last attempt: " + m.last_open_failure + ")");
  }
}

UsbHostLink::~UsbHostLink() {
  close();
  Impl& m = *impl_;
  for (auto& s : m.in) libusb_free_transfer(s.transfer);
  for (auto& s : m.out) libusb_free_transfer(s.transfer);
  if (m.hotplug_registered) libusb_hotplug_deregister_callback(m.ctx, m.hotplug);
  if (m.ctx != nullptr) libusb_exit(m.ctx);
}

LinkStatus UsbHostLink::send(const Frame& frame) {
  Impl& m = *impl_;
  std::lock_guard lock(m.mutex);
  const LinkStatus check = check_frame(frame, m.config.max_payload_bytes);
  if (check != LinkStatus::ok || frame.id != 0 || frame.flags != 0) {
    ++m.counters.errors;
    return check != LinkStatus::ok ? check : LinkStatus::malformed;
  }
  if (!m.open) return LinkStatus::closed;
  if (!m.connected) return LinkStatus::peer_closed;
  if (queue_message(m.out, frame.payload, m.next_order) == nullptr) {
    ++m.counters.backpressure;
    return LinkStatus::would_block;
  }
  ++m.counters.sent;
  m.submit_out_in_order();
  return LinkStatus::ok;
}

LinkStatus UsbHostLink::receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) {
  Impl& m = *impl_;
  std::lock_guard lock(m.mutex);
  if (!m.open) return LinkStatus::closed;
  if (m.rx.empty()) return m.connected ? LinkStatus::would_block : LinkStatus::peer_closed;
  // The transfer is copied out before a held one may take its place.
  const LinkStatus popped = m.rx.pop(buffer, out);
  // Room again: the oldest held IN transfer goes in (several transfers in flight may all have
  // found the queue full; they go in the order they were held), and it is resubmitted.
  Impl::InSlot* oldest = nullptr;
  for (Impl::InSlot& s : m.in) {
    if (s.held && (oldest == nullptr || s.held_order < oldest->held_order)) oldest = &s;
  }
  if (oldest != nullptr && m.push_rx({oldest->transfer->buffer,
                                      static_cast<std::size_t>(oldest->transfer->actual_length)})) {
    oldest->held = false;
    m.submit_in(*oldest);
  }
  if (popped == LinkStatus::oversized) {
    ++m.counters.rejected;
    return LinkStatus::oversized;
  }
  ++m.counters.received;
  return LinkStatus::ok;
}

bool UsbHostLink::wait_readable(std::chrono::nanoseconds timeout) {
  Impl& m = *impl_;
  std::unique_lock lock(m.mutex);
  return m.changed.wait_for(lock, timeout,
                            [&] { return !m.open || !m.rx.empty() || !m.connected; });
}

bool UsbHostLink::wait_connected(std::chrono::nanoseconds timeout) const {
  Impl& m = *impl_;
  std::unique_lock lock(m.mutex);
  return m.changed.wait_for(lock, timeout, [&] { return m.connected; });
}

LinkCounters UsbHostLink::counters() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->counters;
}

UsbHostStats UsbHostLink::stats() const {
  std::lock_guard lock(impl_->mutex);
  UsbHostStats s = impl_->stats;
  s.connected = impl_->connected;
  return s;
}

std::size_t UsbHostLink::unacknowledged() const {
  std::lock_guard lock(impl_->mutex);
  std::size_t n = 0;
  for (const auto& s : impl_->out) n += s.state != Impl::OutSlot::State::free ? 1U : 0U;
  return n;
}

std::size_t UsbHostLink::max_payload_bytes() const { return impl_->config.max_payload_bytes; }

void UsbHostLink::close() {
  Impl& m = *impl_;
  {
    std::unique_lock lock(m.mutex);
    if (!m.open) return;
    m.open = false;
    m.lose_device();
    m.changed.notify_all();
  }
  m.stop = true;
  if (m.events.joinable()) m.events.join();
  std::unique_lock lock(m.mutex);
  m.close_handle_locked(lock);
}

}  // namespace lidar_hil::drivers

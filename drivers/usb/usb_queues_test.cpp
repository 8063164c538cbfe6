#include "drivers/usb/usb_queues.hpp"

#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

namespace lidar_hil::drivers {
namespace {

std::vector<SendSlot> slots(std::size_t n) {
  std::vector<SendSlot> v(n);
  for (SendSlot& s : v) s.buffer.resize(64);
  return v;
}

// USB 2.0 5.8.3: a bulk transfer ends with a packet shorter than wMaxPacketSize; one of whole
// packets needs a zero-length packet after it, whatever the speed's packet size.
TEST(UsbBulk, AZeroLengthPacketFollowsATransferOfWholePackets) {
  for (const std::uint16_t packet : {std::uint16_t{64}, std::uint16_t{512}}) {
    SCOPED_TRACE(packet);
    EXPECT_TRUE(usb_needs_zero_length_packet(packet, packet));
    EXPECT_TRUE(usb_needs_zero_length_packet(2048, packet));  // the ICD's largest frame
    EXPECT_FALSE(usb_needs_zero_length_packet(packet - 1, packet));
    EXPECT_FALSE(usb_needs_zero_length_packet(packet + 1U, packet));
    EXPECT_FALSE(usb_needs_zero_length_packet(0, packet));  // an empty transfer is one
  }
  // 576 bytes: 9 full-speed packets, but a high-speed packet and a short one.
  EXPECT_TRUE(usb_needs_zero_length_packet(576, 64));
  EXPECT_FALSE(usb_needs_zero_length_packet(576, 512));
  // Only the packet-size bits count (11 and 12 are high-bandwidth transactions).
  EXPECT_TRUE(usb_needs_zero_length_packet(512, 0x1200));
  // Not known: one after every transfer (one too many is harmless, one too few holds data back).
  EXPECT_TRUE(usb_needs_zero_length_packet(39, 0));
}

// A read that ends inside a packet overflows on a longer transfer; one of whole packets does not.
TEST(UsbBulk, ReadsAreWholePacketsAndFitTheirBuffer) {
  EXPECT_EQ(usb_read_bytes(2048, 512), 2048U);
  EXPECT_EQ(usb_read_bytes(2048, 64), 2048U);
  EXPECT_EQ(usb_read_bytes(1000, 512), 1024U);
  EXPECT_EQ(usb_read_bytes(1000, 64), 1024U);
  EXPECT_EQ(usb_read_bytes(100, 64), 128U);
  EXPECT_EQ(usb_read_bytes(1, 8), 8U);
  EXPECT_EQ(usb_read_bytes(1000, 0), 1024U);  // not known: whole 1024-byte packets
  EXPECT_EQ(usb_read_bytes(1025, 0), 2048U);
  for (const std::size_t n : {std::size_t{1}, std::size_t{1000}, std::size_t{2048}}) {
    for (std::uint16_t p = 0; p <= kUsbMaxPacketSizeMask; ++p) {
      EXPECT_LE(usb_read_bytes(n, p), usb_read_capacity(n)) << n << " " << p;
    }
  }
}

TEST(SendSlots, QueuedInSendOrderAndRefusedWhenAllBusy) {
  auto v = slots(3);
  std::uint64_t next = 0;
  const std::uint8_t a[1] = {1};
  SendSlot* first = queue_message(v, a, next);
  SendSlot* second = queue_message(v, a, next);
  SendSlot* third = queue_message(v, a, next);
  ASSERT_NE(first, nullptr);
  ASSERT_NE(third, nullptr);
  EXPECT_EQ(queue_message(v, a, next), nullptr);
  // The payload as it is: the transfer carries exactly its bytes (no header of the link's).
  EXPECT_EQ(first->length, 1U);
  EXPECT_EQ(first->buffer[0], 1U);
  EXPECT_EQ(next_queued(v), first);
  first->state = SendSlot::State::in_flight;
  EXPECT_EQ(next_queued(v), second);
  second->state = SendSlot::State::in_flight;
  third->state = SendSlot::State::in_flight;
  EXPECT_EQ(next_queued(v), nullptr);
}

// A transfer cut by a disconnect goes back in its place: before anything sent after it, even a
// message queued in a slot that comes earlier in the vector.
TEST(SendSlots, AnUnacknowledgedMessageGoesAgainBeforeLaterOnes) {
  auto v = slots(3);
  std::uint64_t next = 0;
  std::uint64_t acknowledged = 0;
  std::uint64_t resent = 0;
  const std::uint8_t a[1] = {1};
  SendSlot* m0 = queue_message(v, a, next);  // slot 0, order 0
  SendSlot* m1 = queue_message(v, a, next);  // slot 1, order 1
  m0->state = m1->state = SendSlot::State::in_flight;
  settle(*m0, true, acknowledged, resent);   // slot 0 free again
  SendSlot* m2 = queue_message(v, a, next);  // slot 0, order 2
  ASSERT_EQ(m2, m0);
  settle(*m1, false, acknowledged, resent);  // cut: queued again, order 1
  EXPECT_EQ(next_queued(v), m1);
  EXPECT_TRUE(m1->resent);
  m1->state = SendSlot::State::in_flight;
  settle(*m1, true, acknowledged, resent);
  EXPECT_EQ(acknowledged, 2U);
  EXPECT_EQ(resent, 1U);
  EXPECT_FALSE(m1->resent);
  EXPECT_EQ(m1->state, SendSlot::State::free);
  EXPECT_EQ(next_queued(v), m2);
}

TEST(MessageRing, FifoBoundedAndStamped) {
  MessageRing r(3, 16);
  for (std::uint8_t i = 0; i < 3; ++i) {
    const std::uint8_t m[2] = {i, static_cast<std::uint8_t>(i + 100)};
    ASSERT_TRUE(r.push(m, 1000 + i));
  }
  const std::uint8_t extra[1] = {9};
  EXPECT_FALSE(r.push(extra, 0));
  EXPECT_TRUE(r.full());
  std::uint8_t buf[16];
  ReceivedFrame f;
  for (std::uint8_t i = 0; i < 3; ++i) {
    ASSERT_EQ(r.pop(buf, f), LinkStatus::ok);
    EXPECT_EQ(buf[0], i);
    EXPECT_EQ(buf[1], i + 100);
    EXPECT_EQ(f.size, 2U);
    EXPECT_EQ(f.rx_time_ns, 1000 + i);
  }
  EXPECT_EQ(r.pop(buf, f), LinkStatus::would_block);
}

// The host link pushes a held transfer's message as soon as receive() has made room: the
// message being returned must be out by then, not overwritten by the newcomer.
TEST(MessageRing, PushRightAfterPopDoesNotOverwriteTheMessageReturned) {
  MessageRing r(2, 4);
  const std::uint8_t a[1] = {0xA};
  const std::uint8_t b[1] = {0xB};
  const std::uint8_t c[1] = {0xC};
  ASSERT_TRUE(r.push(a, 1));
  ASSERT_TRUE(r.push(b, 2));
  std::uint8_t buf[4];
  ReceivedFrame f;
  ASSERT_EQ(r.pop(buf, f), LinkStatus::ok);
  ASSERT_TRUE(r.push(c, 3));  // takes the place `a` had
  EXPECT_EQ(buf[0], 0xA);
  ASSERT_EQ(r.pop(buf, f), LinkStatus::ok);
  EXPECT_EQ(buf[0], 0xB);
  ASSERT_EQ(r.pop(buf, f), LinkStatus::ok);
  EXPECT_EQ(buf[0], 0xC);
}

TEST(MessageRing, OversizedMessagesAreRefusedOrDiscarded) {
  MessageRing r(2, 4);
  const std::uint8_t five[5] = {};
  EXPECT_FALSE(r.push(five, 0));
  const std::uint8_t four[4] = {1, 2, 3, 4};
  ASSERT_TRUE(r.push(four, 0));
  ASSERT_TRUE(r.push({four, 1}, 0));
  std::uint8_t small[2];
  ReceivedFrame f;
  EXPECT_EQ(r.pop(small, f), LinkStatus::oversized);  // discarded
  ASSERT_EQ(r.pop(small, f), LinkStatus::ok);
  EXPECT_EQ(f.size, 1U);
  EXPECT_TRUE(r.empty());
  EXPECT_THROW(MessageRing(0, 4), std::invalid_argument);
  EXPECT_THROW(MessageRing(4, 0), std::invalid_argument);
}

}  // namespace
}  // namespace lidar_hil::drivers

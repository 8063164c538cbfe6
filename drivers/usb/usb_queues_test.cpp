#include "drivers/usb/usb_queues.hpp"

#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

namespace lidar_hil::drivers {
namespace {

std::vector<SendSlot> slots(std::size_t n) {
  std::vector<SendSlot> v(n);
  for (SendSlot& s : v) s.buffer.resize(usb_transfer_bytes(64));
  return v;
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
  EXPECT_EQ(first->length, usb_transfer_bytes(1));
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

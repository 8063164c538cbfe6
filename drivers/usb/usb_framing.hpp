// How the USB links put one message in one bulk transfer. A bulk transfer ends at a short
// packet, so a message whose transfer would be a whole number of max-size packets would run into
// the next one unless a zero-length packet followed it — which FunctionFS cannot be asked for.
// So each transfer is: u16 little-endian payload length, u8 flags (0), u8 pad count (0 or 1),
// the payload, and one pad byte when 4 + length is a multiple of 64 (the full-speed bulk packet;
// 512, high speed, is a multiple of it). A receiver checks that the transfer length is exactly
// 4 + length + pad; anything else (a transfer cut by a disconnect, junk) is malformed.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace lidar_hil::drivers {

inline constexpr std::size_t kUsbFrameHeaderBytes = 4;
inline constexpr std::size_t kUsbFullSpeedBulkPacket = 64;  // [bytes]
// [bytes] the largest payload a transfer carries (its u16 length, the header and a pad byte
// within 65535)
inline constexpr std::size_t kUsbMaxPayloadBytes = 65530;

// [bytes] the transfer carrying `payload_bytes`.
[[nodiscard]] std::size_t usb_transfer_bytes(std::size_t payload_bytes) noexcept;
// Writes the transfer into `out` (at least usb_transfer_bytes long); returns its length.
[[nodiscard]] std::size_t usb_frame(std::span<const std::uint8_t> payload,
                                    std::span<std::uint8_t> out) noexcept;
// The payload of one received transfer, or an empty optional-like false when malformed.
[[nodiscard]] bool usb_unframe(std::span<const std::uint8_t> transfer,
                               std::span<const std::uint8_t>& payload) noexcept;

}  // namespace lidar_hil::drivers

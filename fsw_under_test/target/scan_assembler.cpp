#include "fsw_under_test/target/scan_assembler.hpp"

#include <algorithm>

#include "protocols/body_codec.hpp"
#include "protocols/quantization.hpp"

namespace lidar_hil::target {
namespace {

hazard::SensorPose pose_of(const protocols::ScanHeader& h) {
  using protocols::kPositionLsb_m;
  using protocols::kQuaternionLsb;
  hazard::SensorPose pose;
  pose.time_s = protocols::ns_to_time(h.start_time_ns);
  pose.position_m = {h.sensor_position_mm.x * kPositionLsb_m,
                     h.sensor_position_mm.y * kPositionLsb_m,
                     h.sensor_position_mm.z * kPositionLsb_m};
  pose.q_ls = Eigen::Quaterniond(
      h.sensor_attitude.w * kQuaternionLsb, h.sensor_attitude.x * kQuaternionLsb,
      h.sensor_attitude.y * kQuaternionLsb, h.sensor_attitude.z * kQuaternionLsb);
  const double norm = pose.q_ls.norm();
  if (norm > 0.0) {
    pose.q_ls.coeffs() /= norm;
  } else {
    pose.q_ls = Eigen::Quaterniond::Identity();
  }
  return pose;
}

}  // namespace

void ScanAssembler::initialise(int max_samples) {
  capacity_ = std::max(max_samples, 0);
  const auto n = static_cast<std::size_t>(capacity_);
  codes_.assign(n, protocols::SampleCode{});
  present_.assign(n, 0);
  out_.assign(n, hazard::LidarSample{});
  active_ = false;
}

AssemblyEvent ScanAssembler::on_header(const protocols::ScanHeader& header) {
  if (active_ && header.scan_id == header_.scan_id) {
    ++counters_.headers_duplicated;  // a repeated header must not restart the scan
    return AssemblyEvent::ignored_duplicate;
  }
  if (active_) {
    complete(false, 0);
    ++counters_.scans_end_lost;
    completed_by_header_ = true;
  }
  const long long expected =
      static_cast<long long>(header.samples_per_line) * static_cast<long long>(header.lines);
  if (expected <= 0 || expected > capacity_ || !protocols::is_valid(header.quantization) ||
      header.pulse_period_ns == 0) {
    ++counters_.headers_rejected;
    return AssemblyEvent::rejected_header;
  }
  header_ = header;
  expected_ = static_cast<int>(expected);
  received_ = 0;
  std::fill_n(present_.begin(), expected_, std::uint8_t{0});
  active_ = true;
  ++counters_.scans_started;
  return AssemblyEvent::started;
}

AssemblyEvent ScanAssembler::on_block(const protocols::SampleBlock& block) {
  if (!active_) {
    ++counters_.stray_messages;
    return AssemblyEvent::ignored_no_scan;
  }
  // CAN links carry only the low 16 bits of the scan id.
  if (block.scan_id != header_.scan_id && block.scan_id != (header_.scan_id & 0xFFFFU)) {
    ++counters_.stray_messages;
    return AssemblyEvent::ignored_other_id;
  }
  const std::uint64_t last = static_cast<std::uint64_t>(block.first_sample_index) + block.count;
  if (block.count > protocols::kMaxSamplesPerBlock ||
      last > static_cast<std::uint64_t>(expected_)) {
    ++counters_.blocks_rejected;
    return AssemblyEvent::rejected_block;
  }
  for (std::uint16_t i = 0; i < block.count; ++i) {
    const std::size_t k = block.first_sample_index + i;
    if (present_[k] != 0) {
      ++counters_.samples_duplicated;
      continue;
    }
    present_[k] = 1;
    codes_[k] = block.samples[i];
    ++received_;
    ++counters_.samples_received;
  }
  return AssemblyEvent::accepted;
}

AssemblyEvent ScanAssembler::on_end(const protocols::ScanEnd& end) {
  if (!active_) {
    ++counters_.stray_messages;
    return AssemblyEvent::ignored_no_scan;
  }
  if (end.scan_id != header_.scan_id && end.scan_id != (header_.scan_id & 0xFFFFU)) {
    ++counters_.stray_messages;
    return AssemblyEvent::ignored_other_id;
  }
  complete(true, end.samples_crc32c);
  return AssemblyEvent::completed;
}

AssemblyEvent ScanAssembler::poll(double now_s, double grace_s) {
  if (!active_) {
    return AssemblyEvent::ignored_no_scan;
  }
  const double last_pulse_s =
      protocols::ns_to_time(header_.start_time_ns) +
      static_cast<double>(expected_ - 1) * header_.pulse_period_ns * protocols::kTimeLsb_s;
  if (now_s <= last_pulse_s + grace_s) {
    return AssemblyEvent::accepted;
  }
  complete(false, 0);
  ++counters_.scans_end_lost;
  return AssemblyEvent::completed;
}

AssemblyEvent ScanAssembler::give_up() {
  if (!active_) {
    return AssemblyEvent::ignored_no_scan;
  }
  complete(false, 0);
  ++counters_.scans_end_lost;
  ++counters_.scans_stalled;
  return AssemblyEvent::completed;
}

void ScanAssembler::complete(bool end_received, std::uint32_t end_crc) {
  active_ = false;
  const double start_s = protocols::ns_to_time(header_.start_time_ns);
  const double period_s = header_.pulse_period_ns * protocols::kTimeLsb_s;
  int written = 0;
  protocols::ScanCrc crc;
  for (int k = 0; k < expected_; ++k) {
    const auto ku = static_cast<std::size_t>(k);
    if (present_[ku] == 0) {
      continue;
    }
    const protocols::SampleCode& code = codes_[ku];
    crc.add(std::span<const protocols::SampleCode>(&code, 1));
    const protocols::SampleValue v = protocols::code_to_sample(code, header_.quantization);
    hazard::LidarSample& s = out_[static_cast<std::size_t>(written++)];
    s.pulse_time_s = start_s + k * period_s;
    s.range_m = static_cast<float>(v.range_m);
    s.theta_rad = static_cast<float>(v.theta_rad);
    s.phi_rad = static_cast<float>(v.phi_rad);
    s.flags = 0;
    if ((v.flags & protocols::kFlagNoReturn) == 0) {
      s.flags |= hazard::kSampleValid;
    }
    if ((v.flags & protocols::kFlagSaturated) != 0) {
      s.flags |= hazard::kSampleSaturated;
    }
    if ((v.flags & protocols::kFlagMultipleReturn) != 0) {
      s.flags |= hazard::kSampleMultipleReturns;
    }
  }
  completed_ = CompletedScan{};
  completed_.scan_id = header_.scan_id;
  completed_.start_time_s = start_s;
  completed_.end_time_s = start_s + (expected_ - 1) * period_s;
  completed_.expected_samples = expected_;
  completed_.received_samples = received_;
  completed_.end_received = end_received;
  completed_.first_pulse_pose = pose_of(header_);
  completed_.samples =
      std::span<const hazard::LidarSample>(out_.data(), static_cast<std::size_t>(written));
  counters_.samples_missing += static_cast<std::uint64_t>(expected_ - received_);
  if (received_ == expected_ && end_received) {
    completed_.crc_checked = true;
    completed_.crc_ok = crc.value() == end_crc;
    if (completed_.crc_ok) {
      ++counters_.scans_complete;
    } else {
      ++counters_.scans_crc_mismatch;
    }
  } else {
    ++counters_.scans_partial;
  }
}

}  // namespace lidar_hil::target

#include "devices/teleop_master.h"

#include <algorithm>

namespace acus::devices {

TeleopMaster::TeleopMaster(const TeleopMasterParams& params, HapticMaster& master,
                           DatagramTransport& link)
    : p_(params), master_(master), link_(link), rx_(PacketType::kFeedback, params.gate) {}

void TeleopMaster::receive(double now) {
  while (auto n = link_.receive(buffer_)) {
    const std::span<const uint8_t> bytes(buffer_.data(), std::min(*n, buffer_.size()));
    Packet pk;
    if (rx_.receive(bytes, now, pk) != DropReason::kNone) continue;
    const FeedbackPayload& f = pk.feedback;
    status_.slave_state = f.state;
    status_.slave_flags = f.flags;
    status_.fault_joint = f.fault_joint == 0xFF ? -1 : f.fault_joint;
    status_.slave_tool_position = f.tool_position;
    status_.last_feedback_time = now;
    feedback_force_ = f.force;
    echo_ns_ = pk.header.send_time_ns;
    if (pk.header.echo_time_ns != 0) rtt_.record(now - from_wire_time(pk.header.echo_time_ns));
  }
}

void TeleopMaster::send_command(const MasterSample& s, double now) {
  CommandPayload c;
  c.mode = p_.mode;
  const Eigen::Vector3d pos = s.pose.translation();
  const Eigen::Quaterniond q(s.pose.linear());
  if (p_.mode == CommandMode::kIncrement) {
    c.position = pos - sent_position_;
    c.orientation = (q * sent_orientation_.conjugate()).normalized();
  } else {
    c.position = pos;
    c.orientation = q.normalized();
  }
  sent_position_ = pos;
  sent_orientation_ = q;
  c.grasp = s.grasp;
  c.buttons = static_cast<uint8_t>((s.buttons.pedal ? kButtonPedal : 0) |
                                   (s.buttons.estop ? kButtonEStop : 0) |
                                   (s.buttons.reinit ? kButtonReinit : 0));
  PacketHeader h;
  h.type = PacketType::kCommand;
  h.sequence = ++sequence_;
  h.send_time_ns = to_wire_time(now);
  h.echo_time_ns = echo_ns_;
  encode_command(h, c, out_);
  ++rx_.stats().sent;
  if (!link_.send(out_)) ++rx_.stats().send_failed;
}

void TeleopMaster::render_force(double now) {
  const double dt = last_tick_ < 0.0 ? 0.0 : std::max(0.0, now - last_tick_);
  last_tick_ = now;
  status_.feedback_fresh =
      status_.last_feedback_time >= 0.0 && now - status_.last_feedback_time <= p_.watchdog;
  const bool valid = status_.feedback_fresh && status_.slave_state == SafetyState::kEngaged;
  if (valid) held_force_ = p_.force_scale * feedback_force_;
  const double rate = dt / p_.force_ramp_time;
  status_.force_gain = std::clamp(status_.force_gain + (valid ? rate : -rate), 0.0, 1.0);
  status_.force = master_.apply_force(status_.force_gain * held_force_);
}

void TeleopMaster::tick(double now) {
  link_.advance(now);
  receive(now);
  status_.last_sample = master_.read(now);
  send_command(status_.last_sample, now);
  render_force(now);
}

}  // namespace acus::devices

#include "devices/teleop_slave.h"

#include <algorithm>

namespace acus::devices {

TeleopSlave::TeleopSlave(const TeleopSlaveParams& params, SlaveRobot& robot,
                         DatagramTransport& link, ForceSource force)
    : p_(params), robot_(robot), link_(link), force_(std::move(force)),
      rx_(PacketType::kCommand, params.gate) {
  status_.tool_index = status_.target = robot_.tool_pose();
}

void TeleopSlave::receive(double now) {
  while (auto n = link_.receive(buffer_)) {
    const std::span<const uint8_t> bytes(buffer_.data(), std::min(*n, buffer_.size()));
    Packet pk;
    if (rx_.receive(bytes, now, pk) != DropReason::kNone) continue;
    const CommandPayload& c = pk.command;
    Eigen::Vector3d pos = c.position;
    Eigen::Quaterniond q = c.orientation;
    if (c.mode == CommandMode::kIncrement) {
      pos = status_.master_position + c.position;
      q = c.orientation * master_q_;
    }
    // a jump only matters while the robot follows the master
    if (have_master_ && safety_.state() == SafetyState::kEngaged &&
        (pos - status_.master_position).norm() > p_.max_master_jump) {
      rx_.reject(DropReason::kJump);
      ++status_.jump_rejections;
      pending_flags_ |= kFlagJumpRejected;
      continue;
    }
    link_.accept_peer();
    have_master_ = true;
    new_command_ = true;
    status_.master_position = pos;
    master_q_ = q.normalized();
    buttons_ = c.buttons;
    packet_reinit_ = packet_reinit_ || (c.buttons & kButtonReinit) != 0;
    status_.last_command_time = now;
    echo_ns_ = pk.header.send_time_ns;
  }
}

Pose TeleopSlave::mapped_target() const { return map_master(status_.master_position, master_q_); }

Pose TeleopSlave::map_master(const Eigen::Vector3d& position, const Eigen::Quaterniond& q) const {
  const Eigen::Matrix3d& R = p_.master_to_slave;
  Pose t = Pose::Identity();
  t.translation() = status_.tool_index.translation() +
                    p_.motion_scale * (R * (position - status_.master_index));
  const Eigen::Matrix3d dm = (q * master_index_q_.conjugate()).toRotationMatrix();
  Eigen::AngleAxisd ds(R * dm * R.transpose());
  ds.angle() *= p_.rotation_scale;
  t.linear() = ds.toRotationMatrix() * status_.tool_index.linear();
  return t;
}

void TeleopSlave::apply_event(SafetyEvent e, double now) {
  if (e == SafetyEvent::kNone) return;
  status_.last_event = e;
  status_.last_event_time = now;
  switch (e) {
    case SafetyEvent::kEStop:
      robot_.emergency_stop();  // brakes before this cycle's robot step: no motion
      break;
    case SafetyEvent::kReinit:
      robot_.reset();
      watchdog_flag_ = false;
      break;
    case SafetyEvent::kEngage:
      status_.master_index = status_.master_position;
      master_index_q_ = master_q_;
      status_.tool_index = robot_.tool_pose();
      watchdog_flag_ = false;
      new_command_ = true;
      break;
    case SafetyEvent::kWatchdog:
      ++status_.watchdog_trips;
      watchdog_flag_ = true;
      robot_.hold();
      break;
    case SafetyEvent::kDisengage:
      robot_.hold();
      break;
    default:
      break;
  }
}

void TeleopSlave::tick(double now) {
  link_.advance(now);
  new_command_ = false;
  packet_reinit_ = false;
  receive(now);

  SafetyInputs in;
  in.link_alive = have_master_ && now - status_.last_command_time <= p_.watchdog;
  in.pedal = (buttons_ & kButtonPedal) != 0;
  in.estop = local_estop_ || (in.link_alive && (buttons_ & kButtonEStop) != 0);
  in.reinit = local_reinit_ || packet_reinit_;
  in.robot_fault = robot_.status().faulted;
  local_estop_ = local_reinit_ = false;
  apply_event(safety_.update(in), now);

  if (safety_.state() == SafetyState::kEngaged && new_command_) {
    status_.target = mapped_target();
    ++status_.commands_applied;
    if (robot_.command(status_.target)) {
      ++status_.clamped_commands;
      pending_flags_ |= kFlagClamped;
    }
  }
  robot_.step(p_.period);
  if (robot_.status().speed_limited) pending_flags_ |= kFlagSpeedLimited;
  if (robot_.status().faulted && safety_.state() != SafetyState::kFault &&
      safety_.state() != SafetyState::kEStop) {
    SafetyInputs f = in;
    f.estop = f.reinit = false;
    f.robot_fault = true;
    apply_event(safety_.update(f), now);
  }
  status_.state = safety_.state();
  status_.fault = robot_.status().fault;
  if (have_master_) send_feedback(now);
}

void TeleopSlave::send_feedback(double now) {
  FeedbackPayload f;
  f.state = safety_.state();
  const int fj = robot_.status().fault_joint;
  f.fault_joint = fj < 0 ? 0xFF : static_cast<uint8_t>(fj);
  const Pose tool = robot_.tool_pose();
  Eigen::Vector3d force = force_ ? force_(tool) : Eigen::Vector3d::Zero();
  if (!force.allFinite()) {
    force.setZero();
    ++status_.invalid_forces;
    pending_flags_ |= kFlagForceInvalid;
  }
  f.force = p_.master_to_slave.transpose() * force;
  f.tool_position = tool.translation();
  f.flags = pending_flags_ | (watchdog_flag_ ? kFlagWatchdog : 0);
  status_.flags = f.flags;
  pending_flags_ = 0;
  PacketHeader h;
  h.type = PacketType::kFeedback;
  h.sequence = ++sequence_;
  h.send_time_ns = to_wire_time(now);
  h.echo_time_ns = echo_ns_;
  encode_feedback(h, f, out_);
  ++rx_.stats().sent;
  if (!link_.send(out_)) ++rx_.stats().send_failed;
}

}  // namespace acus::devices

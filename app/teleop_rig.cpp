#include "app/teleop_rig.h"

#include <algorithm>
#include <cmath>

#include "devices/needle_driver.h"
#include "devices/raven_arm.h"
#include "sim/core/units.h"

namespace acus::app {

namespace {

constexpr double kMaxStroke = 0.100;  // longest master stroke of the derived path [m]

devices::OperatorWaypoint waypoint(double t, double z, bool pedal) {
  devices::OperatorWaypoint w;
  w.time = t;
  w.position = Eigen::Vector3d(0.0, 0.0, z);
  w.buttons.pedal = pedal;
  return w;
}

}  // namespace

std::vector<devices::MasterSample> master_samples(const Recording& r) {
  std::vector<devices::MasterSample> out;
  out.reserve(r.ticks.size());
  for (const TickRecord& t : r.ticks) out.push_back(t.master);
  return out;
}

std::vector<devices::OperatorWaypoint> derived_operator_path(const Scenario& s) {
  const TeleopParams& tp = s.teleop;
  const ProcedureParams& p = s.procedure;
  const double travel = (p.standoff + p.insertion_depth) / tp.motion_scale;  // at the master
  const int strokes = std::max(1, static_cast<int>(std::ceil(travel / kMaxStroke - 1e-9)));
  const double d = travel / strokes;
  // the hand is limited to max_speed; the path asks for no more than 90% of it
  const double v = std::min(p.insertion_speed / tp.motion_scale, 0.9 * tp.op.max_speed);
  const double settle = tp.op.reaction_delay + 0.3;  // the delayed hand arrives, then a pause
  const double z0 = -0.5 * d;
  std::vector<devices::OperatorWaypoint> path;
  double t = 0.0;
  path.push_back(waypoint(t, z0, false));
  t = 0.2;
  path.push_back(waypoint(t, z0, true));  // pedal down: engage
  t = 0.3;
  for (int i = 0; i < strokes; ++i) {
    path.push_back(waypoint(t, z0, true));
    t += d / v;
    path.push_back(waypoint(t, z0 + d, true));
    t += settle;
    path.push_back(waypoint(t, z0 + d, false));  // pedal up (clutch out)
    if (i + 1 < strokes) {
      // back to the start with the pedal up (indexing), then down again
      t += 0.1;
      path.push_back(waypoint(t, z0 + d, false));
      t += d / (0.8 * tp.op.max_speed);
      path.push_back(waypoint(t, z0, false));
      t += settle;
      path.push_back(waypoint(t, z0, true));
      t += 0.1;
    }
  }
  return path;
}

double teleop_duration(const Scenario& s) {
  const auto path = s.teleop.path_from_procedure ? derived_operator_path(s) : s.teleop.op.path;
  return (path.empty() ? 0.0 : path.back().time) + 0.5;
}

std::unique_ptr<TeleopRig> TeleopRig::create(const Scenario& scenario,
                                             const Pose& world_from_robot,
                                             std::unique_ptr<devices::HapticMaster> master,
                                             std::string operator_kind, std::string* error) {
  const TeleopParams& tp = scenario.teleop;
  std::unique_ptr<TeleopRig> rig(new TeleopRig());
  rig->period_ = 1.0 / tp.device_rate;
  rig->world_from_robot_ = world_from_robot;
  const double needed = scenario.procedure.standoff + scenario.procedure.insertion_depth;

  // the robot
  if (tp.robot == "needle-driver") {
    const devices::NeedleDriverParams np = tp.needle_driver;
    if (needed > np.insertion.max + 1e-12) {
      if (error) {
        *error = scenario.path + ": procedure: standoff_mm + insertion_depth_mm = " +
                 std::to_string(units::to_mm(needed)) + " mm is beyond the needle driver's " +
                 std::to_string(units::to_mm(np.insertion.max)) + " mm of insertion";
      }
      return nullptr;
    }
    rig->robot_ = std::make_unique<devices::NeedleDriver>(np);
    rig->direct_capable_ = true;
  } else if (tp.robot == "raven") {
    // the remote centre of motion on the entry point, the tool axis along the insertion; the
    // insertion joint starts where the needle base is at the scripted start pose
    devices::RavenArmParams rp;
    const double length = scenario.model.needle.length;
    const double start = -(scenario.procedure.standoff + length);
    const double end = start + needed;
    if (start < rp.insertion.min - 1e-12 || end > rp.insertion.max + 1e-12) {
      if (error) {
        *error = scenario.path + ": the Raven arm's insertion joint (" +
                 std::to_string(units::to_mm(rp.insertion.min)) + " to " +
                 std::to_string(units::to_mm(rp.insertion.max)) +
                 " mm from the remote centre) cannot hold the needle base from " +
                 std::to_string(units::to_mm(start)) + " to " + std::to_string(units::to_mm(end)) +
                 " mm (needle.length_mm, procedure.standoff_mm, procedure.insertion_depth_mm)";
      }
      return nullptr;
    }
    rp.initial = {0.0, 0.0, start, 0.0};
    rig->robot_ = std::make_unique<devices::RavenArm>(rp);
    rig->world_from_robot_ = world_from_robot * Eigen::Translation3d(0.0, 0.0, -start);
  } else {
    if (error) *error = scenario.path + ": teleop.robot: '" + tp.robot + "' is not available";
    return nullptr;
  }

  // the master
  if (!master) {
    if (operator_kind.empty()) operator_kind = tp.operator_kind;
    if (operator_kind == "virtual") {
      auto v = std::make_unique<devices::VirtualMaster>(tp.master);
      rig->virtual_ = v.get();
      // the handle starts where the scripted path would (pedal up)
      const auto path = tp.path_from_procedure ? derived_operator_path(scenario) : tp.op.path;
      Pose start = Pose::Identity();
      if (!path.empty()) start.translation() = path.front().position;
      v->set_pose(start);
      master = std::move(v);
    } else {
      devices::ScriptedOperatorParams op = tp.op;
      if (tp.path_from_procedure) op.path = derived_operator_path(scenario);
      op.start_time = 0.0;  // the simulated clock
      master = std::make_unique<devices::ScriptedOperator>(op, tp.master);
      operator_kind = "scripted";
    }
  }
  rig->master_ = std::move(master);

  // link, ends, force feedback, sensor
  auto [a, b] = devices::make_memory_pair();
  rig->master_end_ = std::make_unique<devices::MemoryTransport>(std::move(a));
  rig->slave_end_ = std::make_unique<devices::MemoryTransport>(std::move(b));
  devices::DatagramTransport* master_link = rig->master_end_.get();
  devices::DatagramTransport* slave_link = rig->slave_end_.get();
  // [teleop] link_latency_ms / link_jitter_ms: each direction delayed (a remote console); the
  // watchdogs and the packets' age limit grow by the link's worst delay, so a steady link
  // stays engaged and a silent one still disengages 30 ms later than it would be due
  const double delay = tp.link.latency + tp.link.jitter;
  if (delay > 0.0) {
    devices::LinkImpairment to_slave = tp.link, to_master = tp.link;
    to_slave.seed = static_cast<uint64_t>(tp.op.seed) * 2 + 1;
    to_master.seed = static_cast<uint64_t>(tp.op.seed) * 2 + 2;
    rig->master_delay_ = std::make_unique<devices::ImpairedTransport>(*rig->master_end_, to_slave);
    rig->slave_delay_ = std::make_unique<devices::ImpairedTransport>(*rig->slave_end_, to_master);
    master_link = rig->master_delay_.get();
    slave_link = rig->slave_delay_.get();
  }
  devices::TeleopMasterParams mp;
  mp.force_scale = tp.force_scale;
  mp.watchdog += delay;
  mp.gate.max_age += delay;
  rig->teleop_master_ = std::make_unique<devices::TeleopMaster>(mp, *rig->master_, *master_link);
  devices::NeedleForceSourceParams fp;
  fp.world_from_robot = rig->world_from_robot_;
  rig->force_source_ = std::make_unique<devices::NeedleForceSource>(rig->mailbox_, fp);
  devices::TeleopSlaveParams sp;
  sp.period = rig->period_;
  sp.motion_scale = tp.motion_scale;
  sp.rotation_scale = tp.rotation_scale;
  sp.watchdog += delay;
  sp.gate.max_age += delay;
  TeleopRig* self = rig.get();
  rig->teleop_slave_ = std::make_unique<devices::TeleopSlave>(
      sp, *rig->robot_, *slave_link, [self](const Pose& tool) {
        self->last_environment_force_ = self->force_source_->force(tool);
        return self->last_environment_force_;
      });
  rig->sensor_ = std::make_unique<devices::ForceSensor>(scenario.force_sensor);

  TeleopView& v = rig->view_;
  v.enabled = true;
  v.operator_kind = operator_kind;
  v.robot = tp.robot;
  for (int i = 0; i < rig->robot_->joint_count(); ++i) v.joint_names.push_back(rig->robot_->joint_name(i));
  const Eigen::VectorXd q = rig->robot_->joint_positions();
  v.joints.assign(q.data(), q.data() + q.size());
  return rig;
}

void TeleopRig::describe(RecordingHeader& h) const {
  h.robot = view_.robot;
  h.operator_kind = view_.operator_kind;
  h.device_period = period_;
  h.joint_count = static_cast<uint32_t>(robot_->joint_count());
}

TeleopRig::~TeleopRig() { stop_thread(); }

void TeleopRig::set_drive(RobotDrive drive) {
  if (drive == RobotDrive::Direct && !direct_capable_) drive = RobotDrive::None;
  drive_.store(drive, std::memory_order_relaxed);
}

void TeleopRig::command_base(const Pose& world_base) {
  const Pose tool = world_from_robot_.inverse() * world_base;
  if (loop_) {
    direct_in_.write_slot() = tool;
    direct_in_.publish();
  } else {
    direct_target_ = tool;
  }
}

Pose TeleopRig::needle_base() const {
  return loop_ ? synced_base_ : world_from_robot_ * robot_->tool_pose();
}

bool TeleopRig::engaged_in_last_advance() {
  return loop_ ? engaged_since_sync_.exchange(false) : engaged_last_;
}

void TeleopRig::advance_to(double t, const sim::Snapshot& world, RecordingWriter* recorder) {
  engaged_last_ = false;
  // tick n is at n · period; llround keeps t = k·h from losing a tick to rounding
  const int64_t last = std::llround(t / period_);
  if (drive() == RobotDrive::Direct && direct_target_) {
    robot_->command(*direct_target_);
    direct_target_.reset();
  }
  for (; next_tick_ <= last; ++next_tick_) {
    tick(next_tick_, static_cast<double>(next_tick_) * period_, world, recorder, view_);
  }
}

void TeleopRig::start_thread(double sim_time, devices::DeviceLoopParams params) {
  if (loop_) return;
  synced_base_ = world_from_robot_ * robot_->tool_pose();
  thread_view_ = view_;
  thread_world_.time = sim_time;
  thread_world_.needle_base = synced_base_;  // until the first sync()
  thread_tick_ = next_tick_ - 1;
  // the device clock continues the simulated time from here
  clock_offset_ = devices::monotonic_now() - sim_time;
  params.period = period_;
  loop_ = std::make_unique<devices::DeviceLoop>(params, [this](double now) { thread_tick(now); });
  loop_->start();
}

void TeleopRig::stop_thread() {
  if (!loop_) return;
  loop_->stop();
  loop_.reset();
}

devices::DeviceLoopStats TeleopRig::loop_stats() const {
  return loop_ ? loop_->stats() : devices::DeviceLoopStats{};
}

void TeleopRig::sync(const sim::Snapshot& world) {
  WorldInput& w = world_in_.write_slot();
  w.time = world.time;
  w.needle_base = world.needle_base;
  w.base_force = world.base_force;
  w.base_torque = world.base_torque;
  world_in_.publish();
  if (out_.update()) {
    const DeviceOutput& o = out_.read();
    synced_base_ = o.needle_base;
    const std::string recording = view_.recording;
    view_ = o.view;
    view_.recording = recording;
  }
}

// One tick on the device thread: the newest inputs from the simulation thread, the tick on
// the device clock, the robot's pose and the view back.
void TeleopRig::thread_tick(double wall) {
  const double now = wall - clock_offset_;
  if (world_in_.update()) {
    const WorldInput& w = world_in_.read();
    thread_world_.time = w.time;
    thread_world_.needle_base = w.needle_base;
    thread_world_.base_force = w.base_force;
    thread_world_.base_torque = w.base_torque;
  }
  if (direct_in_.update() && drive() == RobotDrive::Direct) robot_->command(direct_in_.read());
  engaged_last_ = false;
  tick(++thread_tick_, now, thread_world_, nullptr, thread_view_);
  if (engaged_last_) engaged_since_sync_.store(true, std::memory_order_relaxed);
  DeviceOutput& o = out_.write_slot();
  o.needle_base = world_from_robot_ * robot_->tool_pose();
  o.view = thread_view_;  // the slot's vectors keep their capacity: no allocation after the first
  out_.publish();
}

void TeleopRig::tick(int64_t n, double now, const sim::Snapshot& world, RecordingWriter* recorder,
                     TeleopView& v) {
  switch (drive()) {
    case RobotDrive::Teleop:
      teleop_master_->tick(now);
      teleop_slave_->tick(now);
      break;
    case RobotDrive::Direct:
      robot_->step(period_);  // the same controller cycle as under TeleopSlave
      break;
    case RobotDrive::None: break;
  }
  const std::optional<devices::FtSample> ft = sensor_->sample(world, now);
  engaged_last_ = engaged_last_ || teleop_slave_->state() == devices::SafetyState::kEngaged;

  const devices::TeleopMasterStatus& ms = teleop_master_->status();
  const devices::TeleopSlaveStatus& ss = teleop_slave_->status();
  v.state = teleop_slave_->state();
  // the master's motion ahead of the link and the robot (issue 7): where its newest reading
  // will put the needle base once it arrives and the robot gets there
  if (v.state == devices::SafetyState::kEngaged && drive() == RobotDrive::Teleop) {
    const Pose& hand = ms.last_sample.pose;
    v.master_command =
        world_from_robot_ * teleop_slave_->map_master(hand.translation(),
                                                      Eigen::Quaterniond(hand.linear()));
  } else {
    v.master_command.reset();
  }
  v.pedal = ms.last_sample.buttons.pedal;
  v.master_position = ms.last_sample.pose.translation();
  v.master_force = ms.force;
  v.environment_force = last_environment_force_;
  const Eigen::VectorXd q = robot_->joint_positions();
  v.joints.assign(q.data(), q.data() + q.size());
  v.ticks = n;
  v.commands_applied = ss.commands_applied;
  v.clamped_commands = ss.clamped_commands;
  v.watchdog_trips = ss.watchdog_trips;
  v.fault = ss.fault.empty() ? robot_->status().fault : ss.fault;
  v.direct_clamped = robot_->status().clamped;
  if (ft) {
    v.has_ft = true;
    v.ft = *ft;
  }
  if (recorder) {
    TickRecord r;
    r.tick = n;
    r.time = now;
    r.master = ms.last_sample;
    r.master_force = ms.force;
    r.safety_state = static_cast<uint8_t>(v.state);
    r.flags = ss.flags;
    r.tool = robot_->tool_pose();
    r.joints = v.joints;
    r.environment_force = last_environment_force_;
    if (ft) {
      r.has_ft = true;
      r.ft << ft->force, ft->torque;
    }
    recorder->tick(r);
  }
}

}  // namespace acus::app

#pragma once
// app::TeleopRig: the teleoperation hardware of a session, in one process (issue 6, app
// wiring): a haptic master (scripted operator, virtual master or a recording) → TeleopMaster →
// an in-memory datagram link → TeleopSlave → the slave robot (needle driver or Raven-like arm)
// whose tool carries the needle base; the slave's force feedback comes from NeedleForceSource,
// i.e. from the simulation's last haptic problem re-solved at the robot's pose every tick; the
// force/torque sensor is sampled every tick from the last snapshot.
//
// The rig runs its device ticks on the simulated clock, in lock-step with the simulation: a
// session step of h seconds runs the ticks n with n·period in (t, t + h], then the simulation
// step commands the needle base where the robot's tool is. Nothing here reads a wall clock, so
// a session is a function of its scenario and its master readings: replaying the recorded
// readings reproduces it exactly (`acus replay`). The real-time 1 kHz thread (DeviceLoop) runs
// the same TeleopMaster/TeleopSlave calls in `acus master` / `acus slave` and the bench.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "app/recording.h"
#include "app/scenario.h"
#include "devices/datagram_transport.h"
#include "devices/force_sensor.h"
#include "devices/haptic_master.h"
#include "devices/needle_force_source.h"
#include "devices/slave_robot.h"
#include "devices/teleop_master.h"
#include "devices/teleop_slave.h"
#include "sim/simulation.h"
#include "sim/snapshot.h"

namespace acus::app {

/// What the panels and the report show of the teleoperation (a copy, published with the status).
struct TeleopView {
  bool enabled = false;
  std::string operator_kind;           // "scripted", "virtual" or "recorded"
  std::string robot;                   // "needle-driver" or "raven"
  devices::SafetyState state = devices::SafetyState::kInit;
  bool pedal = false;                  // the master's pedal in the last tick
  Eigen::Vector3d master_position = Eigen::Vector3d::Zero();  // handle, master frame [m]
  Eigen::Vector3d master_force = Eigen::Vector3d::Zero();     // rendered on the handle [N]
  Eigen::Vector3d environment_force = Eigen::Vector3d::Zero();  // on the tool, robot frame [N]
  std::vector<std::string> joint_names;
  std::vector<double> joints;          // measured joint positions [m or rad]
  int64_t ticks = 0;                   // device ticks so far
  uint64_t commands_applied = 0;
  uint64_t clamped_commands = 0;
  uint64_t watchdog_trips = 0;
  std::string fault;                   // the robot's fault message, empty when none
  bool has_ft = false;                 // a force/torque reading was taken
  devices::FtSample ft;                // the newest one
  std::string recording;               // file being recorded, empty when none
};

/// The master readings of a recording, for a RecordedMaster.
std::vector<devices::MasterSample> master_samples(const Recording& r);

/// The scripted operator's path derived from the procedure when the scenario gives no
/// [[teleop.waypoints]]: pedal down at 0.2 s, strokes of at most 100 mm at the master along +z
/// at the insertion speed divided by the motion scale (clutching back between strokes), a hold,
/// pedal up. The needle tip travels standoff + insertion depth, as in the scripted procedure.
std::vector<devices::OperatorWaypoint> derived_operator_path(const Scenario& s);

/// Simulated duration of a teleoperated session: the operator path's last waypoint plus 0.5 s.
double teleop_duration(const Scenario& s);

/// The teleoperation of one session (see the file comment).
class TeleopRig {
 public:
  /// Builds the rig for `scenario` with the robot's base at `world_from_robot` (the needle base
  /// at the robot's zero pose). `master` overrides the scenario's operator (a virtual master or
  /// a recording); null: the scenario's. Returns nullptr and sets `error` when the scenario's
  /// insertion is beyond the robot.
  static std::unique_ptr<TeleopRig> create(const Scenario& scenario, const Pose& world_from_robot,
                                           std::unique_ptr<devices::HapticMaster> master,
                                           std::string operator_kind, std::string* error);

  /// Runs the device ticks up to simulated time `t` [s]: master, link, slave and robot, the
  /// force sensor on `world`; each tick is written to `recorder` when given.
  void advance_to(double t, const sim::Snapshot& world, RecordingWriter* recorder);
  /// The needle base in the world where the robot's tool is now.
  Pose needle_base() const;
  /// Hands the simulation's last haptic problem to the force source (after each step).
  void publish(const sim::Simulation& sim) { mailbox_.publish(sim); }
  /// True when teleoperation was engaged in any tick of the last advance_to().
  bool engaged_in_last_advance() const { return engaged_last_; }
  /// The virtual master when the rig uses one (the GUI moves it), else null.
  devices::VirtualMaster* virtual_master() { return virtual_; }
  /// The slave robot.
  const devices::SlaveRobot& robot() const { return *robot_; }
  const TeleopView& view() const { return view_; }
  double period() const { return period_; }
  /// Header fields of a recording of this rig.
  void describe(RecordingHeader& h) const;

 private:
  TeleopRig() = default;
  void tick(int64_t n, const sim::Snapshot& world, RecordingWriter* recorder);

  double period_ = 1e-3;
  Pose world_from_robot_ = Pose::Identity();
  std::unique_ptr<devices::HapticMaster> master_;
  devices::VirtualMaster* virtual_ = nullptr;
  std::unique_ptr<devices::SlaveRobot> robot_;
  std::unique_ptr<devices::MemoryTransport> master_end_, slave_end_;
  std::unique_ptr<devices::TeleopMaster> teleop_master_;
  std::unique_ptr<devices::TeleopSlave> teleop_slave_;
  devices::HapticMailbox mailbox_;
  std::unique_ptr<devices::NeedleForceSource> force_source_;
  std::unique_ptr<devices::ForceSensor> sensor_;
  Eigen::Vector3d last_environment_force_ = Eigen::Vector3d::Zero();
  int64_t next_tick_ = 1;  // tick 0 is t = 0, where the session starts; the first tick is 1
  bool engaged_last_ = false;
  TeleopView view_;
};

}  // namespace acus::app

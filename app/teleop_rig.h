#pragma once
// app::TeleopRig: the teleoperation hardware of a session, in one process (issue 6, app
// wiring): a haptic master (scripted operator, virtual master or a recording) → TeleopMaster →
// an in-memory datagram link → TeleopSlave → the slave robot (needle driver or Raven-like arm)
// whose tool carries the needle base; the slave's force feedback comes from NeedleForceSource,
// i.e. from the simulation's last haptic problem re-solved at the robot's pose every tick; the
// force/torque sensor is sampled every tick from the last snapshot.
//
// What the ticks drive (RobotDrive): the link (teleoperation), or, with the needle driver in
// the other drive modes, the robot directly: the session commands the base pose it wants (the
// scripted insertion, the keyboard, the assistant's suggestions) and the needle driver moves
// there within its joint limits; insertion, roll and the lateral guide (seed 003) carry it.
//
// Two clocks (DeviceClock):
//  - LockStep (the default; `acus run`, `acus replay`, the tests): the ticks run on the
//    simulated clock, from the simulation thread: a session step of h seconds runs the ticks n
//    with n·period in (t, t + h], then the simulation step commands the needle base where the
//    robot's tool is. Nothing reads a wall clock, so a session is a function of its scenario
//    and its master readings: replaying the recorded readings reproduces it exactly.
//  - Thread (the GUI): the ticks run on a DeviceLoop thread at the device rate on the
//    monotonic clock (SCHED_FIFO when permitted), never waiting on the simulation: the force
//    comes from the newest haptic problem (the haptic-rate re-solve), the force sensor reads
//    the newest published wrench, and the robot's pose and the view go back to the simulation
//    thread through lock-free triple buffers (sync()); a slow or paused simulation step does
//    not delay a tick. Not reproducible, so a recording switches the session back to LockStep.
#include <atomic>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "app/recording.h"
#include "devices/device_loop.h"
#include "app/scenario.h"
#include "devices/datagram_transport.h"
#include "devices/force_sensor.h"
#include "devices/haptic_master.h"
#include "devices/needle_force_source.h"
#include "devices/slave_robot.h"
#include "devices/teleop_master.h"
#include "devices/teleop_slave.h"
#include "sim/simulation.h"
#include "sim/core/triple_buffer.h"
#include "sim/snapshot.h"

namespace acus::app {

/// What the panels and the report show of the teleoperation (a copy, published with the status).
struct TeleopView {
  bool enabled = false;
  std::string operator_kind;           // "scripted", "virtual" or "recorded"
  std::string robot;                   // "needle-driver" or "raven"
  devices::SafetyState state = devices::SafetyState::kInit;
  bool pedal = false;                  // the master's pedal in the last tick
  std::optional<Pose> master_command;  // while engaged: the needle base (world) the master's
                                       // newest reading maps to, ahead of the link's latency
                                       // and the robot's lag (TeleopSlave::map_master)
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
  bool direct_clamped = false;         // RobotDrive::Direct: the last base target was clamped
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

/// How the device ticks are run (see the file comment).
enum class DeviceClock { LockStep, Thread };

/// What the device ticks drive (see the file comment).
enum class RobotDrive {
  None,    // nothing: the base is not carried by the robot (the Raven arm outside teleoperation)
  Teleop,  // the master through the link and the slave
  Direct,  // the robot directly, to the base pose the session commands (command_base)
};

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

  ~TeleopRig();
  TeleopRig(const TeleopRig&) = delete;
  TeleopRig& operator=(const TeleopRig&) = delete;

  /// Simulation thread: what the ticks drive from now on.
  void set_drive(RobotDrive drive);
  RobotDrive drive() const { return drive_.load(std::memory_order_relaxed); }
  /// The robot base frame in the world.
  const Pose& world_from_robot() const { return world_from_robot_; }
  /// True when the robot can carry the base without the link (the needle driver).
  bool can_drive_directly() const { return direct_capable_; }
  /// Simulation thread, RobotDrive::Direct: the needle base pose wanted in the world; the
  /// robot is commanded with the tool pose for it (unreachable parts are ignored, targets
  /// beyond a joint range clamped and counted in the view).
  void command_base(const Pose& world_base);

  /// LockStep: runs the device ticks up to simulated time `t` [s]: master, link, slave and
  /// robot (or the robot alone, Direct), the force sensor on `world`; each tick is written to
  /// `recorder` when given.
  void advance_to(double t, const sim::Snapshot& world, RecordingWriter* recorder);
  /// Starts the device thread (DeviceClock::Thread) with its clock at simulated time
  /// `sim_time` [s]; from then on advance_to() must not be called, sync() instead. `params`:
  /// the loop's settings (its period is the rig's).
  void start_thread(double sim_time, devices::DeviceLoopParams params = {});
  /// Stops and joins the device thread (no-op without one).
  void stop_thread();
  /// DeviceClock::Thread: the device thread is running.
  bool threaded() const { return loop_ != nullptr; }
  /// Thread: the device thread's loop statistics (period, late ticks); zero without it.
  devices::DeviceLoopStats loop_stats() const;
  /// Simulation thread, Thread: takes the robot's newest pose and view from the device thread
  /// (never waits) and hands it `world`'s base wrench for the force sensor.
  void sync(const sim::Snapshot& world);

  /// The needle base in the world where the robot's tool is now (Thread: at the last sync()).
  Pose needle_base() const;
  /// Hands the simulation's last haptic problem to the force source (after each step).
  void publish(const sim::Simulation& sim) { mailbox_.publish(sim); }
  /// True when teleoperation was engaged in any tick of the last advance_to() (Thread: since
  /// the previous call).
  bool engaged_in_last_advance();
  /// The virtual master when the rig uses one (the GUI moves it), else null.
  devices::VirtualMaster* virtual_master() { return virtual_; }
  /// The slave robot (LockStep only: the device thread owns it otherwise).
  const devices::SlaveRobot& robot() const { return *robot_; }
  const TeleopView& view() const { return view_; }
  double period() const { return period_; }
  /// Header fields of a recording of this rig.
  void describe(RecordingHeader& h) const;

 private:
  TeleopRig() = default;
  void tick(int64_t n, double now, const sim::Snapshot& world, RecordingWriter* recorder,
            TeleopView& v);
  void thread_tick(double wall);

  double period_ = 1e-3;
  Pose world_from_robot_ = Pose::Identity();
  std::unique_ptr<devices::HapticMaster> master_;
  devices::VirtualMaster* virtual_ = nullptr;
  std::unique_ptr<devices::SlaveRobot> robot_;
  std::unique_ptr<devices::MemoryTransport> master_end_, slave_end_;
  std::unique_ptr<devices::ImpairedTransport> master_delay_, slave_delay_;  // link latency
  std::unique_ptr<devices::TeleopMaster> teleop_master_;
  std::unique_ptr<devices::TeleopSlave> teleop_slave_;
  devices::HapticMailbox mailbox_;
  std::unique_ptr<devices::NeedleForceSource> force_source_;
  std::unique_ptr<devices::ForceSensor> sensor_;
  Eigen::Vector3d last_environment_force_ = Eigen::Vector3d::Zero();
  int64_t next_tick_ = 1;  // tick 0 is t = 0, where the session starts; the first tick is 1
  bool engaged_last_ = false;
  TeleopView view_;
  std::atomic<RobotDrive> drive_{RobotDrive::Teleop};
  bool direct_capable_ = false;
  std::optional<Pose> direct_target_;  // LockStep: the base target of command_base [robot frame]

  // the device thread (Thread): what goes to it and what comes back, without a lock
  struct WorldInput {       // the simulation's newest base wrench, for the force sensor
    double time = 0.0;
    Pose needle_base = Pose::Identity();
    Eigen::Vector3d base_force = Eigen::Vector3d::Zero(), base_torque = Eigen::Vector3d::Zero();
  };
  struct DeviceOutput {     // the robot and the view after a tick
    Pose needle_base = Pose::Identity();
    TeleopView view;
  };
  TripleBuffer<WorldInput> world_in_;
  TripleBuffer<Pose> direct_in_;         // tool targets of command_base (Direct)
  TripleBuffer<DeviceOutput> out_;
  std::atomic<bool> engaged_since_sync_{false};
  Pose synced_base_ = Pose::Identity();  // simulation thread: the base at the last sync()
  // device thread only
  sim::Snapshot thread_world_;           // the wrench fields of the newest WorldInput
  TeleopView thread_view_;
  double clock_offset_ = 0.0;            // device clock = monotonic − offset [s]
  int64_t thread_tick_ = 0;
  std::unique_ptr<devices::DeviceLoop> loop_;  // last: stopped first
};

}  // namespace acus::app

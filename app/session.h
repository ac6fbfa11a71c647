#pragma once
// app::Session: one loaded scenario wired through every layer: the simulation (truth world),
// the simulated EM tracker, the assistant, and the scripted procedure that drives the needle
// base. Single-threaded here; the GUI runs it on its simulation thread (issue 5), and with
// SessionOptions::device_thread its teleoperation rig ticks on a 1 kHz thread of its own
// (app/teleop_rig.h, DeviceClock::Thread).

#include <memory>
#include <string>
#include <vector>

#include "app/recording.h"
#include "app/scenario.h"
#include "app/score.h"
#include "app/teleop_rig.h"
#include "devices/em_tracker.h"
#include "guidance/us_tip_detection.h"
#include "guidance/assistant.h"
#include "sim/simulation.h"
#include "sim/snapshot.h"

namespace acus::app {

/// How the needle base is driven.
enum class DriveMode {
  Scripted,  // the scenario's procedure: insertion at constant speed (the demo)
  Manual,    // the operator moves the base with the keyboard (app/ui.h, Controls)
  Teleop,    // the slave robot of [teleop] carries the base, commanded by a master (teleop_rig.h)
  Assisted,  // the operator drives (keyboard, as Manual) and the assistant's suggestion is shown
             // as an arrow; apply_suggestion() executes the current one
  Autonomous,  // the robot executes the assistant's suggestions itself, within the [assistant]
               // speed limits (issue 7)
};

/// What the autonomous executor is doing (shown in the Procedure panel).
struct ExecutionView {
  bool active = false;        // a suggestion is being executed
  bool settling = false;      // holding still after one (a method that measures at rest)
  std::string what;           // e.g. "inserting 12.0 mm left", "waiting for the assistant"
  int executed = 0;           // suggestions executed since the start
};

/// How a session is made (defaults: as the scenario says).
struct SessionOptions {
  std::string operator_kind;  // teleoperation master: "" the scenario's, "scripted", "virtual"
  std::optional<std::vector<devices::MasterSample>> recorded;  // replay these master readings
  // [teleop]: run the device ticks on their own 1 kHz thread (DeviceClock::Thread, the GUI)
  // instead of in lock-step with the steps (reproducible: acus run, replays, tests)
  bool device_thread = false;
  devices::DeviceLoopParams device_loop;  // its settings (the period is the scenario's)
};

/// One reading of the base force, for the Forces plots.
struct ForceSample {
  double time = 0.0;     // simulated time [s]
  double depth = 0.0;    // insertion depth (tip beyond the entry point along the axis) [m]
  double axial = 0.0;    // force opposing the insertion, -F . axis [N]
  double lateral = 0.0;  // magnitude of the force across the axis [N]
};

/// The simulated sensors as the Devices panel shows them (issue 6 item 5).
struct DevicesView {
  double em_rate = 0.0;                     // EM tracker sample rate [Hz]
  int64_t em_frames = 0;                    // EM frames so far
  int64_t em_tip_missing = 0;               // frames whose tip was not tracked (dropout, volume)
  double em_last_time = -1.0;               // time of the newest frame [s]; < 0: none yet
  std::string em_tip_status = "none";       // status of the tip sensor in the newest frame
  std::vector<std::string> em_references;   // status of each 6-DOF reference in it
  std::vector<Pose> em_reference_poses;     // their measured poses (tracker frame), the
                                            // newest OK sample of each
  std::vector<bool> em_reference_seen;      // whether each has had an OK sample yet
  double em_noise_rms = 0.0;                // configured tip noise, 3-D RMS [m]
  std::string tip_source = "simulated EM";  // what the assistant's tip comes from: the
                                            // simulated EM sensor, or "OpenIGTLink 'NAME'"
                                            // (Session::set_external_tip)
  int64_t us_frames = 0;                    // ultrasound tip source: frames so far, of
  int64_t us_found = 0;                     // which the tip was detected in
  double us_error_mean = 0.0;               // mean detection error against the truth [m]
                                            // (a debug figure: the assistant never sees it)
  int64_t external_tip_samples = 0;         // external tip poses taken so far
  double external_tip_time = -1.0;          // simulated time of the newest one [s]; < 0: none
  double ft_rate = 0.0;                     // force/torque sensor rate [Hz]
  uint64_t ft_samples = 0;                  // readings so far
  uint64_t ft_saturated = 0;                // readings with a clamped axis
  bool has_ft = false;
  devices::FtSample ft;                     // the newest reading
  Eigen::Vector3d ft_bias = Eigen::Vector3d::Zero();  // the sensor's current bias [N]
  bool device_thread = false;               // [teleop] ticks on their own thread (else lock-step)
  devices::DeviceLoopStats loop;            // that thread's period statistics (device_thread)
};

/// Numbers the panels show, gathered after each step.
struct SessionStatus {
  std::string scenario_name;
  double time = 0.0;                 // simulated time [s]
  int64_t step = 0;
  double insertion_depth = 0.0;      // tip depth beyond the entry point along the axis [m]
  double target_depth = 0.0;         // target depth beyond the entry point [m]
  Eigen::Vector3d target = Eigen::Vector3d::Zero();  // the target the assistant steers to [m]
  bool target_moved = false;         // set_target() replaced the scenario's (first) target
  guidance::Assistance assistance;   // from the tracked tip
  double last_step_seconds = 0.0;    // wall time of the last step [s]
  std::vector<std::string> log;      // warnings and notes (newest last)
  DriveMode mode = DriveMode::Scripted;
  std::vector<Eigen::Vector3d> tip_trail;    // tip positions every ~0.5 mm of motion [m]
  std::vector<Eigen::Vector3d> tip_history;  // fiducials N_i: the tip at every 10 mm of
                                             // insertion depth and at every puncture [m]
  std::vector<Eigen::Vector3d> em_tip_history;  // the EM tip sample the assistant had at each
                                                // of those instants (measured N_i) [m]
  std::optional<Eigen::Vector3d> em_tip;     // the newest EM tip sample (measured N) [m]
  std::vector<guidance::ObstacleSphere> obstacles;  // the planning obstacles the assistant
                                                    // is given (scenario and add_obstacle())
  std::vector<ForceSample> forces;           // every step, thinned to at most kMaxSamples
  TeleopView teleop;                         // the teleoperation (enabled: a [teleop] scenario)
  SessionScore score;                        // the training score so far (app/score.h)
  std::string assistant_method;              // the running assistant ([assistant] method)
  ExecutionView execution;                   // assisted / autonomous execution of suggestions
  DevicesView devices;                       // the simulated sensors
  static constexpr size_t kMaxSamples = 2000;  // bound on tip_trail and forces
};

/// Builds the scenario's model; nullopt with `error` set ("file:line: key ...") when it cannot.
/// Build warnings (e.g. slivers) go to `warnings` when given.
std::optional<sim::Model> build_scenario_model(const Scenario& scenario,
                                               std::vector<std::string>* warnings,
                                               std::string* error);

/// A running scenario.
class Session {
 public:
  /// Builds the model from the scenario; returns nullptr and sets `error` when it cannot.
  static std::unique_ptr<Session> create(const Scenario& scenario, std::string* error,
                                         const SessionOptions& options = {});

  /// Advances the scripted procedure and the world by one time step.
  void step();
  /// Steps until the simulated time reaches `seconds` (from the start). Headless: before each
  /// step it waits while the assistant is busy (planning on its worker thread).
  void run_until(double seconds);
  /// Waits (sleeping) while the assistant reports busy; headless runs call it before a step.
  void wait_for_assistant();
  /// Back to t = 0 (the drive mode stays; a manual base returns to the scripted start pose).
  void reset();
  /// Switches how the base is driven; manual mode starts from the base pose of the last step.
  void set_mode(DriveMode mode);
  /// Manual mode: moves the commanded base by `translation` (world frame) [m] and rotates it
  /// by `rotation` [rad] about its own axis (the needle axis), from the next step on. Switches
  /// to manual mode first if needed.
  void jog(const Eigen::Vector3d& translation, double rotation);
  /// Replaces the assistant by `method` (app/assistants.h) and restarts the session from t = 0
  /// (a model-based method's model must start where the world starts). False with `error`
  /// when the method cannot be made; the old one then stays.
  bool set_assistant(const std::string& method, std::string* error);
  /// Runs a method made elsewhere (a custom one, or a test's) under `name`, from the next
  /// step on; unlike set_assistant() it does not restart the session, and reset() returns to
  /// the scenario's method.
  void use_assistant(std::unique_ptr<guidance::Assistant> assistant, const std::string& name);
  /// Assisted or manual mode: executes the current suggestion once (at the autonomous speed
  /// limits); switches to assisted mode first. False when there is nothing to execute.
  bool apply_suggestion();
  /// Moves the target (world frame [m]) from the next step on, e.g. from a planner over
  /// OpenIGTLink (app/igtl_session.h); reset() keeps it. The score stays against the
  /// scenario's target.
  void set_target(const Eigen::Vector3d& target);
  /// A tip pose measured by an external tracker (world frame [m]; `direction` the sensor
  /// axis), e.g. PLUS's NeedleTipToTracker over OpenIGTLink (app/igtl_session.h), taken
  /// between steps. From the first one on, the assistant's tip is the external tracker's:
  /// the simulated EM sensor's tip samples no longer reach it (its 6-DOF references still
  /// do). A pose counts as measured at the simulation time it is taken and is fresh in the
  /// next update only; when the poses stop, the tip ages and the assistants mark themselves
  /// stale as at an EM dropout (never a silent fall-back to the simulated sensor). `source`
  /// names it in the Devices panel. reset() keeps the external source.
  void set_external_tip(const Eigen::Vector3d& position, const Eigen::Vector3d& direction,
                        const std::string& source);
  /// Adds a planning obstacle (e.g. picked on a CT slice) that the assistant gets in its
  /// Measurements::obstacles from the next step on; reset() keeps it. The simulated tissue
  /// has no run-time obstacle (its rigid obstacles are mesh layers built with the model).
  void add_obstacle(const guidance::ObstacleSphere& obstacle);
  /// Removes the obstacles added by add_obstacle() (the scenario's stays).
  void clear_obstacles();
  /// Teleoperation with the virtual master: presses or releases its pedal (the clutch). In
  /// teleop mode jog() moves the virtual master's handle (by translation / motion scale).
  void set_pedal(bool pressed);

  /// Starts writing a recording of the session from this step on (app/recording.h); false and
  /// `error` when the file cannot be created. Only a teleoperated session records ticks.
  bool start_recording(const std::string& path, std::string* error);
  /// Writes the end record (counts, score) and closes the recording; true when none is open.
  bool finish_recording(std::string* error);
  /// Appends a line to the Log panel's log.
  void log(const std::string& line) { status_.log.push_back(line); }
  /// The teleoperation rig, null without [teleop].
  const TeleopRig* teleop() const { return rig_.get(); }
  /// True when the device ticks run on their own thread now (SessionOptions::device_thread;
  /// a recording switches back to lock-step).
  bool devices_threaded() const { return rig_ && rig_->threaded(); }
  /// Takes the device thread's newest robot state and loop statistics into the status without
  /// stepping (a paused simulation's panels stay live); no-op in lock-step.
  void refresh_devices();
  /// What the device ticks drive in the current mode (app/teleop_rig.h).
  RobotDrive robot_drive() const;

  /// The running assistant (e.g. for its own records, such as seed 004's curvature history).
  const guidance::Assistant* assistant() const { return assistant_.get(); }
  const sim::Snapshot& snapshot() const { return snapshot_; }
  const SessionStatus& status() const { return status_; }
  const Scenario& scenario() const { return scenario_; }
  const sim::Simulation& simulation() const { return *sim_; }

 private:
  Session() = default;
  Pose commanded_base(double t) const;
  Pose scripted_start() const;
  void reset_with(std::unique_ptr<guidance::Assistant> assistant);
  void execute(double h);
  void publish_assistance();
  bool latch(const guidance::Assistance& a);
  guidance::Measurements measurements(const std::optional<devices::EmSample>& fresh) const;
  bool make_rig(std::string* error);
  void make_tip_source();
  void start_device_thread();
  void note_unreachable(const Pose& want);
  void publish_devices();
  void publish();

  Scenario scenario_;
  std::unique_ptr<sim::Simulation> sim_;
  std::unique_ptr<devices::EmTracker> tracker_;
  std::unique_ptr<guidance::Assistant> assistant_;
  std::unique_ptr<devices::ForceSensor> force_sensor_;
  std::optional<devices::EmSample> last_tip_;
  std::optional<devices::FtSample> last_force_;
  Eigen::Vector3d entry_ = Eigen::Vector3d::Zero();  // the entry the assistant is given: the
                                                     // scenario's, or a suggested one accepted
  bool entry_accepted_ = false;
  std::optional<Eigen::Vector3d> target_override_;  // set_target()
  std::vector<guidance::ObstacleSphere> added_obstacles_;  // add_obstacle()
  std::unique_ptr<guidance::UsTipSource> us_tip_;  // moreira-curvature with [moreira] tracker
                                                   // = "ultrasound": the tip from the probe
  std::string external_tip_source_;                 // set_external_tip(): "" = simulated EM
  std::string tip_source_ = "simulated EM";         // DevicesView::tip_source, set when the
                                                    // source changes (make_tip_source,
                                                    // set_external_tip)
  std::optional<devices::EmSample> external_tip_;   // the newest one not yet given to the
                                                    // assistant (time: when it was taken)
  std::vector<std::string> warned_;  // assistant warnings already written to the log
  // the execution of one suggestion (assisted / autonomous), in this order: rotation, lateral
  // motion (a turn about `pivot` when set), insertion; then a pause of `settle_until`
  struct Execution {
    bool active = false;
    double rotation = 0.0;                                  // left [rad]
    Eigen::Vector3d lateral = Eigen::Vector3d::Zero();       // base motion left [m]
    std::optional<Eigen::Vector3d> pivot;
    double insertion = 0.0;                                 // left [m]
    double settle = 0.0;                                    // pause after it [s]
    double settle_until = -1.0;                             // [s]
  } exec_;
  sim::Snapshot snapshot_;
  SessionStatus status_;
  Pose manual_base_ = Pose::Identity();  // commanded base in manual, assisted and autonomous mode
  size_t events_logged_ = 0;             // snapshot events already written to the log
  double next_history_depth_ = 0.0;      // insertion depth of the next N_i fiducial [m]
  SessionOptions options_;
  std::unique_ptr<TeleopRig> rig_;       // [teleop]: the master, link and slave robot
  std::unique_ptr<ScoreKeeper> score_;
  std::unique_ptr<RecordingWriter> recorder_;
  size_t events_recorded_ = 0;           // snapshot events already written to the recording
  bool lockstep_for_recording_ = false;  // a recording asked for lock-step ticks (until reset)
  std::vector<std::string> direct_warned_;  // Direct-drive notes already logged
};

}  // namespace acus::app

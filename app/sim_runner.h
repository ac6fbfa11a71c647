#pragma once
// app::SimulationRunner: runs a Session on its own thread (DESIGN.md, app/: the simulation
// thread), paced to real time or as fast as possible. It publishes a copy of the snapshot and
// the status after every step through a lock-free triple buffer, and takes UI commands from a
// queue that it drains between steps. The UI thread never waits on the simulation: a slow or
// paused simulation leaves the UI drawing the newest published state.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <optional>
#include <thread>
#include <variant>

#include "app/igtl_server.h"
#include "app/igtl_session.h"
#include "app/session.h"
#include "sim/core/triple_buffer.h"

namespace acus::app {

/// What the simulation thread publishes after each step.
struct Published {
  sim::Snapshot snapshot;
  SessionStatus status;
  bool running = false;            // stepping (not paused by the operator)
  double real_time_factor = 0.0;   // simulated seconds per wall second, smoothed
  int64_t publications = 0;        // how many states have been published so far
};

/// A command from the UI, applied between steps.
enum class RunnerCommand {
  Start, Pause, Toggle, Step, Reset, Manual, Scripted,
  Teleop,                // teleoperated drive (a [teleop] scenario, from its start)
  PedalDown, PedalUp,    // the virtual master's pedal
  Assisted, Autonomous,  // drive modes with the assistant (issue 7)
  ApplySuggestion,       // assisted mode: execute the current suggestion once
  StopRecording,         // Session::finish_recording
  ClearObstacles,        // Session::clear_obstacles (the obstacles picked on the slices)
};

/// A manual move of the needle base (Session::jog), applied between steps.
struct Jog {
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();  // world frame [m]
  double rotation = 0.0;                                  // about the needle axis [rad]
};

/// Pacing of the simulation thread.
enum class Pacing { RealTime, AsFastAsPossible };

/// Owns the simulation thread for one session (which it uses exclusively until destroyed).
class SimulationRunner {
 public:
  /// Starts the thread; the session is stepped when `running`.
  SimulationRunner(Session& session, bool running, Pacing pacing = Pacing::RealTime);
  /// Stops and joins the thread.
  ~SimulationRunner();
  SimulationRunner(const SimulationRunner&) = delete;
  SimulationRunner& operator=(const SimulationRunner&) = delete;

  /// Queues a command (never blocks for longer than a queue push).
  void post(RunnerCommand c);
  /// Queues a manual move of the base (switches the session to manual mode).
  void post(const Jog& jog);
  /// Queues moving the target (Session::set_target), e.g. picked on a slice view.
  void post_target(const Eigen::Vector3d& target);
  /// Queues adding a planning obstacle (Session::add_obstacle), e.g. picked on a slice view.
  void post_obstacle(const guidance::ObstacleSphere& obstacle);
  /// Queues a change of the assistant (Session::set_assistant: the session restarts).
  void post_assistant(const std::string& method);
  /// Queues the start of a recording into `path` (Session::start_recording; a failure goes to
  /// the session's log).
  void post_record(const std::string& path);
  /// Queues attaching an OpenIGTLink server (app/igtl_server.h; null detaches): from then on
  /// the simulation thread publishes a frame to it after every step and applies the
  /// TRANSFORMs it received between steps, with the queued commands.
  void post_igtl(std::shared_ptr<IgtlServer> server);
  /// Takes the newest published state if there is one; returns true when it changed. UI only.
  bool update() { return buffer_.update(); }
  /// The newest published state taken by update(). UI only.
  const Published& latest() const { return buffer_.read(); }

 private:
  void loop();
  void publish();

  Session& session_;
  Pacing pacing_;
  TripleBuffer<Published> buffer_;
  std::mutex mutex_;               // guards queue_ only
  std::condition_variable cv_;
  struct AssistantChange {
    std::string method;  // Session::set_assistant
  };
  struct RecordStart {
    std::string path;  // Session::start_recording
  };
  struct IgtlAttach {
    std::shared_ptr<IgtlServer> server;
  };
  struct TargetMove {
    Eigen::Vector3d target;
  };
  using Queued = std::variant<RunnerCommand, Jog, AssistantChange, RecordStart, IgtlAttach,
                              TargetMove, guidance::ObstacleSphere>;
  void push(Queued q);
  std::deque<Queued> queue_;
  std::atomic<bool> stop_{false};
  bool running_;
  double real_time_factor_ = 0.0;
  int64_t publications_ = 0;
  std::chrono::steady_clock::time_point rate_wall_;  // start of the real-time-factor window
  double rate_sim_ = 0.0;                            // simulated time at that start [s]
  std::shared_ptr<IgtlServer> igtl_;  // simulation thread only
  IgtlPublisher igtl_publisher_;
  std::set<std::string> igtl_ignored_;
  std::thread thread_;             // last: started when everything else is ready
};

}  // namespace acus::app

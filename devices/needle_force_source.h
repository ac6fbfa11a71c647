#pragma once
// The slave's ForceSource from the needle simulation at haptic rate (issue 6 item 4, DESIGN.md
// "Force at 1 kHz between steps"): the simulation thread publishes each step's constraint
// problem (sim::HapticProblem) into a HapticMailbox; the device thread's NeedleForceSource owns
// a sim::HapticForce, takes the newest problem when there is one, and re-solves it for the
// robot's measured pose every tick. The hand-over is a lock-free triple buffer: publishing
// never blocks the simulation and taking never blocks the 1 kHz loop (the consumer copies the
// newest complete problem, about m² doubles with m ≈ 150 rows, when a new one is there).
//
// Frames: the robot reports its tool pose in the robot base frame; the needle base in the
// world is  world_from_robot · tool · tool_to_needle. The force returned is the force on the
// needle from the tissue (sim's base_force), expressed in the robot base frame, which is what
// TeleopSlave's ForceSource expects (the environment force on the tool).

#include <Eigen/Core>
#include <atomic>
#include <cstdint>

#include "devices/teleop_slave.h"
#include "sim/core/pose.h"
#include "sim/core/triple_buffer.h"
#include "sim/needle_tissue.h"

namespace acus::sim {
class Simulation;
}

namespace acus::devices {

/// Single-producer (simulation thread) / single-consumer (device thread) hand-over of the
/// latest haptic problem; neither side waits.
class HapticMailbox {
 public:
  /// Simulation thread: copies `problem` in and makes it the newest.
  void publish(const sim::HapticProblem& problem);
  /// Simulation thread: publishes the last step's problem of `sim` (an empty problem when it
  /// has no needle–tissue interaction).
  void publish(const sim::Simulation& sim);
  /// Device thread: when a problem newer than the last taken one is there, loads it into
  /// `force` and returns true (`*valid`, optional, tells whether HapticForce accepted it).
  bool take(sim::HapticForce& force, bool* valid = nullptr);
  /// Problems published so far (simulation thread's count, readable from any thread).
  uint64_t published() const { return published_.load(std::memory_order_relaxed); }

 private:
  TripleBuffer<sim::HapticProblem> buffer_;
  std::atomic<uint64_t> published_{0};
};

/// Settings of the adapter.
struct NeedleForceSourceParams {
  Pose world_from_robot = Pose::Identity();  // robot base frame in the simulation's world
  Pose tool_to_needle = Pose::Identity();    // needle base frame in the robot's tool frame
  int sweeps = 10;                           // Gauss–Seidel sweeps per tick (warm-started)
};

/// Device-thread side: ForceSource for TeleopSlave from the latest haptic problem.
class NeedleForceSource {
 public:
  NeedleForceSource(HapticMailbox& mailbox, const NeedleForceSourceParams& params = {});

  /// Takes a newer problem if any, re-solves at the needle base of robot tool pose `tool` and
  /// returns the force on the needle [N] in the robot base frame (zero without a problem or
  /// for a non-finite pose).
  Eigen::Vector3d force(const Pose& tool);
  /// The same re-solve for a needle base pose given in the world: force [N] and torque about
  /// the problem's base position [N m], world frame.
  sim::Vec6d wrench_at_needle_base(const Pose& needle_base);
  /// The needle base in the world for robot tool pose `tool`.
  Pose needle_base(const Pose& tool) const;
  /// A ForceSource calling force(); this object must outlive it.
  ForceSource as_force_source();

  /// Problems taken from the mailbox, and of them those HapticForce refused (not valid).
  uint64_t problems_taken() const { return taken_; }
  uint64_t problems_refused() const { return refused_; }

 private:
  void refresh();
  HapticMailbox& mailbox_;
  NeedleForceSourceParams p_;
  sim::HapticForce haptic_;
  uint64_t taken_ = 0, refused_ = 0;
};

}  // namespace acus::devices

#pragma once
// The one interface behind which every steering-assistance method sits (DESIGN.md, guidance/):
// measurements in, assistance out. Methods see only device measurements (tracker, force
// sensor, the robot's own joint readings, later images), never the simulation's truth.
//
// Every method lives in its own file(s) under guidance/ and derives from Assistant. The
// experiment protocols that exercise them (truth world, noise, model mismatch) are in
// app/experiments/ (issue 7).

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "devices/em_tracker.h"
#include "devices/force_sensor.h"
#include "sim/core/pose.h"

namespace acus::guidance {

/// A spherical obstacle known from planning (segmented in a pre-operative image).
struct ObstacleSphere {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // [m]
  double radius = 0.0;                               // [m]
};

/// What an assistant may look at in one update.
struct Measurements {
  double time = 0.0;                          // [s]
  std::optional<devices::EmSample> tip;       // newest EM tip sample, if any so far
  bool tip_fresh = false;                     // `tip` was measured in this update
  double tip_age = 0.0;                       // time since `tip` was measured [s]
  std::optional<devices::FtSample> base_force;  // newest force/torque sensor reading, if any
  Pose base_pose = Pose::Identity();          // the robot's needle base pose from its joint
                                              // encoders (what the robot itself knows)
  double insertion = 0.0;                     // insertion joint reading [m] (0 when unknown)
  double rotation = 0.0;                      // axial rotation joint reading [rad]
  Eigen::Vector3d entry_point = Eigen::Vector3d::Zero();   // planned entry [m]
  Eigen::Vector3d insertion_direction = -Eigen::Vector3d::UnitZ();  // planned axis (unit)
  Eigen::Vector3d target = Eigen::Vector3d::Zero();        // target (from imaging) [m]
  std::vector<ObstacleSphere> obstacles;      // known obstacles [m]
};

/// A motion the assistant suggests for the needle base (assisted mode shows it; autonomous mode
/// applies it). All parts are increments from the current base pose.
struct Suggestion {
  bool any = false;                                  // false: nothing to do now
  Eigen::Vector3d base_translation = Eigen::Vector3d::Zero();  // lateral/any motion, world [m]
  double insertion = 0.0;                            // advance along the needle axis [m]
  double rotation = 0.0;                             // axial rotation of the needle [rad]
  double lateral_angle = 0.0;                        // steering angle of the base about the
                                                     // method's pivot (seed 001: the tip by
                                                     // default, or the entry point) [rad]
  Eigen::Vector3d lateral_axis = Eigen::Vector3d::Zero();  // axis of that rotation (unit)
  std::optional<Eigen::Vector3d> pivot;              // set: base_translation is made by
                                                     // turning the base about this point (the
                                                     // needle keeps passing through it), e.g.
                                                     // seed 001's lateral steering about N_i
  std::optional<Pose> base_pose;                     // set: a continuous controller's absolute
                                                     // base command for the next step (it then
                                                     // replaces the increments above)
  double settle = 0.0;                               // after executing this, hold the base still
                                                     // this long before the next one [s] (a
                                                     // method that measures the needle at rest)
  std::string text;                                  // the operator's instruction, e.g.
                                                     // "rotate 180° then insert 12 mm"
};

/// What an assistant suggests.
struct Assistance {
  bool valid = false;                          // false until there is a measurement
  bool stale = false;                          // measurements too old to steer on (tracker
                                               // dropout): the suggestion is withheld
  bool busy = false;                           // still preparing (e.g. planning on a worker
                                               // thread): no suggestion yet; headless runs wait
  std::vector<Eigen::Vector3d> predicted_path; // predicted tip path from the tip onwards [m]
  std::vector<Eigen::Vector3d> planned_path;   // the plan being followed, if any [m]
  std::optional<Eigen::Vector3d> suggested_entry;  // suggested entry point on the surface [m]
  double tip_target_distance = 0.0;            // |tip - target| [m]
  double remaining_depth = 0.0;                // target depth below the tip along the axis [m]
  double predicted_miss = 0.0;                 // predicted lateral error at the target depth [m]
  Suggestion suggestion;                       // what to do next
  std::vector<std::string> warnings;
};

/// A steering-assistance method.
class Assistant {
 public:
  virtual ~Assistant() = default;
  /// Short name used in scenarios and the GUI.
  virtual const char* name() const = 0;
  /// Consumes one set of measurements and returns the current assistance.
  virtual Assistance update(const Measurements& m) = 0;
};

}  // namespace acus::guidance

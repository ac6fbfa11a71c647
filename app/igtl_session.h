#pragma once
// The OpenIGTLink server's view of a session (issue 8 item 6): which frame is sent, how the
// simulation's world frame maps to 3D Slicer's RAS, what a frame holds, and what a received
// TRANSFORM does.
//
// Frames. Slicer works in RAS, in mm. The simulation's world frame F_w (metres) is mapped
// through the CT scanner frame F_c of the scenario's [devices.ct] (its world pose `frame`,
// identity by default) exactly as `acus ct` writes F_c into NRRD and DICOM (as LPS, mm):
//   p_RAS = 1000 * diag(-1, -1, 1) * T_c_w * p_w
// so a scan exported by `acus ct` and opened in Slicer lies under the streamed needle, and so
// does the IMAGE sent over the link. With the default frame, world x is Slicer's L (R = -x),
// y is P (A = -y), z is S. A pose's rotation R (tool to F_c) is sent as D R D, D = diag(-1,
// -1, 1): a proper rotation whose z column (the needle axis) is the axis in RAS; the tool's own
// x and y are flipped with the world's.
//
// Sent TRANSFORMs (device names): NeedleTip (at the tip, z along the tip's direction),
// NeedleBase (the base pose), Target (the target the assistant steers to, no rotation), and
// the registration frames of the EM tracker: EmReference0, EmReference1, ... (the world poses
// of its 6-DOF reference sensors, seed 003's reference frames). STATUS "Acus" every frame
// (code OK, or an error with the simulation's problem once it pauses); STRING "Event" for
// each simulation event (contact, puncture of layer k, layer exit) and STRING "Log" for
// each warning in the session's log.
//
// Received TRANSFORMs: a device named "Target" (any case) moves the session's target to its
// translation (Session::set_target, between steps); any other name is ignored with one log
// line per name.

#include <Eigen/Geometry>
#include <optional>
#include <set>
#include <string>

#include "app/igtl_server.h"
#include "app/scenario.h"
#include "app/session.h"
#include "devices/ct_scanner.h"
#include "sim/snapshot.h"

namespace acus::app {

/// The world-to-RAS map of the scenario as a 4x4 matrix: metres in, millimetres out.
Eigen::Matrix4d ras_from_world(const Scenario& scenario);
/// A world pose as a RAS transform (translation in mm, rotation unscaled).
Eigen::Matrix4d pose_to_ras(const Scenario& scenario, const Pose& pose);
/// A RAS point [mm] in the world frame [m] (the inverse of the map).
Eigen::Vector3d point_from_ras(const Scenario& scenario, const Eigen::Vector3d& ras_mm);

/// Builds frames from a session's published state, each string once.
class IgtlPublisher {
 public:
  /// The frame of this state; the events and warnings not yet sent go into its strings.
  IgtlFrame frame(const Scenario& scenario, const sim::Snapshot& snap, const SessionStatus& status);

 private:
  size_t events_sent_ = 0;
  size_t log_sent_ = 0;
  std::string last_log_;  // the newest log line sent (the log is trimmed from the front)
};

/// Applies one received message to the session (between steps); returns a log line or "".
/// `ignored` remembers the device names already reported as ignored.
std::string apply_igtl(Session& session, const IgtlIncoming& in, std::set<std::string>* ignored);

/// A CT volume (in F_c) as an IMAGE in RAS.
IgtlImage igtl_image(const devices::CtVolume& volume);

}  // namespace acus::app

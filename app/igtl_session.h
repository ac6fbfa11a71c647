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
// With [devices.ultrasound] in the scenario, IMAGE "Ultrasound": the newest B-mode frame of a
// probe made from the scenario's settings (devices/ultrasound.h), rendered on the simulation's
// thread at the probe's frame rate (simulated time) and sent with the next frame (so a client
// that does not read drops it with the frame): uint8, cols x rows x 1, spacing pixel x pixel x
// slice thickness [mm], placed in RAS through the same map as the poses (pixel (0, 0)'s centre
// at the probe frame F_u's (0.5 p - width / 2, 0.5 p, 0); i along F_u's x (lateral), j along
// its y (the beam, depth down the image), k along the insertion axis).
//
// After a CT scan with a registration (acus run --igtl-ct, or a GUI scan: serve_ct()),
// TRANSFORM "CtToEm" with every frame: the estimated CT -> EM tracker map of seed 003 (ICP's
// T_w_c and the measured pose of EM reference 0) from the IMAGE "CT"'s RAS (where that IMAGE
// puts a voxel) to the RAS of the streamed poses, mm: p_RAS = CtToEm * p_RAS(CT). Put the CT
// volume under it in Slicer to see the CT where the registration says it is; with a perfect
// registration it is the identity, so its offset from the identity is the registration error.
// TRANSFORM "CtToEmReference0": ICP's T_w_c alone (eq. 12's fit, seed 003), from the CT's RAS
// to EM reference 0's frame F_w written like the poses (rotation D R D, translation D t, mm):
// in Slicer, the CT under CtToEmReference0 under EmReference0 is the seed's chain
// CT -> reference -> tracker with the reference's true pose (the streamed one).
//
// Received TRANSFORMs: a device named "Target" (any case) moves the session's target to its
// translation (Session::set_target, between steps). A device named as the scenario's
// [devices.em_tracker] igtl_tip ("NeedleTipToTracker" by default, PLUS's naming; any case) is
// an external tracker's needle tip: its translation is the tip, its rotation's z column the
// needle axis (as NeedleTip is sent), in the RAS of the streamed poses; from the first one on
// it replaces the simulated EM tip in the assistant's measurements (Session::set_external_tip),
// and when it stops the assistance goes stale. Any other name is ignored with one log line
// per name.

#include <Eigen/Geometry>
#include <optional>
#include <set>
#include <string>

#include "app/ct_imaging.h"
#include "app/igtl_server.h"
#include "app/scenario.h"
#include "app/session.h"
#include "devices/ct_scanner.h"
#include "devices/ultrasound.h"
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
  /// With [devices.ultrasound] its image is a new B-mode frame when one is due.
  IgtlFrame frame(const Scenario& scenario, const sim::Snapshot& snap, const SessionStatus& status);

 private:
  std::unique_ptr<devices::UltrasoundProbe> probe_;  // made at the first frame that needs it
  double last_time_ = 0.0;                           // a reset (time going back) remakes it
  size_t events_sent_ = 0;
  size_t log_sent_ = 0;
  std::string last_log_;  // the newest log line sent (the log is trimmed from the front)
};

/// Applies one received message to the session (between steps); returns a log line or "".
/// `ignored` remembers the device names already reported as ignored.
std::string apply_igtl(Session& session, const IgtlIncoming& in, std::set<std::string>* ignored);

/// A CT volume (in F_c) as an IMAGE in RAS.
IgtlImage igtl_image(const devices::CtVolume& volume);

/// An ultrasound frame as IMAGE "Ultrasound" in RAS (see above).
IgtlImage igtl_ultrasound_image(const Scenario& scenario, const devices::UltrasoundFrame& frame);

/// The CtToEm matrix of a registered scan (see above; identity translation/rotation when the
/// estimate equals the scanner's true pose).
Eigen::Matrix4d ct_to_em_ras(const Scenario& scenario, const CtImage& image);

/// ICP's T_w_c (CT -> EM reference 0's frame F_w) as TRANSFORM "CtToEmReference0" (see above).
Eigen::Matrix4d ct_to_reference0_ras(const CtImage& image);

/// Serves a finished scan: IMAGE "CT" (when it has a volume) and, when registered, TRANSFORM
/// "CtToEm" and "CtToEmReference0" with every frame. What the GUI calls when a scan finishes and what
/// acus run --igtl-ct calls. Returns false when there is nothing to serve.
bool serve_ct(IgtlServer& server, const Scenario& scenario, const CtImage& image);

}  // namespace acus::app

#pragma once
// Registration of the CT, the EM tracker and the FE simulator (seed 003 sections III-A, III-B):
// CT -> EM by point-to-point ICP over the copper markers, each iteration a closed-form
// rigid fit (Kabsch, SVD), with the RMS error of eq. (12); EM -> FE by the three-point frame
// of eqs. (6)-(9) from averaged tip samples.
//
// Frames (Fig. 5 of seed 003): F_c the CT image, F_w the EM reference 0, F_f the FE simulator.
// A Pose T_a_b maps coordinates in frame b to frame a (p_a = T_a_b * p_b).

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "sim/core/pose.h"

namespace acus::guidance {

/// The rigid transform T minimising sum |T source_i - target_i|^2 over paired points, in
/// closed form (Kabsch: SVD of the cross-covariance, determinant corrected so T is a proper
/// rotation). At least 3 pairs, not all on one line; otherwise nullopt.
std::optional<Pose> fit_rigid(const std::vector<Eigen::Vector3d>& source,
                              const std::vector<Eigen::Vector3d>& target);

/// Eq. (12) of seed 003: ER = sqrt(1/W sum |p_i - q_i|^2), q_i the source points, p_i their
/// matched target points transformed into the source frame by T^-1 (T maps source to target).
double registration_rms(const std::vector<Eigen::Vector3d>& source,
                        const std::vector<Eigen::Vector3d>& target, const std::vector<int>& match,
                        const Pose& T);

/// ICP settings.
struct IcpParams {
  int max_iterations = 100;
  double tolerance = 1e-9;        // stop when the RMS changes by less than this [m]
  double max_rms = 3e-3;          // a result above this RMS is reported as not converged [m]
  bool try_principal_axes = true; // also start from the 4 principal-axis alignments (the
                                  // source and target clouds' PCA frames), keep the best
};

/// Result of icp().
struct IcpResult {
  Pose transform = Pose::Identity();  // T_target_source
  double rms = 0.0;                   // eq. (12) [m]
  int iterations = 0;                 // of the kept start
  bool converged = false;             // RMS settled below max_rms within max_iterations
  std::vector<int> match;             // target index of each source point
  std::string error;                  // why it failed ("" when converged)
};

/// Point-to-point ICP (Besl & McKay): match every source point to its nearest target point
/// under the current transform, refit with fit_rigid(), repeat. Starts from `initial`, from
/// its rotation with the two centroids aligned and, with try_principal_axes, from the
/// principal-axis alignments; keeps the lowest RMS.
IcpResult icp(const std::vector<Eigen::Vector3d>& source, const std::vector<Eigen::Vector3d>& target,
              const Pose& initial = Pose::Identity(), const IcpParams& params = {});

/// CT -> EM registration over the markers (seed 003 Fig. 6): the segmented centres in F_c
/// (source) against the holders' markers in F_w (target). Refuses, with a message saying how
/// many of each it got, a scan with markers missing or extra (the counts must match), then runs
/// icp(); the result's transform is T_w_c.
IcpResult register_ct_to_em(const std::vector<Eigen::Vector3d>& ct_markers,
                            const std::vector<Eigen::Vector3d>& em_markers,
                            const IcpParams& params = {});

/// Marker positions in F_w (EM reference 0's frame) from the measured reference poses (in the
/// tracker frame) and each holder's marker layout in its reference's frame (seed 003: the
/// coordinates come from the holders' CAD model): p_w = T_ref0^-1 T_ref_h m.
std::vector<Eigen::Vector3d> markers_in_reference0(const std::vector<Pose>& reference_poses,
                                                   const std::vector<std::vector<Eigen::Vector3d>>& layouts);

/// Mean of tip samples (seed 003 takes 50 per position) [m]; zero for none.
Eigen::Vector3d average(const std::vector<Eigen::Vector3d>& samples);

/// Mean of poses measured of a sensor that does not move (an EM reference): the mean
/// translation and the proper rotation nearest (Frobenius) to the mean rotation matrix (SVD
/// projection); identity for none.
Pose average_pose(const std::vector<Pose>& poses);

/// Result of three_point_frame().
struct FrameRegistration {
  std::optional<Pose> T_f_w;  // maps F_w coordinates into F_f
  std::string error;          // degenerate points
};

/// Eqs. (6)-(9) of seed 003: p1, p2 on the FE x axis (3 and 8 mm from the origin), p3 above
/// p2 (the guide moved up 5 mm), p0 the origin of F_f, all in F_w [m]. x = (p2-p1)/|p2-p1|,
/// z = x × (p3-p2)/|p3-p2| normalised, y = z × x (see the .cpp for the sign), and
/// T_w^f = [x y z p0; 0 0 0 1]^-1. Fails when |p2-p1| or the part of p3-p2 across x is
/// shorter than `min_length`.
FrameRegistration three_point_frame(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                                    const Eigen::Vector3d& p2, const Eigen::Vector3d& p3,
                                    double min_length = 0.5e-3);

}  // namespace acus::guidance

#include "guidance/ct_registration.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>

#include "devices/ct_scanner.h"
#include "devices/em_tracker.h"
#include "guidance/ct_segmentation.h"

namespace acus::guidance {
namespace {

constexpr double kMm = 1e-3;

Pose make_pose(double angle, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  Pose p = Pose::Identity();
  p.linear() = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  p.translation() = t;
  return p;
}

TEST(FitRigid, RecoversAKnownTransformAndRefusesCollinearPoints) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-0.05, 0.05);
  std::vector<Eigen::Vector3d> src, dst;
  const Pose T = make_pose(2.5, Eigen::Vector3d(1, -2, 0.5), Eigen::Vector3d(0.1, -0.02, 0.3));
  for (int i = 0; i < 10; ++i) {
    src.emplace_back(u(rng), u(rng), u(rng));
    dst.push_back(T * src.back());
  }
  const auto fit = fit_rigid(src, dst);
  ASSERT_TRUE(fit);
  EXPECT_TRUE(fit->matrix().isApprox(T.matrix(), 1e-12));
  EXPECT_NEAR(fit->linear().determinant(), 1.0, 1e-12);
  // a mirror image gets the best proper rotation, never a reflection
  std::vector<Eigen::Vector3d> mirrored;
  for (const auto& p : dst) mirrored.emplace_back(-p.x(), p.y(), p.z());
  EXPECT_NEAR(fit_rigid(src, mirrored)->linear().determinant(), 1.0, 1e-12);
  const std::vector<Eigen::Vector3d> line{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0),
                                          Eigen::Vector3d(2, 0, 0)};
  EXPECT_FALSE(fit_rigid(line, line));
  EXPECT_FALSE(fit_rigid(src, std::vector<Eigen::Vector3d>(src.begin(), src.begin() + 5)));
}

// Six points on the axes at +-10 mm; the target displaces the two x points by +d along z and
// the two y points by -d along z. The displacements sum to zero and are symmetric under
// p -> -p, so no translation or rotation (whose displacement w x p is antisymmetric) reduces
// them: the best fit is the identity and, by hand, ER = sqrt(4 d^2 / 6) = d sqrt(2/3).
TEST(Icp, RecoversAKnownTransformWithTheHandComputedRms) {
  const double a = 10 * kMm, d = 0.3 * kMm;
  const std::vector<Eigen::Vector3d> src{{a, 0, 0}, {-a, 0, 0}, {0, a, 0},
                                         {0, -a, 0}, {0, 0, a}, {0, 0, -a}};
  std::vector<Eigen::Vector3d> perturbed{{a, 0, d}, {-a, 0, d}, {0, a, -d},
                                         {0, -a, -d}, {0, 0, a}, {0, 0, -a}};
  const Pose T = make_pose(0.35, Eigen::Vector3d(0.3, 1, 0.2), Eigen::Vector3d(5, -3, 12) * kMm);
  std::vector<Eigen::Vector3d> target;
  for (const auto& p : perturbed) target.push_back(T * p);
  std::reverse(target.begin(), target.end());  // correspondences are unknown to ICP
  IcpParams params;
  params.try_principal_axes = false;  // the octahedron's covariance is isotropic
  const IcpResult r = icp(src, target, Pose::Identity(), params);
  ASSERT_TRUE(r.converged) << r.error;
  EXPECT_TRUE(r.transform.matrix().isApprox(T.matrix(), 1e-9)) << r.transform.matrix();
  EXPECT_NEAR(r.rms, d * std::sqrt(2.0 / 3.0), 1e-12);
  EXPECT_EQ(r.match, (std::vector<int>{5, 4, 3, 2, 1, 0}));
}

TEST(Icp, PrincipalAxisStartsFindLargeRotationsOfTheMarkerLayout) {
  std::vector<Eigen::Vector3d> model;  // the three default holders in the tracker frame
  for (const auto& h : devices::marker_holders(devices::default_em_references())) {
    for (const auto& m : h.markers) model.push_back(h.reference * m);
  }
  ASSERT_EQ(model.size(), 18u);
  const Pose T = make_pose(2.8, Eigen::Vector3d(-1, 0.4, 2), Eigen::Vector3d(0.2, 0.1, -0.4));
  std::vector<Eigen::Vector3d> scanned;
  for (const auto& p : model) scanned.push_back(T.inverse() * p);
  std::rotate(scanned.begin(), scanned.begin() + 7, scanned.end());
  const IcpResult r = icp(scanned, model);
  ASSERT_TRUE(r.converged) << r.error;
  EXPECT_TRUE(r.transform.matrix().isApprox(T.matrix(), 1e-9));
  EXPECT_LT(r.rms, 1e-12);
  // without the principal-axis starts, identity alone does not get there
  IcpParams plain;
  plain.try_principal_axes = false;
  const IcpResult lost = icp(scanned, model, Pose::Identity(), plain);
  EXPECT_FALSE(lost.converged);
  EXPECT_NE(lost.error.find("RMS error"), std::string::npos) << lost.error;
  // too few points
  EXPECT_NE(icp({model[0], model[1]}, model).error.find("at least 3"), std::string::npos);
}

// Scans the three default holders (18 copper markers) in a rotated, shifted CT frame with the
// default blur and noise, segments them and registers CT to EM (F_w = reference 0).
TEST(CtRegistration, SegmentedMarkersLieWithinAVoxelAndIcpRecoversCtToEm) {
  devices::CtScannerParams p;
  const std::vector<Pose> refs = devices::default_em_references();
  p.holders = devices::marker_holders(refs);
  p.frame = make_pose(0.4, Eigen::Vector3d(0.2, -0.3, 1), Eigen::Vector3d(0.03, -0.01, 0.05));
  p.seed = 11;
  sim::Snapshot world;  // no tissue: the holders on the table
  // a steel needle bright enough to pass the marker threshold: a filter removes it
  p.needle_hu = 30000;  // partial volume and blur dim a thin needle: 30000 HU pass 14000
  world.needle = {Eigen::Vector3f(0.0f, 0.0f, 0.01f), Eigen::Vector3f(0.0f, 0.0f, -0.03f)};
  world.needle_tip = Eigen::Vector3d(0, 0, -0.03);
  world.needle_radius = 0.635e-3f;
  const devices::CtScanner scanner(p);
  const devices::CtScan scan = scanner.scan(world);
  ASSERT_TRUE(scan.volume) << scan.error;
  const MarkerSegmentation seg = segment_markers(*scan.volume);
  ASSERT_EQ(seg.markers.size(), 18u);
  EXPECT_GE(seg.rejected_volume + seg.rejected_shape, 1);  // the needle
  const std::vector<Eigen::Vector3d> truth = scanner.truth(world).markers;
  double worst = 0.0;
  std::vector<Eigen::Vector3d> ct;
  for (const SegmentedMarker& m : seg.markers) {
    double best = 1.0;
    for (const auto& t : truth) best = std::min(best, (t - m.centre).norm());
    worst = std::max(worst, best);
    ct.push_back(m.centre);
    EXPECT_GT(m.sphericity, 0.8);
  }
  EXPECT_LT(worst, 0.46 * kMm);  // within a voxel
  // the model in F_w from the (here exact) reference poses; T_w_c = T_ref0^-1 T_world_c
  std::vector<std::vector<Eigen::Vector3d>> layouts;
  for (const auto& h : p.holders) layouts.push_back(h.markers);
  const std::vector<Eigen::Vector3d> model = markers_in_reference0(refs, layouts);
  const IcpResult r = register_ct_to_em(ct, model);
  ASSERT_TRUE(r.converged) << r.error;
  const Pose expected = refs[0].inverse() * p.frame;
  EXPECT_LT((r.transform.translation() - expected.translation()).norm(), 0.1 * kMm);
  EXPECT_LT(Eigen::AngleAxisd(r.transform.linear().transpose() * expected.linear()).angle(), 2e-3);
  EXPECT_LT(r.rms, 0.1 * kMm);
  // a marker lost (e.g. outside the region of interest): a message with the counts
  const IcpResult missing = register_ct_to_em(std::vector<Eigen::Vector3d>(ct.begin() + 1, ct.end()), model);
  EXPECT_FALSE(missing.converged);
  EXPECT_NE(missing.error.find("the CT shows 17 markers but the holders have 18: markers are missing"),
            std::string::npos) << missing.error;
  std::printf("worst marker centre error %.4f mm, ICP RMS %.4f mm\n", worst / kMm, r.rms / kMm);
}

TEST(CtSegmentation, ShapeCheckRejectsAShortRodOfMarkerVolume) {
  devices::CtScannerParams p;
  p.needle_hu = 30000;  // partial volume and blur dim a thin needle: 30000 HU pass 14000
  p.noise_sigma = 0.0;
  p.roi_min = Eigen::Vector3d(-5, -5, -8) * kMm;
  p.roi_max = Eigen::Vector3d(5, 5, 8) * kMm;
  sim::Snapshot world;
  world.needle = {Eigen::Vector3f(0.0f, 0.0f, 0.004f), Eigen::Vector3f(0.0f, 0.0f, -0.004f)};
  world.needle_tip = Eigen::Vector3d(0, 0, -0.004);
  world.needle_radius = 0.635e-3f;  // 8 mm of 18G: 10 mm^3, inside the volume filter
  const devices::CtScan scan = devices::CtScanner(p).scan(world);
  ASSERT_TRUE(scan.volume);
  const MarkerSegmentation seg = segment_markers(*scan.volume);
  EXPECT_EQ(seg.components, 1);
  EXPECT_EQ(seg.rejected_volume, 0);
  EXPECT_EQ(seg.rejected_shape, 1);
  EXPECT_TRUE(seg.markers.empty());
}

TEST(CtSegmentation, ComponentsAre26ConnectedAndCountedByHand) {
  devices::CtVolume v;
  v.dims = Eigen::Vector3i(5, 4, 3);
  v.spacing = Eigen::Vector3d::Constant(1e-3);
  v.hu.assign(60, 0);
  v.hu[v.index(0, 0, 0)] = 100;
  v.hu[v.index(1, 1, 1)] = 100;  // corner-touches (0,0,0): same component
  v.hu[v.index(4, 3, 2)] = 100;  // alone
  v.hu[v.index(3, 0, 0)] = 100;
  v.hu[v.index(3, 1, 0)] = 100;  // face neighbour of (3,0,0)
  v.hu[v.index(4, 0, 2)] = 50;   // below the threshold
  const auto comps = connected_components(v, 100);
  ASSERT_EQ(comps.size(), 3u);
  EXPECT_EQ(comps[0].voxels.size(), 2u);
  EXPECT_EQ(comps[1].voxels.size(), 2u);
  EXPECT_EQ(comps[2].voxels.size(), 1u);
  EXPECT_TRUE(comps[0].centroid.isApprox(Eigen::Vector3d(0.5e-3, 0.5e-3, 0.5e-3)));
  EXPECT_NEAR(comps[2].volume, 1e-9, 1e-21);
}

// F_f built by hand in F_w: origin o, axes the columns of R. The tip samples: p1, p2 at 3 and
// 8 mm along x, p3 5 mm from p2 along y (plus 0.4 mm along x: the guide's motion is not exactly
// perpendicular), each the average of 50 noisy samples.
TEST(ThreePointFrame, MatchesAHandBuiltFrameFromAveragedSamples) {
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 1, 0.3).normalized()).toRotationMatrix();
  const Eigen::Vector3d o(12 * kMm, -40 * kMm, 7 * kMm);
  const Eigen::Vector3d x = R.col(0), y = R.col(1);
  std::mt19937_64 rng(8);
  std::normal_distribution<double> noise(0.0, 0.1 * kMm);
  auto samples = [&](const Eigen::Vector3d& p, std::vector<Eigen::Vector3d>* out) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int i = 0; i < 50; ++i) {
      out->push_back(p + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
      sum += out->back();
    }
    return Eigen::Vector3d(sum / 50.0);  // the hand-computed mean
  };
  std::vector<Eigen::Vector3d> s0, s1, s2, s3;
  const Eigen::Vector3d m0 = samples(o, &s0), m1 = samples(o + 3 * kMm * x, &s1),
                        m2 = samples(o + 8 * kMm * x, &s2),
                        m3 = samples(o + 8 * kMm * x + 5 * kMm * y + 0.4 * kMm * x, &s3);
  EXPECT_TRUE(average(s1).isApprox(m1, 1e-14));
  EXPECT_TRUE(average(s2).isApprox(m2, 1e-14));
  EXPECT_TRUE(average(s3).isApprox(m3, 1e-14));
  // exact points first: the frame is the hand-built one
  const FrameRegistration exact = three_point_frame(o, o + 3 * kMm * x, o + 8 * kMm * x,
                                                    o + 8 * kMm * x + 5 * kMm * y + 0.4 * kMm * x);
  ASSERT_TRUE(exact.T_f_w) << exact.error;
  EXPECT_TRUE(exact.T_f_w->linear().isApprox(R.transpose(), 1e-12));
  EXPECT_TRUE(exact.T_f_w->translation().isApprox(-R.transpose() * o, 1e-12));
  const Eigen::Vector3d p = o + 2 * kMm * R.col(0) - 7 * kMm * R.col(1) + 30 * kMm * R.col(2);
  EXPECT_TRUE((*exact.T_f_w * p).isApprox(Eigen::Vector3d(2, -7, 30) * kMm, 1e-12));
  // from the averaged noisy samples: 0.1 mm noise / sqrt(50) per point over a 5 mm baseline
  const FrameRegistration avg = three_point_frame(average(s0), average(s1), average(s2), average(s3));
  ASSERT_TRUE(avg.T_f_w);
  EXPECT_NEAR(avg.T_f_w->linear().determinant(), 1.0, 1e-12);
  EXPECT_LT(Eigen::AngleAxisd(avg.T_f_w->linear() * R).angle(), 0.02);
  EXPECT_LT((*avg.T_f_w * m0).norm(), 1e-12);  // p0 is the origin of F_f
  // degenerate input
  EXPECT_FALSE(three_point_frame(o, o, o, o + y * kMm).T_f_w);
  const FrameRegistration along = three_point_frame(o, o + 3 * kMm * x, o + 8 * kMm * x, o + 12 * kMm * x);
  EXPECT_FALSE(along.T_f_w);
  EXPECT_NE(along.error.find("across the x axis"), std::string::npos);
}

}  // namespace
}  // namespace acus::guidance

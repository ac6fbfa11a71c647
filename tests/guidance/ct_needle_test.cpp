#include "guidance/ct_needle.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <memory>

#include "devices/ct_scanner.h"
#include "devices/em_tracker.h"
#include "sim/box_phantom.h"

namespace acus::guidance {
namespace {

constexpr double kMm = 1e-3;
constexpr double kPi = 3.14159265358979323846;

TEST(TipCompensation, IsTheSeedsEquation11) {
  // seed 003: L_b = 1.7 mm, D = 0.8 mm -> sqrt(2.89 - 0.64) = 1.5 mm
  EXPECT_NEAR(tip_compensation(1.7e-3, 0.8e-3), 1.5e-3, 1e-15);
  // a 30° bevel on an 18G needle: L_b = D / sin 30° = 2.54 mm -> L_c = D cot 30° = 2.1997 mm
  EXPECT_NEAR(tip_compensation(2.54e-3, 1.27e-3), 1.27e-3 * std::sqrt(3.0), 1e-15);
  EXPECT_EQ(tip_compensation(1e-3, 2e-3), 0.0);
}

// A gel block with a bone layer, the three marker holders, and an 18G needle (30° bevel)
// inserted 25 mm along a tilted, slightly bent path; the default scanner (0.46 mm, blur,
// noise). The markers and the bone must not be taken for the needle; the fitted tip with the
// slice and tip compensations must lie within a voxel of the true tip.
TEST(NeedleSegmentation, FindsTheNeedleAndFitsItsTipWithinAVoxel) {
  sim::BoxPhantomParams bp;
  bp.size = Eigen::Vector3d(40, 40, 40) * kMm;
  bp.layer_thickness = {30 * kMm, 10 * kMm};
  bp.element_size = 5 * kMm;
  bp.refined_size = 5 * kMm;
  bp.depth_size = 5 * kMm;
  const sim::TetMesh mesh = sim::make_box_phantom(bp);
  auto topo = std::make_shared<sim::SurfaceTopology>();
  topo->tets = mesh.tets;
  topo->tet_layer = mesh.tet_layer;
  sim::Snapshot s;
  s.topology = topo;
  for (int n = 0; n < mesh.nodes.cols(); ++n) s.nodes.push_back(mesh.nodes.col(n).cast<float>());
  s.box_min = Eigen::Vector3d(-20, -20, -40) * kMm;
  s.box_max = Eigen::Vector3d(20, 20, 0) * kMm;
  // the needle: from 60 mm above the surface down to 25 mm deep, tilted 10° about x, bending
  // 0.5 mm sideways over its last 30 mm (a circular-ish sag), 20 segments
  const Eigen::Vector3d entry(2 * kMm, -1 * kMm, 0);
  const Eigen::Vector3d dir = Eigen::AngleAxisd(10 * kPi / 180, Eigen::Vector3d::UnitX()) * Eigen::Vector3d(0, 0, -1);
  const double depth = 25 * kMm, above = 60 * kMm;
  for (int i = 0; i <= 20; ++i) {
    const double t = -above + (depth + above) * i / 20.0;  // signed length past the entry
    const double bend = t > -5 * kMm ? 0.5 * kMm * std::pow((t + 5 * kMm) / (depth + 5 * kMm), 2) : 0.0;
    s.needle.push_back((entry + t * dir + bend * Eigen::Vector3d::UnitX()).cast<float>());
  }
  s.needle_tip = s.needle.back().cast<double>();
  s.needle_radius = 0.635e-3f;
  s.needle_base = pose_from_z_axis(s.needle.front().cast<double>(), dir);
  devices::CtScannerParams p;
  p.layer_hu = {40.0, 1000.0};
  p.holders = devices::marker_holders(devices::default_em_references());
  p.seed = 4;
  const devices::CtScanner scanner(p);
  const devices::CtScan scan = scanner.scan(s);
  ASSERT_TRUE(scan.volume) << scan.error;

  const NeedleSegmentation seg = segment_needle(*scan.volume);
  ASSERT_TRUE(seg.error.empty()) << seg.error;
  EXPECT_GE(seg.clouds, 19);  // 18 markers and the needle at least
  EXPECT_EQ(seg.lines, 1);    // only the needle passes the size filter and r_line (eq. 10)
  EXPECT_LT(seg.r_line, 0.4);
  EXPECT_GT(std::abs(seg.direction.dot(dir)), 0.999);
  EXPECT_LT(seg.line_std, 0.5 * kMm);  // a thin, nearly straight cloud

  NeedleFitParams fp;
  const double d = 2.0 * s.needle_radius;
  fp.tip_compensation = tip_compensation(d / std::sin(p.needle_bevel_angle), d);  // 2.2 mm
  const NeedleFit fit = fit_needle(seg, dir, fp);
  ASSERT_TRUE(fit.error.empty()) << fit.error;
  EXPECT_GT(fit.axis.dot(dir), 0.999);
  const Eigen::Vector3d truth = scanner.truth(s).needle_tip;
  const double error = (fit.tip - truth).norm();
  std::printf("needle tip error %.3f mm (slice compensation %.3f mm, L_c %.3f mm, %zu slices); "
              "without the tip compensation %.3f mm\n",
              error / kMm, fit.slice_compensation / kMm, fp.tip_compensation / kMm,
              fit.centroids.size(), (fit.end - truth).norm() / kMm);
  EXPECT_LT(error, 0.46 * kMm);
}

// A steered needle is curved: a line through all of its slice centroids misses the tip; the
// line through the centroids of its last `fit_length` does not. Points on a circular arc of
// radius 300 mm and 60 mm length (6 mm of deflection at the end, hand-computed L²/2R), a ring of
// 8 points of radius 0.2 mm every 0.1 mm along it.
TEST(NeedleFit, FitLengthFollowsTheTipOfACurvedNeedle) {
  const double R = 0.3, L = 0.06;
  NeedleSegmentation seg;
  Eigen::Vector3d end = Eigen::Vector3d::Zero();
  for (int i = 0; i <= 600; ++i) {
    const double a = (L * i / 600) / R;  // arc angle
    const Eigen::Vector3d c(R * (1 - std::cos(a)), 0.0, -R * std::sin(a));  // down -z, bends +x
    const Eigen::Vector3d t(std::sin(a), 0.0, -std::cos(a));
    const Eigen::Vector3d n1 = t.cross(Eigen::Vector3d::UnitY()).normalized();
    for (int k = 0; k < 8; ++k) {
      const double phi = 2 * kPi * k / 8;
      seg.points.push_back(c + 0.2 * kMm * (std::cos(phi) * n1 + std::sin(phi) * Eigen::Vector3d::UnitY()));
    }
    end = c;
  }
  EXPECT_NEAR(end.x(), L * L / (2 * R), 0.05 * kMm);  // 6 mm
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& q : seg.points) mean += q;
  seg.centroid = mean / static_cast<double>(seg.points.size());
  seg.direction = (end - Eigen::Vector3d::Zero()).normalized();  // a chord: near the PCA axis
  NeedleFitParams whole, near_tip;
  near_tip.fit_length = 5 * kMm;
  const NeedleFit a = fit_needle(seg, Eigen::Vector3d(0, 0, -1), whole);
  const NeedleFit b = fit_needle(seg, Eigen::Vector3d(0, 0, -1), near_tip);
  ASSERT_TRUE(a.error.empty() && b.error.empty());
  std::printf("curved needle: tip error %.3f mm with the whole line, %.3f mm with the last 5 mm\n",
              (a.tip - end).norm() / kMm, (b.tip - end).norm() / kMm);
  // the least-squares line through a parabola x²/2R over [0, L] misses its end by 1/6 of the
  // deflection, L²/12R = 1 mm (hand-computed)
  EXPECT_NEAR((a.tip - end).norm(), L * L / (12 * R), 0.1 * kMm);
  EXPECT_LT((b.tip - end).norm(), 0.15 * kMm);
}

TEST(NeedleSegmentation, SaysSoWhenThereIsNoNeedle) {
  devices::CtVolume v;
  v.dims = Eigen::Vector3i(20, 20, 20);
  v.spacing = Eigen::Vector3d::Constant(0.5e-3);
  v.hu.assign(8000, -1000);
  for (int k = 8; k < 12; ++k)
    for (int j = 8; j < 12; ++j)
      for (int i = 8; i < 12; ++i) v.hu[v.index(i, j, k)] = 20000;  // a ball-like blob only
  const NeedleSegmentation seg = segment_needle(v);
  EXPECT_TRUE(seg.points.empty());
  EXPECT_EQ(seg.clouds, 1);
  EXPECT_NE(seg.error.find("no needle found"), std::string::npos) << seg.error;
  EXPECT_NE(fit_needle(seg, Eigen::Vector3d::UnitZ()).error.find("no segmented needle"), std::string::npos);
}

}  // namespace
}  // namespace acus::guidance

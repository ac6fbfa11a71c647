#include "devices/ct_scanner.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "sim/box_phantom.h"

namespace acus::devices {
namespace {

constexpr double kMm = 1e-3;
constexpr double kPi = 3.14159265358979323846;

// A two-layer box phantom 20 x 20 x 10 mm (x, y in [-10, 10] mm, z in [-10, 0] mm), the
// layers 5 mm each, as a snapshot at rest, without a needle.
sim::Snapshot phantom_snapshot() {
  sim::BoxPhantomParams bp;
  bp.size = Eigen::Vector3d(20, 20, 10) * kMm;
  bp.layer_thickness = {5 * kMm, 5 * kMm};
  bp.element_size = 4 * kMm;
  bp.refined_size = 2 * kMm;
  bp.refine_radius = 2 * kMm;
  bp.depth_size = 2.5 * kMm;
  const sim::TetMesh mesh = sim::make_box_phantom(bp);
  auto topo = std::make_shared<sim::SurfaceTopology>();
  topo->tets = mesh.tets;
  topo->tet_layer = mesh.tet_layer;
  sim::Snapshot s;
  s.topology = topo;
  for (int n = 0; n < mesh.nodes.cols(); ++n) s.nodes.push_back(mesh.nodes.col(n).cast<float>());
  s.box_min = Eigen::Vector3d(-10, -10, -10) * kMm;
  s.box_max = Eigen::Vector3d(10, 10, 0) * kMm;
  return s;
}

// An ideal scanner: no blur, no noise, two layers of 40 and 80 HU, a region of interest of
// 24.2 x 24.2 x 24.1 mm whose voxel centres miss the phantom's faces.
CtScannerParams ideal_params() {
  CtScannerParams p;
  p.psf_sigma = 0.0;
  p.noise_sigma = 0.0;
  p.layer_hu = {40.0, 80.0};
  p.roi_min = Eigen::Vector3d::Constant(-12.1 * kMm);
  p.roi_max = Eigen::Vector3d(12.1, 12.1, 12.0) * kMm;
  return p;
}

// Voxel centres of one axis of a volume [m].
std::vector<double> centres(const CtVolume& v, int axis) {
  std::vector<double> c;
  for (int i = 0; i < v.dims[axis]; ++i) c.push_back(v.origin[axis] + i * v.spacing[axis]);
  return c;
}

TEST(CtScanner, TissueVoxelsAreExactlyTheCentresInsideTheBoxWithTheirLayersValue) {
  const CtScan scan = CtScanner(ideal_params()).scan(phantom_snapshot());
  ASSERT_TRUE(scan.volume) << scan.error;
  const CtVolume& v = *scan.volume;
  // the grid: 24.2 mm / 0.46 mm -> 53 voxels per axis, centred on the cube
  EXPECT_EQ(v.dims, Eigen::Vector3i(53, 53, 53));
  EXPECT_NEAR(v.origin.x(), -26 * 0.46 * kMm, 1e-12);
  EXPECT_NEAR(v.origin.z(), -0.05 * kMm - 26 * 0.46 * kMm, 1e-12);
  // closed form: a centre is tissue when |x|, |y| < 10 mm and -10 < z < 0 mm, top layer above
  // z = -5 mm (no centre lies on a face: x = -11.96 + 0.46 i, z = -12.01 + 0.46 k mm)
  const auto cx = centres(v, 0), cy = centres(v, 1), cz = centres(v, 2);
  int64_t expected_tissue = 0, mismatches = 0;
  for (int k = 0; k < v.dims.z(); ++k) {
    for (int j = 0; j < v.dims.y(); ++j) {
      for (int i = 0; i < v.dims.x(); ++i) {
        const bool in = std::abs(cx[i]) < 10 * kMm && std::abs(cy[j]) < 10 * kMm &&
                        cz[k] < 0.0 && cz[k] > -10 * kMm;
        const int16_t want = !in ? -1000 : cz[k] > -5 * kMm ? 40 : 80;
        expected_tissue += in;
        mismatches += v.at(i, j, k) != want;
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_EQ(scan.tissue_voxels, expected_tissue);
  EXPECT_EQ(expected_tissue, 43 * 43 * 22);  // 43 centres in (-10, 10) mm (i = 5..47), 22 in
                                             // (-10, 0) mm (k = 5..26)
}

TEST(CtScanner, DeformedTetrahedraMoveTheImage) {
  sim::Snapshot s = phantom_snapshot();
  for (auto& n : s.nodes) n.z() -= 2e-3f;  // the whole block 2 mm down
  const CtScan scan = CtScanner(ideal_params()).scan(s);
  ASSERT_TRUE(scan.volume);
  const CtVolume& v = *scan.volume;
  const auto cz = centres(v, 2);
  const int i = v.dims.x() / 2, j = v.dims.y() / 2;
  for (int k = 0; k < v.dims.z(); ++k) {
    const int16_t want = cz[k] >= 0.0 || cz[k] > -2 * kMm ? -1000
                         : cz[k] > -7 * kMm               ? 40
                         : cz[k] > -12 * kMm              ? 80
                                                          : -1000;
    EXPECT_EQ(v.at(i, j, k), want) << "z = " << cz[k];
  }
}

TEST(CtScanner, MarkerIntensityIntegratesToTheSphereVolumeAndCentresOnTheTruth) {
  CtScannerParams p = ideal_params();
  // one holder, one marker at a point that is no voxel centre, in a rotated reference
  CtMarkerHolder h;
  h.reference = Pose(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()));
  h.reference.translation() = Eigen::Vector3d(1.234, -2.71, 5.5) * kMm;
  h.markers = {Eigen::Vector3d(0.3, 0.1, -0.2) * kMm};
  p.holders = {h};
  p.holder_margin = 0.0;
  p.holder_hu = -1000.0;  // no plastic: the marker alone in air above the phantom
  p.supersampling = 8;
  const CtScanner scanner(p);
  const sim::Snapshot snap = phantom_snapshot();
  const CtScan scan = scanner.scan(snap);
  ASSERT_TRUE(scan.volume);
  const CtVolume& v = *scan.volume;
  const Eigen::Vector3d truth = scanner.truth(snap).markers.at(0);
  EXPECT_TRUE(truth.isApprox(h.reference * h.markers[0]));
  // sum of covered fractions over the voxels near it: (HU - air) / (copper - air)
  double volume = 0.0;
  Eigen::Vector3d moment = Eigen::Vector3d::Zero();
  for (int k = 0; k < v.dims.z(); ++k) {
    for (int j = 0; j < v.dims.y(); ++j) {
      for (int i = 0; i < v.dims.x(); ++i) {
        if ((v.centre(i, j, k) - truth).norm() > 3 * kMm) continue;
        const double f = (v.at(i, j, k) + 1000.0) / 21000.0;
        volume += f * v.spacing.prod();
        moment += f * v.spacing.prod() * v.centre(i, j, k);
      }
    }
  }
  const double sphere = 4.0 / 3.0 * kPi * std::pow(1.5 * kMm, 3);  // 14.14 mm^3
  EXPECT_NEAR(volume / sphere, 1.0, 0.01);
  EXPECT_LT((moment / volume - truth).norm(), 0.01 * kMm);
}

TEST(CtScanner, NeedleCrossSectionIsItsAreaAndNothingLiesBeyondTheTip) {
  CtScannerParams p = ideal_params();
  p.needle_bevel_angle = 3.14159265358979323846 / 2;  // a flat end
  p.supersampling = 8;
  sim::Snapshot s = phantom_snapshot();
  // a straight needle along -z through (0.1, -0.2) mm, tip at z = -6.03 mm
  const Eigen::Vector3d tip(0.1 * kMm, -0.2 * kMm, -6.03 * kMm);
  s.needle = {Eigen::Vector3f(0.1e-3f, -0.2e-3f, 0.03f), tip.cast<float>()};
  s.needle_tip = tip;
  s.needle_radius = 0.635e-3f;  // 18G
  const CtScan scan = CtScanner(p).scan(s);
  ASSERT_TRUE(scan.volume);
  const CtVolume& v = *scan.volume;
  const auto cz = centres(v, 2);
  const double pixel = v.spacing.x() * v.spacing.y();
  const double area = kPi * 0.635e-3 * 0.635e-3;
  for (int k = 0; k < v.dims.z(); ++k) {
    // covered area of slice k within 3 mm of the axis: the needle replaces the background
    // (tissue or air)
    const double background = cz[k] > 0 ? -1000 : cz[k] > -5 * kMm ? 40 : cz[k] > -10 * kMm ? 80 : -1000;
    double covered = 0.0;
    for (int j = 0; j < v.dims.y(); ++j) {
      for (int i = 0; i < v.dims.x(); ++i) {
        if ((v.centre(i, j, k) - tip).head<2>().norm() > 3 * kMm) continue;
        covered += (v.at(i, j, k) - background) / (12000.0 - background) * pixel;
      }
    }
    const double slab_top = cz[k] + 0.5 * v.spacing.z(), slab_bottom = cz[k] - 0.5 * v.spacing.z();
    if (slab_bottom > tip.z()) {
      EXPECT_NEAR(covered / area, 1.0, 0.01) << "z = " << cz[k];
    } else if (slab_top < tip.z()) {
      EXPECT_NEAR(covered, 0.0, 1e-3 * area) << "z = " << cz[k];  // beyond the flat tip
    } else {
      // the slab the tip ends in: the covered fraction of its thickness
      EXPECT_NEAR(covered / area, (slab_top - tip.z()) / v.spacing.z(), 0.02);
    }
  }
  EXPECT_GT(scan.needle_voxels, 0);
}

// A 30° bevel: the plane through the point (on the wall) and the heel 2r cot(30°) = 2.2 mm
// behind it halves the cylinder over that length, so the needle's volume in the region is
// pi r^2 (L - 2.2 mm / 2); the slices inside the bevel are covered less than the shaft's.
TEST(CtScanner, BevelRemovesHalfACylinderOfItsLength) {
  CtScannerParams p = ideal_params();
  p.supersampling = 8;
  sim::Snapshot s = phantom_snapshot();
  const Eigen::Vector3d tip(0.1 * kMm, -0.2 * kMm, -6.03 * kMm);
  s.needle = {Eigen::Vector3f(0.1e-3f, -0.2e-3f, 0.03f), tip.cast<float>()};
  s.needle_tip = tip;
  s.needle_radius = 0.635e-3f;
  const double r = 0.635e-3, bevel = 2 * r / std::tan(30.0 * kPi / 180.0);
  double volume[2] = {0.0, 0.0};
  for (int flat = 0; flat < 2; ++flat) {
    p.needle_bevel_angle = flat ? kPi / 2 : 30.0 * kPi / 180.0;
    const CtScan scan = CtScanner(p).scan(s);
    ASSERT_TRUE(scan.volume);
    const CtVolume& v = *scan.volume;
    const auto cz = centres(v, 2);
    for (int k = 0; k < v.dims.z(); ++k) {
      const double background = cz[k] > 0 ? -1000 : cz[k] > -5 * kMm ? 40 : cz[k] > -10 * kMm ? 80 : -1000;
      for (int j = 0; j < v.dims.y(); ++j)
        for (int i = 0; i < v.dims.x(); ++i) {
          if ((v.centre(i, j, k) - tip).head<2>().norm() > 3 * kMm) continue;
          volume[flat] += (v.at(i, j, k) - background) / (12000.0 - background) * v.spacing.prod();
        }
    }
    // the needle leaves the region of interest through its top face
    const double length = v.origin.z() + (v.dims.z() - 0.5) * v.spacing.z() - tip.z();
    const double expected = kPi * r * r * (length - (flat ? 0.0 : 0.5 * bevel));
    EXPECT_NEAR(volume[flat] / expected, 1.0, 0.01) << (flat ? "flat" : "bevel");
  }
  EXPECT_NEAR((volume[1] - volume[0]) / (kPi * r * r * 0.5 * bevel), 1.0, 0.05);
}

TEST(CtScanner, BlurKeepsTheIntegralAndNoiseHasItsSpreadAndSeed) {
  CtScannerParams p = ideal_params();
  CtMarkerHolder h;
  h.markers = {Eigen::Vector3d(0, 0, 6 * kMm)};
  p.holders = {h};
  p.holder_margin = 0.0;
  p.holder_hu = -1000.0;
  const sim::Snapshot snap = phantom_snapshot();
  const CtScan sharp = CtScanner(p).scan(snap);
  p.psf_sigma = 0.5e-3;
  const CtScan blurred = CtScanner(p).scan(snap);
  ASSERT_TRUE(sharp.volume && blurred.volume);
  // the marker's excess over air, summed around it, is kept by the blur (to rounding)
  auto excess = [](const CtVolume& v) {
    double sum = 0.0;
    for (int k = 0; k < v.dims.z(); ++k)
      for (int j = 0; j < v.dims.y(); ++j)
        for (int i = 0; i < v.dims.x(); ++i)
          if ((v.centre(i, j, k) - Eigen::Vector3d(0, 0, 6 * kMm)).norm() < 4 * kMm)
            sum += v.at(i, j, k) + 1000.0;
    return sum;
  };
  EXPECT_NEAR(excess(*blurred.volume) / excess(*sharp.volume), 1.0, 2e-3);
  // the blurred peak is lower: sigma 0.5 mm against a 1.5 mm radius
  int16_t peak_sharp = -32768, peak_blur = -32768;
  for (int16_t x : sharp.volume->hu) peak_sharp = std::max(peak_sharp, x);
  for (int16_t x : blurred.volume->hu) peak_blur = std::max(peak_blur, x);
  EXPECT_EQ(peak_sharp, 20000);
  EXPECT_LT(peak_blur, 20000);

  // noise: the air corner of the volume, 20 HU std, the same with the same seed
  p.psf_sigma = 0.0;
  p.noise_sigma = 20.0;
  p.seed = 5;
  const CtScan n1 = CtScanner(p).scan(snap), n2 = CtScanner(p).scan(snap);
  p.seed = 6;
  const CtScan n3 = CtScanner(p).scan(snap);
  EXPECT_EQ(n1.volume->hu, n2.volume->hu);
  EXPECT_NE(n1.volume->hu, n3.volume->hu);
  const CtVolume& v = *n1.volume;
  double sum = 0, sum2 = 0;
  int count = 0;
  for (int k = v.dims.z() - 8; k < v.dims.z(); ++k)
    for (int j = 0; j < 8; ++j)
      for (int i = 0; i < v.dims.x(); ++i) {
        const double x = v.at(i, j, k) + 1000.0;
        sum += x;
        sum2 += x * x;
        ++count;
      }
  const double mean = sum / count, sd = std::sqrt(sum2 / count - mean * mean);
  // 3392 samples: standard error of the std ~1.2%; rounding to integers adds 1/12 HU^2
  EXPECT_NEAR(mean, 0.0, 1.5);
  EXPECT_NEAR(sd, std::sqrt(400.0 + 1.0 / 12.0), 20.0 * 0.05);
}

TEST(CtScanner, DefaultLayoutHasSixWellSeparatedMarkersAndNoSymmetry) {
  const std::vector<Eigen::Vector3d> m = default_marker_layout();
  ASSERT_EQ(m.size(), 6u);  // seed 003: six markers per printed part
  std::vector<double> d;
  for (size_t a = 0; a < m.size(); ++a)
    for (size_t b = a + 1; b < m.size(); ++b) d.push_back((m[a] - m[b]).norm());
  std::sort(d.begin(), d.end());
  EXPECT_GE(d.front(), 8.0 * kMm);  // hand-computed: the closest pair is 8.06 mm apart
  // all 15 distances differ: no rigid motion other than the identity maps the set onto itself
  for (size_t i = 1; i < d.size(); ++i) EXPECT_GT(d[i] - d[i - 1], 0.01 * kMm);
  // holders follow their references
  Pose r = Pose::Identity();
  r.translation() = Eigen::Vector3d(-0.05, 0.05, 0.0);
  const auto holders = marker_holders({Pose::Identity(), r});
  ASSERT_EQ(holders.size(), 2u);
  CtScannerParams p;
  p.holders = holders;
  const CtTruth t = CtScanner(p).truth(sim::Snapshot{});
  ASSERT_EQ(t.markers.size(), 12u);
  EXPECT_TRUE(t.markers[6].isApprox(Eigen::Vector3d(-0.05 + 0.012, 0.05, 0.002)));
}

TEST(CtScanner, FaultModelDisplacesEachMarkerByItsSigmaFromItsOwnSeed) {
  CtScannerParams p;
  p.holders = marker_holders({Pose::Identity(), Pose::Identity(), Pose::Identity()});
  // default: the spheres sit exactly at the layout
  {
    const CtScanner exact(p);
    for (size_t h = 0; h < 3; ++h) {
      for (size_t m = 0; m < 6; ++m) EXPECT_EQ(exact.real_markers()[h][m], p.holders[h].markers[m]);
    }
  }
  p.marker_position_error = 0.6 * kMm;
  p.marker_error_seed = 7;
  const CtScanner a(p);
  double sum2 = 0.0;
  int n = 0;
  for (size_t h = 0; h < 3; ++h) {
    for (size_t m = 0; m < 6; ++m) {
      const Eigen::Vector3d d = a.real_markers()[h][m] - p.holders[h].markers[m];
      sum2 += d.squaredNorm();
      n += 3;
    }
  }
  // 54 Gaussian coordinates: sum2 / sigma² is chi² with 54 degrees of freedom, whose 0.1% and
  // 99.9% quantiles are 27.4 and 91.9 (Wilson-Hilferty)
  EXPECT_GT(sum2 / (0.36 * kMm * kMm), 27.4);
  EXPECT_LT(sum2 / (0.36 * kMm * kMm), 91.9);
  EXPECT_EQ(n, 54);
  // the truth (what is imaged) is the displaced sphere; the scan noise's seed does not move it
  const CtTruth t = a.truth(sim::Snapshot{});
  EXPECT_TRUE(t.markers[7].isApprox(a.real_markers()[1][1]));
  p.seed = 99;
  EXPECT_EQ(CtScanner(p).real_markers(), a.real_markers());
  p.marker_error_seed = 8;
  EXPECT_NE(CtScanner(p).real_markers()[0][0], a.real_markers()[0][0]);
}

TEST(CtScanner, ReportsProgressAndRefusesBadRegions) {
  CtScannerParams p = ideal_params();
  std::vector<double> fractions;
  const CtScan ok = CtScanner(p).scan(phantom_snapshot(),
                                      [&](double f, std::string_view) { fractions.push_back(f); });
  ASSERT_TRUE(ok.volume);
  ASSERT_GE(fractions.size(), 3u);
  EXPECT_EQ(fractions.front(), 0.0);
  EXPECT_EQ(fractions.back(), 1.0);
  EXPECT_TRUE(std::is_sorted(fractions.begin(), fractions.end()));

  p.roi_max = Eigen::Vector3d(1, 1, -13 * kMm);  // max below min in z
  const CtScan empty = CtScanner(p).scan(phantom_snapshot());
  EXPECT_FALSE(empty.volume);
  EXPECT_NE(empty.error.find("region of interest is empty"), std::string::npos);

  p = ideal_params();
  p.voxel_size = 0.01e-3;  // 2420^3 voxels
  const CtScan huge = CtScanner(p).scan(phantom_snapshot());
  EXPECT_FALSE(huge.volume);
  EXPECT_NE(huge.error.find("more than the limit"), std::string::npos);
}

TEST(CtVolume, CheckNamesWhatIsWrong) {
  CtVolume v;
  v.dims = Eigen::Vector3i(2, 2, 2);
  v.hu.assign(8, 0);
  EXPECT_EQ(check_volume(v), "");
  v.spacing.y() = 0.0;
  EXPECT_NE(check_volume(v).find("spacing"), std::string::npos);
  v.spacing.y() = std::nan("");
  EXPECT_NE(check_volume(v).find("spacing"), std::string::npos);
  v.spacing.y() = 1e-3;
  v.hu.pop_back();
  EXPECT_NE(check_volume(v).find("7 values"), std::string::npos);
  v.dims.z() = 0;
  EXPECT_NE(check_volume(v).find("dimensions"), std::string::npos);
}

}  // namespace
}  // namespace acus::devices

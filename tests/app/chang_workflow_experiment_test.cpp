// `acus experiment chang-workflow` (issue 8 item 4, seed 003): a reduced case of the whole
// workflow (one target, a small CEM) through the simulated EM tracker, CT and robot, checked
// against closed-form expectations: the ICP RMS against the fault model's σ (eq. (12)),
// the target registration error against Fitzpatrick's formula, the three-point frame's error
// against the EM noise averaged over the samples, and the CT-segmented tip against the truth.
// Bad input (markers missing) gives a message, and the report has the common JSON form.
#include "app/experiments/chang_workflow.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <random>

#include "app/experiments/cem_planning.h"
#include "app/experiments/truth_world.h"
#include "devices/ct_scanner.h"
#include "guidance/ct_registration.h"

namespace acus::app {
namespace {

constexpr double kMm = 1e-3;

std::optional<Scenario> chang_scenario() {
  std::string error;
  std::optional<Scenario> s =
      experiments::load_asset_scenario("assets/scenarios/experiment-chang.toml", &error);
  EXPECT_TRUE(s) << error;
  return s;
}

experiments::ChangSettings small_settings() {
  experiments::ChangSettings set;
  set.cem.segments = 2;
  set.cem.samples = 4;
  set.cem.elites = 2;
  set.cem.max_iterations = 1;
  set.cem.seed = 5;
  return set;
}

// Fitzpatrick, West & Maurer (1998): expected squared target registration error of a rigid
// point registration with isotropic fiducial localisation error of 3-D RMS `fle`:
// TRE²(r) = FLE²/N (1 + 1/3 Σ_k d_k² / f_k²), d_k the target's distance from the fiducials'
// principal axis k, f_k the fiducials' RMS distance from it.
double fitzpatrick_tre(const std::vector<Eigen::Vector3d>& fiducials, const Eigen::Vector3d& target,
                       double fle) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : fiducials) mean += p;
  mean /= static_cast<double>(fiducials.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : fiducials) cov += (p - mean) * (p - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  double sum = 0.0;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d u = es.eigenvectors().col(k);
    double f2 = 0.0;
    for (const auto& p : fiducials) {
      const Eigen::Vector3d w = p - mean;
      f2 += (w - w.dot(u) * u).squaredNorm();
    }
    f2 /= static_cast<double>(fiducials.size());
    const Eigen::Vector3d w = target - mean;
    sum += (w - w.dot(u) * u).squaredNorm() / f2;
  }
  return std::sqrt(fle * fle / fiducials.size() * (1.0 + sum / 3.0));
}

TEST(ChangWorkflow, ExpectedIcpRmsIsTheResidualOfARigidFit) {
  // Monte Carlo of the closed form sigma sqrt(3 - 6/W): 18 points, one side displaced by a
  // Gaussian, the best rigid fit's eq. (12) RMS, 400 trials
  const std::vector<Eigen::Vector3d> layout = devices::default_marker_layout();
  std::vector<Eigen::Vector3d> cad;
  for (int h = 0; h < 3; ++h) {
    for (const auto& m : layout) cad.push_back(m + Eigen::Vector3d(0.1 * (h % 2), 0.1 * (h / 2), 0.0));
  }
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  const double sigma = 0.6 * kMm;
  double sum2 = 0.0;
  const int trials = 400;
  for (int t = 0; t < trials; ++t) {
    std::vector<Eigen::Vector3d> real;
    for (const auto& p : cad) real.push_back(p + sigma * Eigen::Vector3d(g(rng), g(rng), g(rng)));
    const auto fit = guidance::fit_rigid(real, cad);
    ASSERT_TRUE(fit);
    std::vector<int> match(cad.size());
    for (size_t i = 0; i < match.size(); ++i) match[i] = static_cast<int>(i);
    const double rms = guidance::registration_rms(real, cad, match, *fit);
    sum2 += rms * rms;
  }
  const double expected = experiments::expected_icp_rms(sigma, 18);
  EXPECT_NEAR(expected, sigma * std::sqrt(3.0 - 6.0 / 18.0), 1e-15);
  // the mean of 400 chi²(48)/18 draws: relative std sqrt(2/48/400) ≈ 1%
  EXPECT_NEAR(std::sqrt(sum2 / trials) / expected, 1.0, 0.04);
}

TEST(ChangWorkflow, FeFrameIsDepthLateralAndTheirCross) {
  std::optional<Scenario> s = chang_scenario();
  ASSERT_TRUE(s);
  const guidance::DriverGeometry g = experiments::cem_driver_geometry(*s);
  const Pose T = experiments::fe_frame(g);
  // Table I's (x, y) = (depth, lateral) is [y, 0, -x] mm in the scenario: T1 (42.08, 1.82)
  const Eigen::Vector3d t1 = T.inverse() * s->targets[0].position;
  EXPECT_NEAR(t1.x(), 42.08 * kMm, 1e-12);
  EXPECT_NEAR(t1.y(), 1.82 * kMm, 1e-12);
  EXPECT_NEAR(t1.z(), 0.0, 1e-12);
  EXPECT_NEAR(T.linear().determinant(), 1.0, 1e-12);
  // the calibrated fault: 0.625 mm per coordinate, 18 markers -> 1.02 mm expected
  EXPECT_NEAR(experiments::expected_icp_rms(s->ct.marker_position_error, 18), 1.02 * kMm,
              0.005 * kMm);
}

TEST(ChangWorkflow, SmallCaseThroughTheDevicesMeetsClosedFormBounds) {
  std::optional<Scenario> s = chang_scenario();
  ASSERT_TRUE(s);
  const Scenario model = experiments::cem_planning_default_model(*s);
  const experiments::ChangSettings set = small_settings();
  const Eigen::Vector3d target = s->targets[5].position;  // T6 (36.92, 0.12)
  const experiments::ChangCaseResult c =
      experiments::run_chang_case(*s, model, target, set, 11, 21);
  ASSERT_TRUE(c.ok) << c.stage << ": " << c.problem;
  std::printf("ICP %.3f mm, CT-EM %.3f, EM %.3f, targeting %.3f; CT tip - truth %.3f, truth "
              "targeting %.3f, target mapping %.3f, EM frame %.3f mm; plan %.1f s\n",
              c.icp_rms / kMm, c.ct_to_em / kMm, c.em_error / kMm, c.targeting / kMm,
              c.ct_tip_error / kMm, c.truth_targeting / kMm, c.target_mapping_error / kMm,
              c.em_frame_error / kMm, c.plan.wall_seconds);
  EXPECT_EQ(c.markers_found, 18);
  EXPECT_EQ(c.markers_expected, 18);
  EXPECT_EQ(c.plan.samples, 1 + 4);
  // eq. (12): one draw of 18 displaced markers; RSS / σ² is about chi²(48), whose 0.1% and
  // 99.9% quantiles are 23.2 and 84.1 (Wilson-Hilferty): the RMS within [0.69, 1.32] of its
  // expectation (the CT's own localisation error, ~0.03 mm, adds in quadrature)
  const double sigma = s->ct.marker_position_error;
  const double expected = experiments::expected_icp_rms(sigma, 18);
  EXPECT_GT(c.icp_rms, 0.69 * expected);
  EXPECT_LT(c.icp_rms, 1.32 * expected + 0.05 * kMm);
  // the three-point frame (eqs. 6-9): p1, p2 5 mm apart, each the mean of 50 samples with σ_p
  // per coordinate: the x axis tilts by σ_a = sqrt(2) σ_p / 5 mm per lateral component; at the
  // target's depth D that is an RMS of D sqrt(2) σ_a; the origin is off by sqrt(3) σ_p RMS;
  // 3 times their RMS bounds one draw (reference 0's pose, averaged over ~300 samples, adds
  // ~0.02 mm)
  const double sp = s->em_tracker.position_noise / std::sqrt(double(set.samples_per_point));
  const double angle = std::sqrt(2.0) * sp / 5e-3;
  const double depth = 36.92 * kMm;
  const double frame_rms = std::hypot(depth * std::sqrt(2.0) * angle, std::sqrt(3.0) * sp);
  EXPECT_LT(c.em_frame_error, 3.0 * frame_rms + 0.05 * kMm);
  // the target through the estimated chain: the frame's error plus the CT -> EM registration's
  // target error (Fitzpatrick, FLE = sqrt(3) σ over the 18 markers in F_c)
  devices::CtScanner scanner(s->ct);
  const devices::CtTruth ct_truth = scanner.truth(sim::Snapshot{});
  const Eigen::Vector3d target_c = s->ct.frame.inverse() * target;
  const double tre = fitzpatrick_tre(ct_truth.markers, target_c, std::sqrt(3.0) * sigma);
  std::printf("closed forms: ICP RMS %.3f mm, frame RMS %.3f mm, TRE %.3f mm\n", expected / kMm,
              frame_rms / kMm, tre / kMm);
  EXPECT_LT(c.target_mapping_error, c.em_frame_error + 3.0 * tre);
  // the post-op CT's tip within 1 mm of the truth (a 0.5 mm wire in 0.46 mm voxels)
  EXPECT_LT(c.ct_tip_error, 1.0 * kMm);
  // Table I's targeting is in F_c, against the truth target expressed there: by the triangle
  // inequality at most the truth's targeting error plus the CT tip's error (a frame mix-up
  // would break it)
  EXPECT_LE(c.targeting, c.truth_targeting + c.ct_tip_error + 1e-9);
  EXPECT_LT(c.em_error, 1.5 * kMm);
  EXPECT_LT(c.targeting, 2.0 * kMm);

  // the report: rows per target and column, the JSON form of the other experiments
  ExperimentResult r;
  r.experiment = "chang-workflow";
  std::vector<std::vector<experiments::ChangCaseResult>> cases(8);
  cases[5].push_back(c);
  ASSERT_EQ(experiments::chang_report(*s, set, cases, "", r), "");
  const nlohmann::json j = nlohmann::json::parse(format_json(r));
  EXPECT_EQ(j["experiment"], "chang-workflow");
  ASSERT_EQ(j["rows"].size(), 8u * 4 + 4 + 4);
  const nlohmann::json& icp_row = j["rows"][5 * 4 + 0];
  EXPECT_EQ(icp_row["case"], "T6 (36.92, 0.12): ICP error");
  EXPECT_NEAR(icp_row["ours_mean_mm"].get<double>(), c.icp_rms / kMm, 1e-9);
  EXPECT_DOUBLE_EQ(icp_row["paper_mean_mm"].get<double>(), 1.01);  // Table I, T6
  EXPECT_EQ(icp_row["runs"], 1);
  EXPECT_DOUBLE_EQ(j["rows"][5 * 4 + 3]["paper_mean_mm"].get<double>(), 0.11);
  // a target that was not run: no number (null), the paper's value kept
  EXPECT_TRUE(j["rows"][0]["ours_mean_mm"].is_null());
  EXPECT_DOUBLE_EQ(j["rows"][0]["paper_mean_mm"].get<double>(), 1.02);
  // the means: Table I's Mean row, its variance as the std
  const nlohmann::json& mean_t = j["rows"][8 * 4 + 3];
  EXPECT_EQ(mean_t["case"], "mean of the 8 targets: targeting");
  EXPECT_DOUBLE_EQ(mean_t["paper_mean_mm"].get<double>(), 0.40);
  EXPECT_NEAR(mean_t["paper_std_mm"].get<double>(), std::sqrt(0.12), 1e-12);
  EXPECT_NEAR(mean_t["ours_mean_mm"].get<double>(), c.targeting / kMm, 1e-9);
  for (const auto& row : j["rows"]) {
    for (const char* key : {"case", "ours_mean_mm", "ours_std_mm", "paper_mean_mm", "paper_std_mm",
                            "runs"}) {
      EXPECT_TRUE(row.contains(key)) << key;
    }
  }
}

TEST(ChangWorkflow, MissingMarkersStopTheCaseWithAMessage) {
  std::optional<Scenario> s = chang_scenario();
  ASSERT_TRUE(s);
  // the copper below the marker threshold (14000 HU): the pre-op CT shows no markers
  s->ct.marker_hu = 5000.0;
  experiments::ChangSettings set = small_settings();
  set.samples_per_point = 10;  // the registration's precision does not matter here
  const experiments::ChangCaseResult c = experiments::run_chang_case(
      *s, experiments::cem_planning_default_model(*s), s->targets[0].position, set, 3, 4);
  EXPECT_FALSE(c.ok);
  EXPECT_EQ(c.stage, "pre-op CT");
  EXPECT_NE(c.problem.find("markers are missing"), std::string::npos) << c.problem;
  EXPECT_EQ(c.markers_expected, 18);
  // the report names it in the row and the warnings
  ExperimentResult r;
  std::vector<std::vector<experiments::ChangCaseResult>> cases(8);
  cases[0].push_back(c);
  ASSERT_EQ(experiments::chang_report(*s, small_settings(), cases, "", r), "");
  EXPECT_NE(r.rows[0].note.find("1 of 1 runs failed: pre-op CT"), std::string::npos) << r.rows[0].note;
  EXPECT_FALSE(r.warnings.empty());
}

// The workflow's failure paths, each from the inputs that cause it (without running a case).
// ICP that finds no rigid fit: the CT's 18 markers stretched 3x along x against the holders'.
TEST(ChangWorkflow, IcpThatDoesNotConvergeIsAMessage) {
  std::vector<Eigen::Vector3d> em, ct, moved;
  const std::vector<Eigen::Vector3d> layout = devices::default_marker_layout();
  for (int h = 0; h < 3; ++h) {
    for (const Eigen::Vector3d& p : layout) em.push_back(p + Eigen::Vector3d(0.06 * h, 0.01 * h, 0));
  }
  Pose T = Pose::Identity();
  T.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.01, -0.02, 0.03);
  for (const Eigen::Vector3d& p : em) {
    ct.push_back(Eigen::Vector3d(3.0 * p.x(), p.y(), p.z()));
    moved.push_back(T.inverse() * p);  // the same markers, rigidly moved (control)
  }
  const experiments::ChangRegistration bad = experiments::chang_register(ct, em);
  EXPECT_FALSE(bad.icp.converged);
  EXPECT_EQ(bad.error.rfind("CT -> EM registration: ICP settled at an RMS error of ", 0), 0u)
      << bad.error;
  EXPECT_NE(bad.error.find("above the limit of 3.000000 mm"), std::string::npos) << bad.error;
  // a NaN centre (a corrupt volume's marker) is a message too
  std::vector<Eigen::Vector3d> nan = moved;
  nan[4].y() = std::nan("");
  EXPECT_EQ(experiments::chang_register(nan, em).error,
            "CT -> EM registration: ICP got a point that is not finite");
  // control: the rigidly moved markers register exactly
  const experiments::ChangRegistration ok = experiments::chang_register(moved, em);
  EXPECT_TRUE(ok.error.empty()) << ok.error;
  EXPECT_LT(ok.icp.rms, 1e-9);
  EXPECT_LT((ok.icp.transform.matrix() - T.matrix()).norm(), 1e-9);
}

// A post-op CT without a needle (a marker-like ball only) and, as the control, one with a
// straight steel rod: the rod is found, the ball gives the case's message.
TEST(ChangWorkflow, ANeedleNotFoundInThePostOpCtIsAMessage) {
  devices::CtVolume v;
  v.dims = Eigen::Vector3i(24, 24, 60);
  v.spacing = Eigen::Vector3d::Constant(0.5e-3);
  v.hu.assign(static_cast<size_t>(24 * 24 * 60), 40);  // soft tissue
  devices::CtVolume rod = v;
  for (int k = 8; k < 12; ++k)
    for (int j = 8; j < 12; ++j)
      for (int i = 8; i < 12; ++i) v.hu[v.index(i, j, k)] = 20000;  // a ball-like blob
  for (int k = 10; k < 50; ++k)  // 20 mm of a 1 mm steel rod along +z, its tip at k = 49
    for (int j = 11; j < 13; ++j)
      for (int i = 11; i < 13; ++i) rod.hu[rod.index(i, j, k)] = 3000;
  const experiments::ChangSettings set;
  const double diameter = 1.27e-3, bevel = 30.0 * 3.14159265358979323846 / 180.0;
  const experiments::ChangNeedle none =
      experiments::chang_find_needle(v, set, diameter, bevel, Eigen::Vector3d::UnitZ());
  EXPECT_EQ(none.error.rfind("no needle found: ", 0), 0u) << none.error;
  const experiments::ChangNeedle found =
      experiments::chang_find_needle(rod, set, diameter, bevel, Eigen::Vector3d::UnitZ());
  ASSERT_TRUE(found.error.empty()) << found.error;
  // the rod's end voxel centre, plus the tip compensation L_c = D cot 30° (eq. 11) at most
  const Eigen::Vector3d end(11.5 * 0.5e-3, 11.5 * 0.5e-3, 49 * 0.5e-3);
  EXPECT_LT((found.fit.tip - end).norm(), diameter * std::sqrt(3.0) + 1e-3)
      << found.fit.tip.transpose();
}

}  // namespace
}  // namespace acus::app

// Bevel-tip steering (issue 4 item 3e): a 0.5 mm nitinol wire with a 30° bevel in 25 and 90 kPa
// gelatin bends with the radius of seed 004's eq. 4, r = 17900 E^-0.49 + 25.98 (mm, Pa), and an
// axial rotation of 180° flips the bending plane.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "sim/needle_tissue.h"
#include "sim/simulation.h"

namespace acus::sim {
namespace {

// radius of the least-squares circle (Kåsa's algebraic fit) through points in the x-z plane
double fit_radius(const std::vector<Eigen::Vector2d>& p) {
  Eigen::MatrixXd a(p.size(), 3);
  Eigen::VectorXd b(p.size());
  for (size_t i = 0; i < p.size(); ++i) {
    a(i, 0) = p[i].x();
    a(i, 1) = p[i].y();
    a(i, 2) = 1.0;
    b[i] = p[i].squaredNorm();
  }
  const Eigen::Vector3d c = a.colPivHouseholderQr().solve(b);
  const Eigen::Vector2d centre(0.5 * c[0], 0.5 * c[1]);
  return std::sqrt(c[2] + centre.squaredNorm());
}

struct Curve {
  double radius = 0.0;      // [m]
  double deflection = 0.0;  // lateral tip offset along x at the end [m]
};

Curve insert_wire(double e_pa, double roll, double gain) {
  ModelParams p;
  p.phantom.size = {0.05, 0.03, 0.06};
  p.phantom.layer_thickness = {0.06};
  p.phantom.element_size = 0.008;
  p.phantom.refined_size = 0.0025;
  p.phantom.refine_radius = 0.01;
  p.phantom.depth_size = 0.003;
  Material gel;
  gel.name = "gelatin";
  gel.young_modulus = e_pa;
  gel.poisson_ratio = 0.45;
  gel.density = 1030.0;
  gel.puncture_force = 0.05;
  gel.cutting_force = 0.02;
  gel.friction = 0.2;
  p.layers = {gel};
  p.solver.gravity.setZero();
  p.solver.start_at_equilibrium = false;
  p.needle.name = "0.5 mm nitinol wire";
  p.needle.length = 0.08;
  p.needle.outer_diameter = 0.5e-3;
  p.needle.inner_diameter = 0.0;
  p.needle.young_modulus = 75e9;
  p.needle.shear_modulus = 75e9 / (2.0 * 1.33);
  p.needle.density = 6450.0;
  p.needle.bevel_angle = 30.0 * 3.14159265358979 / 180.0;
  p.needle.beams = 16;
  p.interaction.constraint_distance = 0.004;
  p.interaction.bevel_steering = gain;
  ModelBuild b = build_model(p);
  EXPECT_TRUE(b.model);
  if (!b.model) return {};
  const Eigen::Vector3d dir(0, 0, -1);
  auto base_at = [&](double d) {
    Pose base = pose_from_z_axis(Eigen::Vector3d(0, 0, -d) - dir * p.needle.length, dir);
    base.rotate(Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()));
    return base;
  };
  Simulation sim(std::move(*b.model), base_at(-0.002));
  std::vector<Eigen::Vector2d> path;
  const double speed = 0.01, h = sim.model().solver.time_step, depth = 0.045;
  const int n = static_cast<int>((depth + 0.002) / (speed * h));
  for (int k = 1; k <= n; ++k) {
    const double d = -0.002 + (depth + 0.002) * k / n;
    sim.step({base_at(d)});
    if (sim.paused()) {
      ADD_FAILURE() << sim.last_report().problem;
      return {};
    }
    const Eigen::Vector3d tip = sim.state().needle.x.col(sim.state().needle.x.cols() - 1);
    if (-tip.z() > 0.01) path.emplace_back(tip.x(), tip.z());
  }
  Curve c;
  c.radius = fit_radius(path);
  c.deflection = path.back().x();
  if (std::getenv("ACUS_VERBOSE")) {
    std::printf("E %.0f kPa roll %.2f gain %.2f: r = %.1f mm, deflection %.2f mm, y %.3f mm\n",
                e_pa * 1e-3, roll, gain, c.radius * 1e3, c.deflection * 1e3,
                sim.state().needle.x(1, sim.state().needle.x.cols() - 1) * 1e3);
  }
  return c;
}

double seed004_radius(double e_pa) { return 1e-3 * (17900.0 * std::pow(e_pa, -0.49) + 25.98); }

// The calibration (gain 35, InteractionParams' default) and its check: within 25% of eq. 4 at
// both stiffnesses (the gain was fitted to balance the two errors, -> about ±8%). The four
// insertions are three tests so that ctest runs them side by side.
TEST(NeedleBevel, WireBendsWithTheRadiusOfSeed004) {
  const double gain = InteractionParams{}.bevel_steering;
  const Curve soft = insert_wire(25e3, 0.0, gain);
  const Curve stiff = insert_wire(90e3, 0.0, gain);
  EXPECT_NEAR(soft.radius / seed004_radius(25e3), 1.0, 0.25) << soft.radius;
  EXPECT_NEAR(stiff.radius / seed004_radius(90e3), 1.0, 0.25) << stiff.radius;
  EXPECT_LT(stiff.radius, soft.radius) << "stiffer gelatin, tighter curve";
  // towards the bevel's point: the tip frame's +x at roll 0
  EXPECT_GT(soft.deflection, 0.004);
}

TEST(NeedleBevel, RollOf180DegreesFlipsTheBendingPlane) {
  // the same insertion as the 25 kPa one above, the needle turned half a turn: the same
  // radius (eq. 4) on the other side (the bevel's point now along -x)
  const Curve flipped = insert_wire(25e3, 3.14159265358979, InteractionParams{}.bevel_steering);
  EXPECT_LT(flipped.deflection, -0.004) << "180 degrees of roll bends the other way";
  EXPECT_NEAR(flipped.radius / seed004_radius(25e3), 1.0, 0.25) << flipped.radius;
}

TEST(NeedleBevel, WithoutBevelSteeringTheWireGoesStraight) {
  // a tenth of the 4 mm the steered wire must at least reach (above)
  const Curve straight = insert_wire(25e3, 0.0, 0.0);
  EXPECT_LT(std::abs(straight.deflection), 0.1 * 0.004);
}

}  // namespace
}  // namespace acus::sim

// The tip Jacobian in constraint space (seed 000; issue 7 item 3): each column, from one
// re-solve of the last step's constraint problem with the same W, against a full
// re-simulation of that step with the base perturbed.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

#include "sim/needle_tissue.h"
#include "sim/simulation.h"

namespace acus::sim {
namespace {

ModelParams params() {
  ModelParams p;
  p.phantom.size = {0.03, 0.03, 0.03};
  p.phantom.layer_thickness = {0.03};
  p.phantom.element_size = 0.006;
  p.phantom.refined_size = 0.0015;
  p.phantom.refine_radius = 0.003;
  p.phantom.depth_size = 0.002;
  Material gel;
  gel.young_modulus = 25e3;
  gel.poisson_ratio = 0.45;
  gel.puncture_force = 0.6;
  gel.cutting_force = 0.3;
  gel.friction = 20.0;
  p.layers = {gel};
  p.solver.time_step = 0.01;
  p.solver.gravity.setZero();
  p.solver.start_at_equilibrium = false;
  // deterministic: the same factor in every copy of the run (no worker thread)
  p.solver.tissue.refactor = RefactorPolicy::EveryStep;
  p.needle.length = 0.1;
  p.needle.beams = 10;
  p.interaction.constraint_distance = 0.003;
  p.interaction.pgs_tolerance = 1e-10;
  p.interaction.pgs_max_iterations = 2000;
  return p;
}

// base of a vertical insertion whose tip is at depth d below the top, slightly off the axis
Pose base_at(const Model& m, double d) {
  const Eigen::Vector3d tip(0.0002, 0.0001, m.box_max.z() - d);
  return pose_from_z_axis(tip + Eigen::Vector3d(0, 0, m.needle.length), Eigen::Vector3d(0, 0, -1));
}

Pose perturbed(const Pose& b, int dof, double eps) {
  Pose p = b;
  if (dof < 3) {
    p.translation()[dof] += eps;
  } else {
    // rotation vector about the base position, world frame
    p.linear() = Eigen::AngleAxisd(eps, Eigen::Vector3d::Unit(dof - 3)).toRotationMatrix() *
                 b.linear();
  }
  return p;
}

Eigen::Vector3d tip_of(const Simulation& s) {
  return s.state().needle.x.col(s.state().needle.x.cols() - 1);
}

TEST(TipJacobian, MatchesAFullResimulationOfTheStep) {
  // one reference run and one per tested DOF, in lockstep: lateral x, axial z, rotation about y
  const std::vector<int> dofs = {0, 2, 4};
  const double eps_t = 2e-5, eps_r = 2e-4;  // [m], [rad]
  std::vector<std::unique_ptr<Simulation>> runs;
  for (size_t i = 0; i <= dofs.size(); ++i) {
    ModelBuild b = build_model(params());
    ASSERT_TRUE(b.model) << b.errors.front();
    const Pose start = base_at(*b.model, -0.001);
    runs.push_back(std::make_unique<Simulation>(std::move(*b.model), start));
  }
  const Model& model = runs[0]->model();
  // insert to 10 mm at 20 mm/s, all runs identical
  const int n = 55;
  for (int k = 1; k <= n; ++k) {
    const Pose b = base_at(model, -0.001 + 0.011 * k / n);
    for (auto& r : runs) {
      r->step({b});
      ASSERT_FALSE(r->paused()) << r->last_report().problem;
    }
  }
  ASSERT_EQ(tip_of(*runs[0]), tip_of(*runs[1]));  // lockstep is exact
  ASSERT_EQ(runs[0]->state().interaction.phase, TipPhase::Inside);
  ASSERT_GE(runs[0]->state().interaction.sliding.size(), 2u);

  // the step under test: the reference with the base held, the others perturbed
  const Pose b = base_at(model, 0.010);
  runs[0]->step({b});
  const TipJacobian jac = runs[0]->interaction()->tip_jacobian(runs[0]->state());
  ASSERT_TRUE(jac.ok) << jac.problem;
  EXPECT_EQ(jac.solves, 6);
  EXPECT_GT(jac.free_rows, 0);
  for (size_t i = 0; i < dofs.size(); ++i) {
    const int dof = dofs[i];
    const double eps = dof < 3 ? eps_t : eps_r;
    Simulation& r = *runs[i + 1];
    r.step({perturbed(b, dof, eps)});
    ASSERT_FALSE(r.paused());
    const Eigen::Vector3d full = (tip_of(r) - tip_of(*runs[0])) / eps;
    const Eigen::Vector3d cs = jac.J.block<3, 1>(0, dof);
    // the constrained response differs from the rigid one (the tissue holds the shaft) ...
    Eigen::Vector3d rigid = Eigen::Vector3d::Zero();
    if (dof < 3) {
      rigid[dof] = 1.0;
    } else {
      rigid = Eigen::Vector3d::Unit(dof - 3).cross(jac.tip - b.translation());
    }
    // (not along the axis: there the tip cuts and the shaft slips, so it moves almost rigidly)
    if (dof != 2) {
      EXPECT_GT((full - rigid).norm(), 0.05 * rigid.norm()) << "dof " << dof;
    }
    if (std::getenv("ACUS_VERBOSE")) {
      std::printf("dof %d: relative difference %.2e, constrained/rigid %.3f\n", dof,
                  (cs - full).norm() / full.norm(), full.norm() / std::max(1e-12, rigid.norm()));
    }
    // ... and the constraint-space column matches the full step within 1%
    EXPECT_LT((cs - full).norm(), 0.01 * full.norm())
        << "dof " << dof << ": constraint space " << cs.transpose() << ", full "
        << full.transpose();
  }
}

TEST(TipJacobian, WithoutConstraintsTheNeedleMovesRigidly) {
  ModelBuild bld = build_model(params());
  ASSERT_TRUE(bld.model);
  const Pose b = base_at(*bld.model, -0.005);  // 5 mm above the surface
  Simulation sim(std::move(*bld.model), b);
  sim.step({b});
  const TipJacobian j = sim.interaction()->tip_jacobian(sim.state());
  ASSERT_TRUE(j.ok);
  EXPECT_EQ(j.solves, 0);
  const Eigen::Vector3d arm = j.tip - b.translation();  // about (0, 0, −L)
  const Eigen::Matrix3d jt = j.J.block<3, 3>(0, 0);
  EXPECT_TRUE(jt.isApprox(Eigen::Matrix3d::Identity()));
  const Eigen::Vector3d jr = j.J.block<3, 1>(0, 3);
  EXPECT_TRUE(jr.isApprox(Eigen::Vector3d::UnitX().cross(arm)));
  const double turn = j.J.block<3, 1>(3, 3).norm();
  EXPECT_NEAR(turn, 1.0, 1e-6);  // the direction turns with the base
}

}  // namespace
}  // namespace acus::sim

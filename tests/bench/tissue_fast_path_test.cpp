// Tests of the tissue solver's fast paths (sim/tissue_solver.cpp, sim/tet_fem.cpp): the
// closed-form co-rotated element stiffness, the matrix-free system product, the Newton-step
// rotation extraction, the shared element pass and its invalidation, and the asynchronous
// policy at rest. (They sit beside the benchmarks because they test what makes the step fast;
// they belong with tests/sim/tissue_solver_test.cpp.)

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <cstdlib>
#include <vector>

#include "sim/model.h"
#include "sim/simulation.h"
#include "sim/tet_fem.h"
#include "sim/tissue_solver.h"

namespace acus::sim {
namespace {

Model two_layer_block(IntegrationMode mode = IntegrationMode::Dynamic) {
  ModelParams p;
  p.phantom.size = {0.02, 0.024, 0.03};
  p.phantom.layer_thickness = {0.012, 0.018};
  p.phantom.element_size = p.phantom.refined_size = p.phantom.depth_size = 0.005;
  p.phantom.refine_radius = 0.0;
  Material top, bottom;
  top.young_modulus = 2e4;
  top.poisson_ratio = 0.45;
  top.density = 1000.0;
  top.rayleigh_mass = 1.5;
  top.rayleigh_stiffness = 0.02;
  bottom.young_modulus = 9e4;
  bottom.poisson_ratio = 0.3;
  bottom.density = 1100.0;
  bottom.rayleigh_mass = 0.5;
  bottom.rayleigh_stiffness = 0.005;
  p.layers = {top, bottom};
  p.fixed_faces = {BoxFace::ZMin};
  p.solver.mode = mode;
  ModelBuild b = build_model(p);
  EXPECT_TRUE(b.model) << (b.errors.empty() ? "" : b.errors[0]);
  return std::move(*b.model);
}

// A one-layer block of 4 mm elements, fixed at the bottom, whose top is pushed by a square
// indenter of half-width `half` [m] to `displacement` over `ramp` seconds
ModelParams indented_block(const Eigen::Vector3d& size, double half,
                           const Eigen::Vector3d& displacement, double ramp) {
  ModelParams p;
  p.phantom.size = size;
  p.phantom.layer_thickness = {size.z()};
  p.phantom.element_size = p.phantom.refined_size = p.phantom.depth_size = 0.004;
  p.phantom.refine_radius = 0.0;
  p.layers[0].rayleigh_mass = 1.0;
  p.layers[0].rayleigh_stiffness = 0.01;
  PrescribedDisplacement indenter;
  indenter.box = Eigen::AlignedBox3d(Eigen::Vector3d(-half, -half, -0.0001),
                                     Eigen::Vector3d(half, half, 0.0001));
  indenter.displacement = displacement;
  indenter.ramp_time = ramp;
  p.prescribed = {indenter};
  return p;
}

// a large rotation, a translation and a smooth non-affine deformation
Eigen::Matrix3Xd deformed(const Model& m, double amplitude) {
  const Eigen::Matrix3d r =
      Eigen::AngleAxisd(0.9, Eigen::Vector3d(0.2, -1.0, 0.5).normalized()).toRotationMatrix();
  Eigen::Matrix3Xd x = m.mesh.nodes;
  for (int i = 0; i < x.cols(); ++i) {
    const Eigen::Vector3d p = m.mesh.nodes.col(i);
    const Eigen::Vector3d u(std::sin(90 * p.z()) * 0.3, std::cos(70 * p.x()) * 0.2,
                            std::sin(60 * p.y() + 40 * p.x()) * 0.25);
    x.col(i) = r * (p + amplitude * u) + Eigen::Vector3d(0.01, -0.02, 0.03);
  }
  return x;
}

TEST(TetFemFastPath, ClosedFormCorotatedStiffnessIsRKRt) {
  const TetRest rest = tet_rest({0, 0, 0}, {0.01, 0.001, 0}, {0.002, 0.012, 0.001},
                                {0.001, 0.002, 0.009});
  const Lame l = lame_parameters(3e4, 0.42);
  const Eigen::Matrix3d r =
      Eigen::AngleAxisd(2.3, Eigen::Vector3d(1, -2, 0.4).normalized()).toRotationMatrix();
  Mat12 rr = Mat12::Zero();
  for (int k = 0; k < 4; ++k) rr.block<3, 3>(3 * k, 3 * k) = r;
  const Mat12 expect = rr * tet_stiffness(rest, isotropic_elasticity(3e4, 0.42)) * rr.transpose();
  EXPECT_LT((corotated_stiffness(rest, l, r) - expect).norm(), 1e-12 * expect.norm());
}

TEST(TetFemFastPath, RotationExtractionConvergesQuadraticallyFromAWarmStart) {
  // a 25% anisotropic stretch, warm start 0.05 rad off: three Newton iterations reach 1e-12
  // (Müller's step closes about 2/3 of the angle per iteration and would need ~25)
  Eigen::Matrix3d s;
  s << 1.25, 0.05, 0.0, 0.05, 0.85, 0.04, 0.0, 0.04, 1.1;
  const Eigen::Matrix3d r0 =
      Eigen::AngleAxisd(1.2, Eigen::Vector3d(0.3, 0.4, -1.0).normalized()).toRotationMatrix();
  const Eigen::Matrix3d f = r0 * s;
  Eigen::Quaterniond q(Eigen::AngleAxisd(0.05, Eigen::Vector3d(1, 1, 0).normalized()) *
                       Eigen::Quaterniond(r0));
  const Eigen::Matrix3d r = extract_rotation(f, q, 3, 1e-14);
  EXPECT_LT((r - polar_rotation(f)).norm(), 1e-12);
  // from far away (a quarter turn) it still converges, through Müller's robust steps
  Eigen::Quaterniond far(Eigen::AngleAxisd(1.6, Eigen::Vector3d::UnitZ()) *
                         Eigen::Quaterniond(r0));
  EXPECT_LT((extract_rotation(f, far, 100) - polar_rotation(f)).norm(), 1e-10);
}

// A p = (1/h² + α/h) M p + Σ_e (1 + β_e/h) R_e K_e R_eᵀ p_e on the free DOFs, with the
// rotations of the polar decomposition and K_e from tet_stiffness: independent of the solver
Eigen::VectorXd reference_product(const Model& m, const TissueSolver& solver,
                                  const Eigen::Matrix3Xd& x, double h, const Eigen::VectorXd& p) {
  const int n = static_cast<int>(m.mesh.nodes.cols());
  std::vector<int> dof(3 * n, 0);
  for (int i : m.fixed_nodes) dof[3 * i] = dof[3 * i + 1] = dof[3 * i + 2] = -1;
  int nf = 0;
  for (int& k : dof) {
    if (k == 0) k = nf++;
  }
  Eigen::VectorXd full = Eigen::VectorXd::Zero(3 * n), out = Eigen::VectorXd::Zero(3 * n);
  for (int j = 0; j < 3 * n; ++j) {
    if (dof[j] >= 0) full[j] = p[dof[j]];
  }
  Eigen::VectorXd alpha_mass = Eigen::VectorXd::Zero(n);
  for (size_t e = 0; e < m.mesh.tets.size(); ++e) {
    const auto& t = m.mesh.tets[e];
    const Material& mat = m.layers[m.mesh.tet_layer[e]];
    const TetRest rest = tet_rest(m.mesh.nodes.col(t[0]), m.mesh.nodes.col(t[1]),
                                  m.mesh.nodes.col(t[2]), m.mesh.nodes.col(t[3]));
    const Eigen::Matrix3d r = polar_rotation(
        deformation_gradient(rest, x.col(t[0]), x.col(t[1]), x.col(t[2]), x.col(t[3])));
    Mat12 rr = Mat12::Zero();
    for (int k = 0; k < 4; ++k) rr.block<3, 3>(3 * k, 3 * k) = r;
    const Mat12 k = (1.0 + mat.rayleigh_stiffness / h) * rr *
                    tet_stiffness(rest, isotropic_elasticity(mat.young_modulus,
                                                             mat.poisson_ratio)) *
                    rr.transpose();
    Vec12 pe;
    for (int a = 0; a < 4; ++a) pe.segment<3>(3 * a) = full.segment<3>(3 * t[a]);
    const Vec12 qe = k * pe;
    for (int a = 0; a < 4; ++a) out.segment<3>(3 * t[a]) += qe.segment<3>(3 * a);
    for (int a = 0; a < 4; ++a) {
      alpha_mass[t[a]] += mat.rayleigh_mass * 0.25 * mat.density * rest.volume;
    }
  }
  const Eigen::VectorXd& mass = solver.lumped_mass();
  Eigen::VectorXd res(nf);
  for (int i = 0; i < n; ++i) {
    const double mi = mass[i] / (h * h) + alpha_mass[i] / h;
    for (int c = 0; c < 3; ++c) {
      const int j = 3 * i + c;
      if (dof[j] >= 0) res[dof[j]] = out[j] + mi * full[j];
    }
  }
  return res;
}

TEST(TissueSolverFastPath, MatrixFreeProductEqualsTheAssembledOneAndTheReference) {
  const Model m = two_layer_block();
  TissueSolver solver(m, {});
  State s = make_rest_state(m, Pose::Identity());
  s.x = deformed(m, 0.02);
  std::srand(11);
  const Eigen::VectorXd p = Eigen::VectorXd::Random(solver.free_dofs());
  const double h = 0.01;
  const Eigen::VectorXd mf = solver.system_product(s, h, p, true);
  const Eigen::VectorXd as = solver.system_product(s, h, p, false);
  const Eigen::VectorXd ref = reference_product(m, solver, s.x, h, p);
  EXPECT_LT((mf - as).norm(), 1e-12 * as.norm());
  EXPECT_LT((mf - ref).norm(), 1e-12 * ref.norm());
  EXPECT_LT((as - ref).norm(), 1e-12 * ref.norm());
}

TEST(TissueSolverFastPath, StressOfThePassMatchesElementStress) {
  const Model m = two_layer_block();
  TissueSolver solver(m, {});
  State s = make_rest_state(m, Pose::Identity());
  s.x = deformed(m, 0.01);
  solver.compute_stress(s);
  double scale = 0.0;
  for (int e = 0; e < s.tet_von_mises.size(); ++e) scale = std::max(scale, s.tet_von_mises[e]);
  ASSERT_GT(scale, 0.0);
  for (int e = 0; e < s.tet_von_mises.size(); ++e) {
    EXPECT_NEAR(s.tet_von_mises[e], von_mises(solver.element_stress(s, e)), 1e-9 * scale) << e;
  }
}

// whatever changes the positions, the solver answers for the positions it is given
TEST(TissueSolverFastPath, ThePassFollowsEveryChangeOfPositions) {
  const Model m = two_layer_block();
  TissueSolverSettings direct;
  direct.refactor = RefactorPolicy::EveryStep;  // direct solves: comparable to 1e-12
  TissueSolver used(m, direct);
  State s = make_rest_state(m, Pose::Identity());
  s.x = deformed(m, 0.01);
  used.compute_stress(s);  // the pass is now at s.x
  // change one coordinate in place (no call in between), as a caller or a rollback may
  State s2 = s;
  s2.x(0, static_cast<int>(m.mesh.nodes.cols()) - 1) += 1e-4;
  used.compute_stress(s2);
  TissueSolver fresh(m, direct);
  State f2 = s2;
  fresh.compute_stress(f2);
  EXPECT_LT((s2.tet_von_mises - f2.tet_von_mises).norm(), 1e-9 * f2.tet_von_mises.norm());
  // the step from s (the pass is at s2 now) and from s2 match fresh solvers
  TissueSolver fresh1(m, direct);
  State a = s, b = s;
  ASSERT_TRUE(used.dynamic_step(a, 0.01).ok);
  ASSERT_TRUE(fresh1.dynamic_step(b, 0.01).ok);
  EXPECT_LT((a.x - b.x).cwiseAbs().maxCoeff(), 1e-9 * (b.x - s.x).cwiseAbs().maxCoeff());
  // an inverted element appears in place: found, and the stress is not the cached one
  State inv = a;
  const auto& t = m.mesh.tets[3];
  inv.x.col(t[0]) = inv.x.col(t[1]) + 2.0 * (inv.x.col(t[2]) - inv.x.col(t[0])) +
                    (inv.x.col(t[3]) - inv.x.col(t[1]));
  TissueSolver fresh2(m, direct);
  EXPECT_EQ(used.find_bad_element(inv), fresh2.find_bad_element(inv));
  EXPECT_GE(used.find_bad_element(inv), 0);
  EXPECT_EQ(used.find_bad_element(a), -1);
}

TEST(TissueSolverFastPath, RollbackAndResetRotationsGiveTheSameStep) {
  const Model m = two_layer_block();
  TissueSolverSettings direct;
  direct.refactor = RefactorPolicy::EveryStep;
  TissueSolver solver(m, direct);
  State s = make_rest_state(m, Pose::Identity());
  s.x = deformed(m, 0.01);
  const State backup = s;
  ASSERT_TRUE(solver.dynamic_step(s, 0.01).ok);
  solver.compute_stress(s);
  const State first = s;
  s = backup;  // roll back as the Simulation does
  solver.reset_rotations(s);
  ASSERT_TRUE(solver.dynamic_step(s, 0.01).ok);
  EXPECT_LT((s.x - first.x).cwiseAbs().maxCoeff(),
            1e-9 * (first.x - backup.x).cwiseAbs().maxCoeff());
}

TEST(TissueSolverFastPath, AsyncPolicyAtRestNeitherIteratesNorFactorisesOnTheStep) {
  ModelParams p;
  p.phantom.size = {0.03, 0.03, 0.02};
  p.phantom.layer_thickness = {0.02};
  p.phantom.element_size = p.phantom.refined_size = p.phantom.depth_size = 0.004;
  p.phantom.refine_radius = 0.0;
  p.layers[0].rayleigh_mass = 1.0;
  p.layers[0].rayleigh_stiffness = 0.01;
  p.solver.tissue.refactor = RefactorPolicy::Async;
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model);
  Simulation sim(std::move(*b.model), Pose::Identity());  // static equilibrium first
  int factorised = 0, cg = 0;
  for (int k = 0; k < 30; ++k) {
    sim.step(StepInputs{Pose::Identity()});
    ASSERT_FALSE(sim.paused()) << sim.last_report().problem;
    factorised += sim.last_report().factorised ? 1 : 0;
    cg += sim.last_report().cg_iterations;
  }
  // the dynamic matrix was factorised at load time; at rest its direct answer is good enough
  EXPECT_EQ(factorised, 0);
  EXPECT_EQ(cg, 0);
}

// The asynchronous policy's answers (extrapolated guesses, the rotation-corrected and
// single-precision stale factor, matrix-free products) follow the direct solves of every step
// while an indenter moves the tissue
TEST(TissueSolverFastPath, AsyncFollowsTheDirectSolvesUnderAMovingIndenter) {
  auto run = [](RefactorPolicy pol, double tolerance, int* cg) {
    ModelParams p = indented_block(Eigen::Vector3d(0.032, 0.032, 0.024), 0.0061,
                                   Eigen::Vector3d(0.0, 0.0, -0.004), 1.0);
    p.solver.tissue.cg_tolerance = tolerance;
    p.solver.tissue.refactor = pol;
    ModelBuild b = build_model(p);
    EXPECT_TRUE(b.model) << (b.errors.empty() ? "" : b.errors[0]);
    Simulation sim(std::move(*b.model), Pose::Identity());
    *cg = 0;
    for (int k = 0; k < 60; ++k) {
      sim.step(StepInputs{Pose::Identity()});
      EXPECT_FALSE(sim.paused()) << sim.last_report().problem;
      // every answer meets the PCG tolerance, also the steps that take the history guess
      // (the combination of the last solutions) without any iteration
      if (pol == RefactorPolicy::Async) {
        const StepReport& r = sim.last_report();
        EXPECT_LE(r.residual, p.solver.tissue.cg_tolerance) << "step " << k;
        // the count of factor solves: one per PCG iteration (its preconditioning; the last
        // iteration stops before preconditioning again), plus the stale factor's direct answer
        // when the PCG did not start from the history guess; the PCG only iterates from a
        // start that missed the tolerance
        if (!r.factorised) {
          EXPECT_EQ(r.tissue_solves, r.cg_iterations + (r.from_guess ? 0 : 1)) << "step " << k;
          if (r.cg_iterations > 0) {
            EXPECT_GT(r.guess_residual, p.solver.tissue.cg_tolerance) << "step " << k;
          }
        }
      }
      *cg += sim.last_report().cg_iterations;
    }
    return Eigen::Matrix3Xd(sim.state().x - sim.model().mesh.nodes);
  };
  // at a tight tolerance the fast path is the direct solve to rounding; at the default (1e-4,
  // the real-time setting) it stays within a few 1e-6 of the displacement after 60 steps
  int cg_direct = 0, cg_async = 0, cg_default = 0;
  const Eigen::Matrix3Xd direct = run(RefactorPolicy::EveryStep, 1e-8, &cg_direct);
  const Eigen::Matrix3Xd async = run(RefactorPolicy::Async, 1e-8, &cg_async);
  const Eigen::Matrix3Xd loose =
      run(RefactorPolicy::Async, TissueSolverSettings{}.cg_tolerance, &cg_default);
  const double scale = direct.cwiseAbs().maxCoeff();
  ASSERT_GT(scale, 1e-4);
  EXPECT_LT((async - direct).cwiseAbs().maxCoeff(), 1e-6 * scale);
  EXPECT_LT((loose - direct).cwiseAbs().maxCoeff(), 2e-5 * scale);
  EXPECT_EQ(cg_direct, 0);
  EXPECT_GT(cg_async, 0);  // it did iterate: the factor was stale
  EXPECT_LT(cg_default, cg_async);
}

// Constraint compliance columns (issue 4, CC stage): factor_solve_columns solves A_F X = B for
// all of B's columns at once, the forward solve restricted to the elimination-tree reach of B's
// non-zero rows. Checked against the system's own product: at the equilibrium the factor was
// made at, A X must give back B (to the single-precision copy's ~1e-7), for a point load on a
// few nodes, a load on one node, and a dense column (whose reach is the whole tree).
TEST(TissueSolverFastPath, CompliancePointColumnsSolveTheFactorisedSystem) {
  const Model m = two_layer_block();
  TissueSolver solver(m, {});  // async: the dynamic matrix is factorised at the equilibrium
  State s = make_rest_state(m, Pose::Identity());
  ASSERT_TRUE(solver.static_solve(s).ok);
  const int nf = solver.free_dofs();
  // a load spread over three free nodes (x, y, z columns), a single node's z load, and a
  // dense column
  std::vector<int> nodes;
  for (int i = 0; i < static_cast<int>(m.mesh.nodes.cols()) && nodes.size() < 3; i += 7) {
    if (solver.node_dof(i) >= 0) nodes.push_back(i);
  }
  ASSERT_EQ(nodes.size(), 3u);
  const double w[3] = {0.5, 0.3, 0.2};
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(nf, 5);
  for (int k = 0; k < 3; ++k) {
    for (int c = 0; c < 3; ++c) b(solver.node_dof(nodes[k]) + c, c) = w[k];
  }
  b(solver.node_dof(nodes[1]) + 2, 3) = 1.0;
  std::srand(5);
  b.col(4) = Eigen::VectorXd::Random(nf);
  Eigen::MatrixXd x = b;
  ASSERT_TRUE(solver.factor_solve_columns(x));
  const double h = m.solver.time_step;
  for (int c = 0; c < b.cols(); ++c) {
    const Eigen::VectorXd ax = solver.system_product(s, h, x.col(c), false);
    EXPECT_LT((ax - b.col(c)).norm(), 1e-5 * b.col(c).norm()) << "column " << c;
    EXPECT_GT(x.col(c).norm(), 0.0);
  }
  // the same columns one by one give the same answer (the blocked solve mixes nothing)
  for (int c = 0; c < b.cols(); ++c) {
    Eigen::MatrixXd one = b.col(c);
    ASSERT_TRUE(solver.factor_solve_columns(one));
    EXPECT_LT((one.col(0) - x.col(c)).norm(), 1e-12 * x.col(c).norm()) << "column " << c;
  }
}

// find_inverted_element is find_bad_element's check without the element pass: the same first
// element (or -1) for sane, inverted and non-finite positions, and the pass's answer when the
// pass is of these positions
TEST(TissueSolverFastPath, TheInversionCheckWithoutThePassFindsTheSameElement) {
  const Model m = two_layer_block();
  TissueSolver a(m, {}), b(m, {});
  State s = make_rest_state(m, Pose::Identity());
  s.x = deformed(m, 0.02);
  EXPECT_EQ(b.find_inverted_element(s), -1);
  EXPECT_EQ(a.find_bad_element(s), -1);
  // push a node through the opposite face of one of its elements: that element inverts (and
  // maybe others; the first is the same)
  const auto& tet = m.mesh.tets[37];
  const Eigen::Vector3d face = (s.x.col(tet[1]) + s.x.col(tet[2]) + s.x.col(tet[3])) / 3.0;
  s.x.col(tet[0]) = face + 1.5 * (face - s.x.col(tet[0]));
  const int first = a.find_bad_element(s);
  ASSERT_GE(first, 0);
  EXPECT_LE(first, 37);
  EXPECT_EQ(b.find_inverted_element(s), first);
  EXPECT_EQ(a.find_inverted_element(s), first);  // from a's pass at these positions
  s.x = deformed(m, 0.02);
  s.x(1, m.mesh.tets[5][2]) = std::numeric_limits<double>::quiet_NaN();
  const int nan_first = a.find_bad_element(s);
  ASSERT_GE(nan_first, 0);
  EXPECT_LE(nan_first, 5);
  EXPECT_EQ(b.find_inverted_element(s), nan_first);
}

// The step's second core (sim/fork_join.h, TissueSolverSettings::threads): the single-precision
// triangular solves split over two parts of the elimination tree, the element pass, the
// matrix-free products and the rotation correction in halves. One core and two give the same
// answers: bitwise for the element pass (each element and node is computed on its own, in the
// same order), to rounding for the solves and products (the halves' sums are added at the
// end), and so the same steps to well within the PCG's tolerance.
TEST(TissueSolverFastPath, TwoCoresGiveTheAnswersOfOne) {
  auto params = [](int threads) {
    ModelParams p = indented_block(Eigen::Vector3d(0.044, 0.044, 0.032), 0.0081,
                                   Eigen::Vector3d(0.001, 0.0, -0.005), 0.5);
    p.solver.tissue.refactor = RefactorPolicy::EveryN;  // no worker: the same factors in both
    p.solver.tissue.refactor_interval = 8;
    p.solver.tissue.threads = threads;
    return p;
  };
  ModelBuild b1 = build_model(params(1)), b2 = build_model(params(2));
  ASSERT_TRUE(b1.model && b2.model);
  const Model& m = *b1.model;
  TissueSolver one(m, b1.model->solver.tissue), two(m, b2.model->solver.tissue);

  // the element pass: bitwise
  State s1 = make_rest_state(m, Pose::Identity());
  s1.x = deformed(m, 0.02);
  State s2 = s1;
  one.compute_stress(s1);
  two.compute_stress(s2);
  ASSERT_EQ(s1.tet_von_mises.size(), m.mesh.tets.size());
  for (size_t e = 0; e < m.mesh.tets.size(); ++e) {
    ASSERT_EQ(s1.tet_von_mises[e], s2.tet_von_mises[e]) << "element " << e;
  }
  // the matrix-free product: to rounding
  const double h = m.solver.time_step;
  std::srand(11);
  const Eigen::VectorXd v = Eigen::VectorXd::Random(one.free_dofs());
  const Eigen::VectorXd p1 = one.system_product(s1, h, v, true);
  const Eigen::VectorXd p2 = two.system_product(s2, h, v, true);
  EXPECT_LT((p1 - p2).norm(), 1e-13 * p1.norm());

  // the solves with the factor made at the equilibrium: to rounding
  State r1 = make_rest_state(m, Pose::Identity()), r2 = r1;
  ASSERT_TRUE(one.static_solve(r1).ok);
  ASSERT_TRUE(two.static_solve(r2).ok);
  EXPECT_EQ(one.solve_parts(), 1);
  ASSERT_EQ(two.solve_parts(), 2) << "the test mesh's elimination tree should split";
  const int nf = one.free_dofs();
  Eigen::MatrixXd bx = Eigen::MatrixXd::Zero(nf, 4);
  for (int k = 0, found = 0; k < m.mesh.nodes.cols() && found < 3; k += 5) {
    const int d = one.node_dof(k);
    if (d < 0) continue;
    for (int c = 0; c < 3; ++c) bx(d + c, c) = 1.0 / (1 + found);
    ++found;
  }
  bx.col(3) = Eigen::VectorXd::Random(nf);
  Eigen::MatrixXd x1 = bx, x2 = bx;
  ASSERT_TRUE(one.factor_solve_columns(x1));
  ASSERT_TRUE(two.factor_solve_columns(x2));
  for (int c = 0; c < bx.cols(); ++c) {
    EXPECT_LT((x1.col(c) - x2.col(c)).norm(), 1e-12 * x1.col(c).norm()) << "column " << c;
    // and it is the factorised system's answer (to the single precision copy's ~1e-7)
    const Eigen::VectorXd ax = two.system_product(r2, h, x2.col(c), false);
    EXPECT_LT((ax - bx.col(c)).norm(), 1e-5 * bx.col(c).norm()) << "column " << c;
  }

  // 40 steps of the moving indenter: the same iterations and positions
  Simulation sim1(std::move(*b1.model), Pose::Identity());
  Simulation sim2(std::move(*b2.model), Pose::Identity());
  int cg = 0;
  for (int k = 0; k < 40; ++k) {
    sim1.step(StepInputs{Pose::Identity()});
    sim2.step(StepInputs{Pose::Identity()});
    ASSERT_FALSE(sim1.paused() || sim2.paused()) << "step " << k;
    EXPECT_EQ(sim1.last_report().cg_iterations, sim2.last_report().cg_iterations) << "step " << k;
    cg += sim2.last_report().cg_iterations;
  }
  EXPECT_GT(cg, 0);  // the stale factors' PCG, i.e. the split solves, did run
  const Eigen::Matrix3Xd u1 = sim1.state().x - sim1.model().mesh.nodes;
  const Eigen::Matrix3Xd u2 = sim2.state().x - sim2.model().mesh.nodes;
  const double scale = u1.cwiseAbs().maxCoeff();
  ASSERT_GT(scale, 1e-3);
  // Rounding-level differences do not stay at rounding: the history guess's least squares
  // (cg 0 steps) amplifies them to ~1e-7 of the displacement (measured: 4.5e-10 m of 4 mm after
  // 40 steps), still far below the answers' own error at the PCG tolerance (the loose/direct
  // comparison above: 2e-5).
  EXPECT_LT((u1 - u2).cwiseAbs().maxCoeff(), 1e-6 * scale);
}

}  // namespace
}  // namespace acus::sim

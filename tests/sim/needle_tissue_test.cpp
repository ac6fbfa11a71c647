// Needle–tissue interaction (issue 4): force phases, punctures per layer, friction, retraction,
// compliance against brute force, haptic re-solve, bad input.
#include "sim/needle_tissue.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>

#include <Eigen/Cholesky>

#include "sim/simulation.h"
#include "sim/tissue_solver.h"

namespace acus::sim {
namespace {

// a small block: 30 x 30 x 30 mm, refined 1.5 mm near the axis
ModelParams block_params(std::vector<Material> layers, std::vector<double> thickness) {
  ModelParams p;
  p.phantom.size = {0.03, 0.03, 0.0};
  for (double t : thickness) p.phantom.size.z() += t;
  p.phantom.layer_thickness = thickness;
  p.phantom.element_size = 0.006;
  p.phantom.refined_size = 0.0015;
  p.phantom.refine_radius = 0.003;
  p.phantom.depth_size = 0.002;
  p.layers = std::move(layers);
  p.solver.time_step = 0.01;
  p.solver.gravity.setZero();
  p.solver.start_at_equilibrium = false;
  p.needle.length = 0.1;
  p.needle.beams = 10;
  p.interaction.constraint_distance = 0.003;
  if (const char* r = std::getenv("ACUS_LOAD_RADIUS")) p.interaction.load_radius = std::atof(r);
  return p;
}

Material gel(const char* name, double e, double puncture, double cut, double friction_n_per_m) {
  Material m;
  m.name = name;
  m.young_modulus = e;
  m.poisson_ratio = 0.45;
  m.density = 1000.0;
  m.puncture_force = puncture;
  m.cutting_force = cut;
  m.friction = friction_n_per_m;
  return m;
}

// base pose of a vertical insertion whose tip is at depth d (negative: above the surface)
Pose base_at_tip_depth(const Model& m, double d) {
  const Eigen::Vector3d tip(0.0002, 0.0001, m.box_max.z() - d);
  return pose_from_z_axis(tip - Eigen::Vector3d(0, 0, -1) * m.needle.length,
                          Eigen::Vector3d(0, 0, -1));
}

struct Sample {
  double t, depth, fz;
  TipPhase phase;
  int sliding;
};

std::vector<Sample> insert(Simulation& sim, double from, double to, double speed,
                           bool verbose = false) {
  std::vector<Sample> out;
  const double h = sim.model().solver.time_step;
  const int n = static_cast<int>(std::ceil(std::abs(to - from) / (speed * h)));
  for (int k = 1; k <= n; ++k) {
    const double d = from + (to - from) * k / n;
    sim.step({base_at_tip_depth(sim.model(), d)});
    if (sim.paused()) {
      ADD_FAILURE() << sim.last_report().problem;
      break;
    }
    const State& s = sim.state();
    out.push_back({s.time, d, s.interaction.base_force.z(), s.interaction.phase,
                   static_cast<int>(s.interaction.sliding.size())});
    if (verbose) {
      const Eigen::Vector3d tip = s.needle.x.col(s.needle.x.cols() - 1);
      std::printf("t %.2f d %.2f mm phase %d fz %.4f N sliding %zu rows %d it %d res %.2e tip "
                  "[%.3f %.3f %.3f] mm cg %d fac %d\n",
                  s.time, d * 1e3, static_cast<int>(s.interaction.phase),
                  s.interaction.base_force.z(), s.interaction.sliding.size(),
                  sim.last_report().constraint_rows, sim.last_report().constraint_iterations,
                  sim.last_report().constraint_residual, tip.x() * 1e3, tip.y() * 1e3,
                  tip.z() * 1e3, sim.last_report().cg_iterations, sim.last_report().factorised);
    }
  }
  return out;
}

bool verbose() { return std::getenv("ACUS_VERBOSE") != nullptr; }

const SimEvent* find_event(const State& s, const std::string& kind, int layer) {
  for (const SimEvent& e : s.interaction.events) {
    if (e.kind == kind && e.layer == layer) return &e;
  }
  return nullptr;
}

// seed 002's phases in one layer: the force rises while the surface deforms, drops at the
// puncture, then grows with the inserted length by the friction law
TEST(NeedleTissue, OneLayerShowsTheForcePhasesOfAnInsertion) {
  const double cut = 0.3, puncture = 0.6, friction = 20.0;  // N, N, N/m
  ModelBuild b = build_model(block_params({gel("gel", 25e3, puncture, cut, friction)}, {0.03}));
  ASSERT_TRUE(b.model) << b.errors.front();
  const double cd = b.model->interaction.constraint_distance;
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b.model, -0.002));
  const std::vector<Sample> run = insert(sim, -0.002, 0.018, 0.005, verbose());
  const SimEvent* pe = find_event(sim.state(), "puncture", 0);
  ASSERT_NE(pe, nullptr);
  ASSERT_NE(find_event(sim.state(), "contact", 0), nullptr);
  size_t k_p = 0;  // last sample before the puncture
  while (k_p + 1 < run.size() && run[k_p + 1].t < pe->t_s - 1e-9) ++k_p;
  // 1: contact: the force rises (monotonically, to within noise) up to the puncture force
  size_t k_c = 0;
  while (k_c < run.size() && run[k_c].phase != TipPhase::Contact) ++k_c;
  ASSERT_LT(k_c + 10, k_p) << "a deformation phase before the puncture";
  for (size_t k = k_c + 1; k <= k_p; ++k) EXPECT_GE(run[k].fz, run[k - 1].fz - 2e-3) << k;
  EXPECT_NEAR(run[k_p].fz, puncture, 0.05 * puncture);
  EXPECT_GT(pe->depth_m, 0.0005) << "the surface was pushed in before it gave way";
  // 2: the drop at the puncture
  EXPECT_LT(run[k_p + 2].fz, 0.6 * run[k_p].fz);
  // 3: cutting and friction: once every sliding point slips, the axial force is the cutting
  // force plus the friction limit of each sliding point (the law's closed form)
  int checked = 0;
  for (size_t k = k_p + 60; k < run.size(); ++k) {
    const double expected = cut + run[k].sliding * friction * cd;
    if (std::abs(run[k].fz - expected) < 0.02) ++checked;
  }
  EXPECT_GT(checked, 0.8 * (run.size() - k_p - 60));
  EXPECT_GT(run.back().fz, run[k_p + 60].fz + 0.5 * friction * cd) << "friction grows";
  EXPECT_GE(run.back().sliding, 4);
}

// seed 002's multi-layer phantom: one puncture per layer, in order, at its depth
TEST(NeedleTissue, LayersArePuncturedOneAfterAnotherAtTheirDepths) {
  std::vector<Material> layers = {gel("skin", 200e3, 1.5, 0.6, 50.0), gel("fat", 10e3, 0.3, 0.15, 10.0),
                                  gel("muscle", 50e3, 0.8, 0.4, 30.0), gel("liver", 15e3, 0.5, 0.25, 20.0)};
  const std::vector<double> th = {0.002, 0.008, 0.008, 0.012};
  ModelParams p = block_params(layers, th);
  p.interaction.constraint_distance = 0.005;
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model) << b.errors.front();
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b.model, -0.002));
  insert(sim, -0.002, 0.026, 0.01, verbose());
  double top = 0.0;
  double last_t = -1.0;
  for (int l = 0; l < 4; ++l) {
    int count = 0;
    const SimEvent* pe = nullptr;
    for (const SimEvent& e : sim.state().interaction.events) {
      if (e.kind == "puncture" && e.layer == l) {
        ++count;
        pe = &e;
      }
    }
    ASSERT_EQ(count, 1) << layers[l].name;
    EXPECT_EQ(pe->layer_name, layers[l].name);
    EXPECT_GT(pe->t_s, last_t) << "in order";
    last_t = pe->t_s;
    // where in the layer it broke: the tissue point's rest depth, at the layer's top to within
    // one constraint distance; the tip itself is deeper by what the tissue gave way before
    EXPECT_GE(pe->material_depth_m, top - 2e-4) << layers[l].name;
    EXPECT_LE(pe->material_depth_m, top + p.interaction.constraint_distance) << layers[l].name;
    EXPECT_GE(pe->depth_m, pe->material_depth_m - 1e-3) << layers[l].name;
    if (verbose()) {
      std::printf("%s: puncture with the tip at %.2f mm, tissue point from %.2f mm (top %.2f mm)%s\n",
                  pe->layer_name.c_str(), pe->depth_m * 1e3, pe->material_depth_m * 1e3, top * 1e3,
                  pe->rupture ? " (rupture)" : "");
    }
    top += th[l];
  }
}

// retraction releases the sliding points ahead of the tip, and friction now pulls the needle in
TEST(NeedleTissue, RetractionReleasesSlidingPointsAndReversesTheFriction) {
  ModelBuild b = build_model(block_params({gel("gel", 25e3, 0.6, 0.3, 20.0)}, {0.03}));
  ASSERT_TRUE(b.model) << b.errors.front();
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b.model, -0.002));
  insert(sim, -0.002, 0.016, 0.005);
  const size_t n_in = sim.state().interaction.sliding.size();
  ASSERT_GE(n_in, 3u);
  const std::vector<Sample> back = insert(sim, 0.016, 0.007, 0.005, verbose());
  const State& s = sim.state();
  EXPECT_LT(s.interaction.sliding.size(), n_in);
  for (const SlidingPoint& sp : s.interaction.sliding) EXPECT_LE(sp.s, s.needle.x.cols() ? sim.model().needle.length : 0.0);
  // after the first millimetre of retraction the tissue pulls the needle down (in)
  int pulling = 0;
  for (size_t k = 20; k < back.size(); ++k) pulling += back[k].fz < 0.0;
  EXPECT_GT(pulling, 0.9 * (back.size() - 20));
  EXPECT_EQ(s.interaction.phase, TipPhase::Inside);
}

// a tip that leaves the tissue through its far side: the shaft is still held by its sliding
// points, so the needle goes on straight through (no cutting force any more: friction only)
TEST(NeedleTissue, ATipThatLeavesThroughTheFarSideKeepsTheShaftHeld) {
  const double cut = 0.3, friction = 20.0;  // N, N/m
  ModelBuild b = build_model(block_params({gel("gel", 25e3, 0.6, cut, friction)}, {0.02}));
  ASSERT_TRUE(b.model) << b.errors.front();
  const double cd = b.model->interaction.constraint_distance;
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b.model, -0.002));
  const std::vector<Sample> run = insert(sim, -0.002, 0.03, 0.01, verbose());
  ASSERT_FALSE(sim.paused()) << sim.last_report().problem;
  const State& s = sim.state();
  const SimEvent* exit = find_event(s, "layer_exit", 0);
  ASSERT_NE(exit, nullptr);
  // it left at the far side, 20 mm down (the tip's depth below the top surface at rest)
  EXPECT_NEAR(exit->depth_m, 0.02, cd);
  EXPECT_EQ(s.interaction.phase, TipPhase::Outside);
  ASSERT_GE(s.interaction.sliding.size(), 4u);
  // the tip went on near the insertion line, 10 mm below the block (its bevel bends the path
  // by 1.3 mm on the way; a diverged needle is metres off)
  const Eigen::Vector3d tip = s.needle.x.col(s.needle.x.cols() - 1);
  EXPECT_LT(tip.head<2>().norm(), 2e-3);
  EXPECT_NEAR(sim.model().box_max.z() - tip.z(), 0.03, 5e-4);
  // the axial force: the friction limit of each sliding point, the cutting force gone (the
  // closed form of the laws, as in the one-layer test)
  const Sample& last = run.back();
  EXPECT_NEAR(last.fz, last.sliding * friction * cd, 0.02);
  size_t k_exit = 0;
  while (k_exit + 1 < run.size() && run[k_exit + 1].t < exit->t_s - 1e-9) ++k_exit;
  EXPECT_GT(run[k_exit].fz, last.fz + 0.5 * cut) << "the cutting force stops at the exit";
}

// the constrained state satisfies its constraints: every sliding point's tissue point is on the
// needle's centreline after the correction (the geometry recomputed, not the linear model)
TEST(NeedleTissue, SlidingPointsStayOnTheShaft) {
  ModelBuild b = build_model(block_params({gel("gel", 25e3, 0.6, 0.3, 20.0)}, {0.03}));
  ASSERT_TRUE(b.model) << b.errors.front();
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b.model, -0.002));
  // an oblique path: the base also moves sideways, so the rows carry lateral load
  const double h = sim.model().solver.time_step;
  for (int k = 1; k <= 400; ++k) {
    const double d = -0.002 + 0.00005 * k;
    Pose base = base_at_tip_depth(sim.model(), d);
    base.translation().x() += 0.00001 * std::max(0, k - 150);
    sim.step({base});
    ASSERT_FALSE(sim.paused()) << sim.last_report().problem;
  }
  (void)h;
  const State& s = sim.state();
  const NeedleTissue& nt = *sim.interaction();
  ASSERT_GE(s.interaction.sliding.size(), 3u);
  double lateral_force = 0.0;
  for (const SlidingPoint& sp : s.interaction.sliding) {
    const Eigen::Vector3d pt = tissue_point_position(s.x, sp.point);
    const BeamPoint bp = nt.beam().point_at(s.needle, sp.s);
    const Eigen::Vector3d gap = pt - bp.position;
    const Eigen::Vector3d lateral = gap - bp.tangent * bp.tangent.dot(gap);
    EXPECT_LT(lateral.norm(), 5e-6) << "sliding point at s = " << sp.s;
    lateral_force += (sp.force - bp.tangent * bp.tangent.dot(sp.force)).norm();
  }
  EXPECT_GT(lateral_force, 1e-3) << "the test loads the rows laterally";
  // W is symmetric and positive definite
  const Eigen::MatrixXd& W = nt.compliance_matrix();
  ASSERT_GT(W.rows(), 0);
  EXPECT_LT((W - W.transpose()).norm(), 1e-9 * W.norm());
  Eigen::LLT<Eigen::MatrixXd> llt(W);
  EXPECT_EQ(llt.info(), Eigen::Success);
}

// quasi-static equilibrium: the clamp's reaction, from the beam's internal forces, balances the
// interaction forces (base_force) and the needle's weight
TEST(NeedleTissue, BaseReactionBalancesTheInteractionForces) {
  ModelParams p = block_params({gel("gel", 25e3, 0.6, 0.3, 20.0)}, {0.03});
  p.solver.gravity = Eigen::Vector3d(0, 0, -9.81);
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model) << b.errors.front();
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b.model, -0.002));
  const double d_end = 0.012;
  insert(sim, -0.002, d_end, 0.005);
  for (int k = 0; k < 30; ++k) sim.step({base_at_tip_depth(sim.model(), d_end)});  // settle
  const State& s = sim.state();
  const TimoshenkoBeam& beam = sim.interaction()->beam();
  Eigen::VectorXd f_int;
  beam.internal_forces(s.needle, f_int);
  const double weight = beam.lumped_mass().sum() * 9.81;
  // the base node's internal force f_int,0 = −Σ_{i>0} f_ext,i; the clamp holds it
  const Eigen::Vector3d clamp = f_int.head<3>() - beam.gravity_loads(sim.model().solver.gravity).head<3>();
  const Eigen::Vector3d expected = -(s.interaction.base_force + Eigen::Vector3d(0, 0, -weight));
  EXPECT_LT((clamp - expected).norm(), 0.02 * s.interaction.base_force.norm())
      << "clamp " << clamp.transpose() << " expected " << expected.transpose();
  EXPECT_GT(s.interaction.base_force.z(), 0.3);
}

// the haptic-rate re-solve reproduces the step's force at the step's pose and a full solve at
// another pose
TEST(NeedleTissue, HapticResolveMatchesAFullSolve) {
  ModelBuild b = build_model(block_params({gel("gel", 25e3, 0.6, 0.3, 20.0)}, {0.03}));
  ASSERT_TRUE(b.model) << b.errors.front();
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b.model, -0.002));
  insert(sim, -0.002, 0.009, 0.01);
  const HapticProblem& hp = sim.interaction()->haptic_problem();
  ASSERT_GT(hp.rows_count(), 6);
  HapticForce hf;
  ASSERT_TRUE(hf.set(hp));
  const Vec6d w0 = hf.wrench(hp.base, 50);
  EXPECT_LT((w0.head<3>() - sim.state().interaction.base_force).norm(), 1e-3);
  // 0.2 mm further in and 0.1 mm sideways
  Pose moved = hp.base;
  moved.translation() += Eigen::Vector3d(0.0001, 0.0, -0.0002);
  const Vec6d w = hf.wrench(moved, 30);
  Vec6d twist = Vec6d::Zero();
  twist.head<3>() = moved.translation() - hp.base.translation();
  Eigen::VectorXd dfree = hp.delta_free + hp.G * twist;
  Eigen::VectorXd lambda = hp.lambda;
  PgsSettings st = hp.settings;
  st.max_iterations = 5000;
  st.tolerance = 1e-10;
  const ConstraintSolveReport r = solve_pgs(hp.W, dfree, hp.rows, st, lambda);
  ASSERT_TRUE(r.ok);
  Eigen::Vector3d f = Eigen::Vector3d::Zero();
  for (int i = 0; i < hp.rows_count(); ++i) f += hp.direction.col(i) * lambda[i];
  EXPECT_LT((w.head<3>() - f).norm(), 0.02 * f.norm()) << w.head<3>().transpose() << " vs "
                                                        << f.transpose();
  EXPECT_GT((w.head<3>() - w0.head<3>()).norm(), 1e-3) << "the pose change changes the force";
  // a NaN pose gives no force rather than garbage
  Pose bad = hp.base;
  bad.translation().x() = std::nan("");
  EXPECT_TRUE(hf.wrench(bad).isZero());
}

TEST(NeedleTissue, ANonFiniteBasePoseIsIgnoredAndReported) {
  ModelBuild b = build_model(block_params({gel("gel", 25e3, 0.6, 0.3, 20.0)}, {0.03}));
  ASSERT_TRUE(b.model) << b.errors.front();
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b.model, -0.002));
  insert(sim, -0.002, 0.004, 0.005);
  const Eigen::Matrix3Xd before = sim.state().needle.x;
  Pose bad = base_at_tip_depth(sim.model(), 0.005);
  bad.translation().y() = std::numeric_limits<double>::infinity();
  sim.step({bad});
  EXPECT_FALSE(sim.paused());
  EXPECT_NE(sim.last_report().problem.find("not finite"), std::string::npos)
      << sim.last_report().problem;
  EXPECT_TRUE(sim.state().needle.x.allFinite());
  EXPECT_LT((sim.state().needle.x - before).cwiseAbs().maxCoeff(), 1e-3);
}

TEST(NeedleTissue, BadNeedleSettingsAreRefused) {
  auto error_of = [](auto change) {
    ModelParams p = block_params({gel("gel", 25e3, 0.6, 0.3, 20.0)}, {0.03});
    change(p);
    ModelBuild b = build_model(p);
    return b.errors.empty() ? std::string() : b.errors.front();
  };
  EXPECT_NE(error_of([](ModelParams& p) { p.needle.beams = 1; }).find("beams"), std::string::npos);
  EXPECT_NE(error_of([](ModelParams& p) { p.interaction.constraint_distance = 0.0; })
                .find("constraint distance"),
            std::string::npos);
  EXPECT_NE(error_of([](ModelParams& p) { p.interaction.constraint_distance = 0.2; })
                .find("shorter than the needle"),
            std::string::npos);
  EXPECT_NE(error_of([](ModelParams& p) { p.needle.bevel_angle = 0.0; }).find("bevel"),
            std::string::npos);
  EXPECT_NE(error_of([](ModelParams& p) { p.needle.bevel_angle = 1.6; }).find("bevel"),
            std::string::npos);
  EXPECT_EQ(error_of([](ModelParams&) {}), "");
}

}  // namespace
}  // namespace acus::sim

namespace acus::sim {
namespace {

// a rigid layer (bone) is an obstacle: the tip stops on it and the robot feels it
TEST(NeedleTissue, ARigidObstacleIsNeverPenetrated) {
  Material bone = gel("bone", 10e9, 1e3, 1e3, 0.0);
  bone.rigid = true;
  ModelParams p = block_params({gel("gel", 25e3, 0.6, 0.3, 20.0), bone, gel("below", 25e3, 0.6, 0.3, 20.0)},
                               {0.012, 0.004, 0.008});
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model) << b.errors.front();
  const double top = b.model->box_max.z();
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b.model, -0.002));
  double deepest = -1.0, max_force = 0.0;
  const double h = sim.model().solver.time_step;
  const double travel = 0.014 + 0.00002;  // 20 µm past the bone's surface
  const int n = static_cast<int>(travel / (0.005 * h));
  for (int k = 1; k <= n; ++k) {
    sim.step({base_at_tip_depth(sim.model(), -0.002 + travel * k / n)});
    ASSERT_FALSE(sim.paused()) << sim.last_report().problem;
    const State& s = sim.state();
    deepest = std::max(deepest, top - s.needle.x(2, s.needle.x.cols() - 1));
    max_force = std::max(max_force, s.interaction.base_force.z());
    if (verbose() && k % 10 == 0) {
      std::printf("d %.2f mm tip %.3f mm fz %.3f N phase %d rows %d layer %d\n",
                  (-0.002 + travel * k / n) * 1e3, (top - s.needle.x(2, s.needle.x.cols() - 1)) * 1e3,
                  s.interaction.base_force.z(), (int)s.interaction.phase,
                  sim.last_report().constraint_rows, s.interaction.anchor_layer);
    }
  }
  // on the surface to within the constraint regularisation's yield (ε λ: micrometres per
  // newton, see NeedleTissue::solve)
  EXPECT_LT(deepest, 0.012 + 2e-5) << "the tip stays on the bone's surface";
  EXPECT_GT(deepest, 0.0115) << "and reaches it";
  EXPECT_GT(max_force, 1.5) << "the robot pushes against bone (the steel shaft is stiff)";
  bool contact = false;
  for (const SimEvent& e : sim.state().interaction.events) contact |= e.kind == "obstacle_contact";
  EXPECT_TRUE(contact);
  if (verbose()) std::printf("deepest %.4f mm, max force %.2f N\n", deepest * 1e3, max_force);
}

// reset() restarts the solvers too (factor, PCG history, compliance cache keyed by tissue
// points): the same insertion after a reset repeats a fresh simulation's bit for bit (with a
// deterministic refactorisation policy)
TEST(NeedleTissue, ResetRepeatsAFreshSimulationExactly) {
  ModelParams p = block_params({gel("gel", 25e3, 0.6, 0.3, 20.0)}, {0.03});
  p.solver.tissue.refactor = RefactorPolicy::EveryN;
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model) << b.errors.front();
  ModelBuild b2 = build_model(p);
  ASSERT_TRUE(b2.model);
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b2.model, -0.002));
  insert(sim, -0.002, 0.009, 0.01);
  const Eigen::Matrix3Xd first_x = sim.state().x;
  const Eigen::Matrix3Xd first_needle = sim.state().needle.x;
  ASSERT_GE(sim.state().interaction.sliding.size(), 2u);
  sim.reset();
  EXPECT_EQ(sim.state().step, 0);
  EXPECT_TRUE(sim.state().interaction.sliding.empty());
  insert(sim, -0.002, 0.009, 0.01);
  EXPECT_EQ((sim.state().x - first_x).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((sim.state().needle.x - first_needle).cwiseAbs().maxCoeff(), 0.0);
  // and a fresh one agrees with both
  Simulation fresh(std::move(*b2.model), base_at_tip_depth(sim.model(), -0.002));
  insert(fresh, -0.002, 0.009, 0.01);
  EXPECT_EQ((fresh.state().x - first_x).cwiseAbs().maxCoeff(), 0.0);
}

// Issue 7 item 5 (seed 002's online parametrisation): a layer's interaction law changes between
// two steps. The next step's rows carry the new bounds (the tip's axial row [−F_cut, 0], each
// sliding point's [−F_f, F_f] with F_f = friction × constraint distance), and once the tissue
// has taken up the new load the base's axial reaction is the closed form of the row laws
// (sim/needle_tissue.h): cutting force + sliding points × friction × constraint distance, as in
// OneLayerShowsTheForcePhasesOfAnInsertion, with the new values.
TEST(NeedleTissue, ALayerInteractionChangeGivesTheNextStepsRowsAndTheReactionTheNewLaw) {
  const double cut = 0.3, puncture = 0.6, friction = 20.0;  // N, N, N/m
  ModelParams p = block_params({gel("gel", 25e3, puncture, cut, friction)}, {0.03});
  p.solver.tissue.refactor = RefactorPolicy::EveryN;
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model) << b.errors.front();
  const double cd = b.model->interaction.constraint_distance;
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b.model, -0.002));
  const double speed = 0.005;
  // the share of samples within 0.02 N of the closed form (the tolerance of the test above)
  auto closed_form_share = [&](const std::vector<Sample>& run, double c, double mu) {
    int ok = 0;
    for (const Sample& s : run) ok += std::abs(s.fz - (c + s.sliding * mu * cd)) < 0.02 ? 1 : 0;
    return static_cast<double>(ok) / static_cast<double>(run.size());
  };
  // the bounds of the last step's tip row and sliding rows
  auto bounds = [&](double& tip_lo, double& slide_hi) {
    const HapticProblem& hp = sim.interaction()->haptic_problem();
    tip_lo = slide_hi = std::nan("");
    for (int r = 0; r < hp.rows_count(); ++r) {
      if (hp.rows.kind[r] != RowKind::Bounded) continue;
      if (hp.rows.hi[r] == 0.0) tip_lo = hp.rows.lo[r];
      if (hp.rows.hi[r] > 0.0) slide_hi = hp.rows.hi[r];
    }
  };
  const std::vector<Sample> before = insert(sim, -0.002, 0.010, speed);
  ASSERT_TRUE(sim.state().interaction.punctured[0]);
  EXPECT_GT(closed_form_share({before.end() - 40, before.end()}, cut, friction), 0.8);

  const double new_cut = 0.45;
  std::string error;
  ASSERT_TRUE(sim.set_layer_interaction(0, {puncture, new_cut, friction}, &error)) << error;
  EXPECT_EQ(sim.model().layers[0].cutting_force, new_cut);  // the model follows
  EXPECT_EQ(sim.interaction()->layer_interaction(0).cutting_force, new_cut);
  const std::vector<Sample> after_cut = insert(sim, 0.010, 0.014, speed);
  double tip_lo = 0.0, slide_hi = 0.0;
  bounds(tip_lo, slide_hi);
  EXPECT_DOUBLE_EQ(tip_lo, -new_cut);
  EXPECT_DOUBLE_EQ(slide_hi, friction * cd);
  // the tissue ahead of the tip is loaded further until the tip cuts at the new bound
  EXPECT_GT(closed_form_share({after_cut.end() - 20, after_cut.end()}, new_cut, friction), 0.8);
  EXPECT_LT(closed_form_share({after_cut.end() - 20, after_cut.end()}, cut, friction), 0.2);

  const double new_friction = 2.0 * friction;
  ASSERT_TRUE(sim.set_layer_interaction(0, {puncture, new_cut, new_friction}, &error)) << error;
  const std::vector<Sample> after_fr = insert(sim, 0.014, 0.018, speed);
  bounds(tip_lo, slide_hi);
  EXPECT_DOUBLE_EQ(tip_lo, -new_cut);
  EXPECT_DOUBLE_EQ(slide_hi, new_friction * cd);  // the points made before the change too
  EXPECT_GE(after_fr.back().sliding, 4);
  EXPECT_GT(closed_form_share({after_fr.end() - 20, after_fr.end()}, new_cut, new_friction), 0.8);
}

TEST(NeedleTissue, ABadLayerInteractionIsRefusedWithAClearErrorAndChangesNothing) {
  Material bone = gel("bone", 1e9, 0.6, 0.3, 20.0);
  bone.rigid = true;
  ModelParams p = block_params({gel("gel", 25e3, 0.6, 0.3, 20.0), bone}, {0.02, 0.01});
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model) << b.errors.front();
  Simulation sim(std::move(*b.model), base_at_tip_depth(*b.model, -0.002));
  auto refused = [&](int k, LayerInteraction li) {
    std::string error;
    EXPECT_FALSE(sim.set_layer_interaction(k, li, &error));
    return error;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::string neg = refused(0, {-0.1, 0.3, 20.0});
  EXPECT_NE(neg.find("puncture_force"), std::string::npos) << neg;
  EXPECT_NE(neg.find("gel"), std::string::npos) << neg;
  EXPECT_NE(neg.find(">= 0"), std::string::npos) << neg;
  EXPECT_NE(refused(0, {0.6, nan, 20.0}).find("cutting_force"), std::string::npos);
  EXPECT_NE(refused(0, {0.6, 0.3, std::numeric_limits<double>::infinity()}).find("friction"),
            std::string::npos);
  EXPECT_NE(refused(2, {0.6, 0.3, 20.0}).find("out of range"), std::string::npos);
  EXPECT_NE(refused(-1, {0.6, 0.3, 20.0}).find("out of range"), std::string::npos);
  EXPECT_NE(refused(1, {0.6, 0.3, 20.0}).find("rigid"), std::string::npos);
  // nothing changed
  EXPECT_EQ(sim.model().layers[0].puncture_force, 0.6);
  EXPECT_EQ(sim.model().layers[0].cutting_force, 0.3);
  EXPECT_EQ(sim.model().layers[0].friction, 20.0);
  EXPECT_EQ(sim.interaction()->layer_interaction(0).puncture_force, 0.6);
  // a good one passes (zero is allowed: a layer that gives way at once)
  std::string error;
  EXPECT_TRUE(sim.set_layer_interaction(0, {0.0, 0.3, 20.0}, &error)) << error;
}

}  // namespace
}  // namespace acus::sim

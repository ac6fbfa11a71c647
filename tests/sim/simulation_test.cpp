#include "sim/simulation.h"

#include <gtest/gtest.h>

namespace acus::sim {
namespace {

ModelParams small_params() {
  ModelParams p;
  p.phantom.size = {0.03, 0.03, 0.02};
  p.phantom.layer_thickness = {0.008, 0.012};
  p.phantom.element_size = 0.006;
  p.phantom.refined_size = 0.003;
  p.phantom.refine_radius = 0.003;
  p.phantom.depth_size = 0.004;
  Material top, bottom;
  top.name = "top";
  bottom.name = "bottom";
  p.layers = {top, bottom};
  p.needle.length = 0.1;
  p.needle.beams = 10;
  return p;
}

TEST(BuildModel, FixesTheBottomFaceAndExtractsTheSurface) {
  ModelBuild b = build_model(small_params());
  ASSERT_TRUE(b.model) << b.errors[0];
  const Model& m = *b.model;
  EXPECT_FALSE(m.fixed_nodes.empty());
  for (int i : m.fixed_nodes) EXPECT_NEAR(m.mesh.nodes(2, i), -0.02, 1e-12);
  // every node on z = -0.02 is fixed
  int bottom = 0;
  for (int i = 0; i < m.mesh.nodes.cols(); ++i) bottom += std::abs(m.mesh.nodes(2, i) + 0.02) < 1e-12;
  EXPECT_EQ(static_cast<int>(m.fixed_nodes.size()), bottom);
  EXPECT_FALSE(m.surface.empty());
  EXPECT_NEAR(m.box_min.z(), -0.02, 1e-15);
  EXPECT_NEAR(m.box_max.z(), 0.0, 1e-15);
}

TEST(BuildModel, FixedPlaneSelectsItsNodes) {
  ModelParams p = small_params();
  p.fixed_faces.clear();
  p.fixed_planes.push_back({Eigen::Vector3d(0.015, 0, 0), Eigen::Vector3d(2, 0, 0), 1e-9});
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model);
  for (int i : b.model->fixed_nodes) EXPECT_NEAR(b.model->mesh.nodes(0, i), 0.015, 1e-12);
  EXPECT_FALSE(b.model->fixed_nodes.empty());
}

TEST(BuildModel, StaticModeWithoutSupportIsAnError) {
  ModelParams p = small_params();
  p.fixed_faces.clear();
  p.solver.mode = IntegrationMode::Static;
  ModelBuild b = build_model(p);
  EXPECT_FALSE(b.model);
  ASSERT_FALSE(b.errors.empty());
  EXPECT_NE(b.errors[0].find("no node is fixed"), std::string::npos);
  p.solver.mode = IntegrationMode::Dynamic;
  b = build_model(p);
  EXPECT_TRUE(b.model);
  EXPECT_FALSE(b.warnings.empty());
}

TEST(BuildModel, LayerWithoutElementsIsAnError) {
  ModelParams p = small_params();
  p.layers.push_back(Material{});  // three materials, two layers in the mesh
  ModelBuild b = build_model(p);
  EXPECT_FALSE(b.model);
  ASSERT_FALSE(b.errors.empty());
  EXPECT_NE(b.errors[0].find("layer 2 has no elements"), std::string::npos) << b.errors[0];
}

// With the interaction disabled the needle is a kinematic rigid shaft; with it (the default) an
// elastic beam that sags under its weight by micrometres and follows its base within 0.1 mm.
class StepCarriesTheNeedle : public ::testing::TestWithParam<bool> {};

TEST_P(StepCarriesTheNeedle, AndAdvancesTime) {
  ModelParams params = small_params();
  params.interaction.enabled = GetParam();
  const double tol_tip = GetParam() ? 1e-4 : 1e-12, tol_spacing = GetParam() ? 1e-5 : 1e-6;
  ModelBuild b = build_model(params);
  ASSERT_TRUE(b.model);
  const Pose base0 = pose_from_z_axis(Eigen::Vector3d(0, 0, 0.11), -Eigen::Vector3d::UnitZ());
  Simulation s(std::move(*b.model), base0);
  Snapshot snap;
  s.fill_snapshot(snap);
  EXPECT_EQ(snap.step, 0);
  EXPECT_NEAR(snap.needle_tip.z(), 0.01, 1e-12);  // base 0.11 minus length 0.1
  StepInputs in;
  in.needle_base = pose_from_z_axis(Eigen::Vector3d(0.001, 0, 0.10), -Eigen::Vector3d::UnitZ());
  for (int i = 0; i < 3; ++i) s.step(in);
  s.fill_snapshot(snap);
  EXPECT_EQ(snap.step, 3);
  EXPECT_NEAR(snap.time, 3 * s.model().solver.time_step, 1e-15);
  EXPECT_NEAR((snap.needle_tip - Eigen::Vector3d(0.001, 0, 0.0)).norm(), 0.0, tol_tip);
  ASSERT_EQ(snap.needle.size(), 11u);
  // straight, evenly spaced shaft
  for (size_t i = 1; i < snap.needle.size(); ++i) {
    EXPECT_NEAR((snap.needle[i] - snap.needle[i - 1]).norm(), 0.01, tol_spacing);
  }
  ASSERT_TRUE(snap.topology);
  EXPECT_EQ(snap.topology->boundary_triangles, static_cast<int>(s.model().surface.size()));
  // plus the interface between the two layers: one face per pair of cells across it, two
  // triangles per cell face (the Kuhn split), on the grid plane z = -8 mm
  EXPECT_GT(snap.topology->triangles.size(), s.model().surface.size());
  EXPECT_EQ(snap.topology->layer_names[1], "bottom");
  EXPECT_NEAR(snap.topology->layer_top_depth[1], 0.008, 1e-12);
  EXPECT_EQ(snap.nodes.size(), static_cast<size_t>(s.model().mesh.nodes.cols()));
  ASSERT_FALSE(snap.stages.empty());
  s.reset();
  s.fill_snapshot(snap);
  EXPECT_EQ(snap.step, 0);
  EXPECT_NEAR(snap.needle_tip.z(), 0.01, 1e-12);
}
INSTANTIATE_TEST_SUITE_P(Simulation, StepCarriesTheNeedle, ::testing::Values(false, true),
                         [](const auto& info) { return info.param ? "Elastic" : "Kinematic"; });

}  // namespace
}  // namespace acus::sim

namespace acus::sim {
namespace {

// A very soft block under a huge body force, started from the unloaded mesh: the first step
// inverts elements at every time-step halving, so the simulation must roll back and pause.
TEST(Simulation, InvertingStepIsRolledBackRetriedAndPausesWithAMessage) {
  ModelParams p = small_params();
  p.layers[0].young_modulus = p.layers[1].young_modulus = 1.0;  // 1 Pa
  p.solver.gravity = Eigen::Vector3d(0, 0, -1e4);
  p.solver.start_at_equilibrium = false;
  p.solver.max_halvings = 2;
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model);
  Simulation s(std::move(*b.model), Pose::Identity());
  const Eigen::Matrix3Xd before = s.state().x;
  s.step(StepInputs{});
  ASSERT_TRUE(s.paused());
  const StepReport& r = s.last_report();
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.halvings, 2);
  EXPECT_GE(r.bad_element, 0);
  EXPECT_NE(r.problem.find("step 1 "), std::string::npos) << r.problem;
  EXPECT_NE(r.problem.find("element " + std::to_string(r.bad_element)), std::string::npos)
      << r.problem;
  EXPECT_NE(r.problem.find("paused"), std::string::npos) << r.problem;
  // rolled back: the state is the one before the step, time did not advance
  EXPECT_EQ((s.state().x - before).norm(), 0.0);
  EXPECT_EQ(s.state().step, 0);
  Snapshot snap;
  s.fill_snapshot(snap);
  EXPECT_TRUE(snap.paused);
  EXPECT_EQ(snap.problem, r.problem);
  // paused: further steps do nothing until reset
  s.step(StepInputs{});
  EXPECT_EQ(s.state().step, 0);
  s.reset();
  EXPECT_FALSE(s.paused());
}

// Halving cannot rescue a physical collapse: a block this soft under this load really does
// fold over within one step, at every sub-step size. (The halvings help when a linearisation
// over a long step overshoots; they are not a way to pass a step that has no valid answer.)
TEST(Simulation, PhysicalCollapseIsNotHiddenByHalving) {
  ModelParams p = small_params();
  p.solver.start_at_equilibrium = false;
  p.solver.max_halvings = 6;
  p.solver.time_step = 0.05;
  p.layers[0].young_modulus = p.layers[1].young_modulus = 30.0;
  p.solver.gravity = Eigen::Vector3d(0, 0, -50);  // falls 6 cm in 50 ms: a 2 cm block folds
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model);
  Simulation s(std::move(*b.model), Pose::Identity());
  s.step(StepInputs{});
  EXPECT_TRUE(s.paused());
  EXPECT_EQ(s.last_report().halvings, 6);
}

}  // namespace
}  // namespace acus::sim

namespace acus::sim {
namespace {

// Pushing the whole top face of a column down by d (nu = 0, free sides, no gravity) gives the
// uniform strain d / H: every node moves by u_z = -d (z + H) / H, exactly for linear tetrahedra.
TEST(Simulation, PrescribedFaceDisplacementGivesTheUniformStrainSolution) {
  ModelParams p = small_params();
  p.layers[0].poisson_ratio = p.layers[1].poisson_ratio = 0.0;
  p.solver.gravity.setZero();
  p.solver.mode = IntegrationMode::Static;
  PrescribedDisplacement push;
  push.face = BoxFace::ZMax;
  push.displacement = Eigen::Vector3d(0, 0, -2e-4);
  p.prescribed = {push};
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model) << b.errors[0];
  EXPECT_FALSE(b.model->prescribed_nodes.empty());
  Simulation s(std::move(*b.model), Pose::Identity());
  s.step(StepInputs{});
  const double h = 0.02;
  double worst = 0;
  for (int i = 0; i < s.model().mesh.nodes.cols(); ++i) {
    const Eigen::Vector3d x0 = s.model().mesh.nodes.col(i);
    const double expect = -2e-4 * (x0.z() + h) / h;
    worst = std::max(worst, std::abs(s.state().x(2, i) - x0.z() - expect));
    worst = std::max(worst, (s.state().x.col(i).head<2>() - x0.head<2>()).norm());
  }
  EXPECT_LT(worst, 1e-9 * 2e-4 * 1e3);  // 1e-9 of the displacement, with headroom for round-off
}

TEST(Simulation, PrescribedDisplacementRampsLinearly) {
  ModelParams p = small_params();
  PrescribedDisplacement push;
  push.box = Eigen::AlignedBox3d(Eigen::Vector3d(-0.004, -0.004, -1e-4),
                                 Eigen::Vector3d(0.004, 0.004, 1e-4));
  push.displacement = Eigen::Vector3d(0, 0, -1e-3);
  push.ramp_time = 0.1;
  p.prescribed = {push};
  ModelBuild b = build_model(p);
  ASSERT_TRUE(b.model);
  Simulation s(std::move(*b.model), Pose::Identity());
  const int node = s.model().prescribed_nodes.front();
  for (int k = 0; k < 5; ++k) s.step(StepInputs{});  // t = 0.05 s: half way
  EXPECT_NEAR(s.state().x(2, node) - s.model().mesh.nodes(2, node), -0.5e-3, 1e-12);
  for (int k = 0; k < 10; ++k) s.step(StepInputs{});  // past the ramp: the full displacement
  EXPECT_NEAR(s.state().x(2, node) - s.model().mesh.nodes(2, node), -1e-3, 1e-12);
  // the free nodes under the indenter follow it down
  EXPECT_LT(s.state().x.row(2).minCoeff(), -0.02 + 1e-12);
}

TEST(BuildModel, PrescribedSelectionWithNoNodeIsAnError) {
  ModelParams p = small_params();
  PrescribedDisplacement push;
  push.box = Eigen::AlignedBox3d(Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(2, 2, 2));
  p.prescribed = {push};
  ModelBuild b = build_model(p);
  EXPECT_FALSE(b.model);
  EXPECT_EQ(b.bad_prescribed, 0);
}

}  // namespace
}  // namespace acus::sim

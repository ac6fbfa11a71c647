#include "app/scenario.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "sim/model.h"

namespace acus::app {
namespace {

namespace fs = std::filesystem;

const std::string kSourceDir = ACUS_SOURCE_DIR;

std::string shipped(const std::string& name) { return kSourceDir + "/assets/scenarios/" + name; }
std::string bad_file(const std::string& name) { return kSourceDir + "/tests/app/data/bad/" + name; }

// The message of a file that must be refused; fails the test if it loads.
std::string error_of(const std::string& text, const std::string& path = "x.toml") {
  const ScenarioLoad r = parse_scenario(text, path);
  EXPECT_FALSE(r.ok()) << "loaded:\n" << text;
  EXPECT_FALSE(r.scenario.has_value());
  return r.error;
}

// A valid file of eight lines; cases append to it from line 9 on.
const std::string kBase = R"([scenario]
name = "x"
[phantom]
size_mm = [60, 60, 50]
[[phantom.layers]]
name = "gel"
thickness_mm = 50
young_modulus_kpa = 25
)";

// -------------------------------------------------------------------------------------------
// shipped scenarios

TEST(Scenario, DefaultLoadsInSiUnits) {
  const ScenarioLoad r = load_scenario(shipped("default.toml"));
  ASSERT_TRUE(r.ok()) << r.error;
  const Scenario& s = *r.scenario;
  EXPECT_EQ(s.path, shipped("default.toml"));
  EXPECT_EQ(s.name, "Two-layer gelatin phantom");
  EXPECT_FALSE(s.description.empty());
  EXPECT_FALSE(s.model.mesh_file.has_value());

  const sim::ModelParams& m = s.model;
  EXPECT_DOUBLE_EQ(m.solver.time_step, 0.01);
  EXPECT_EQ(m.solver.mode, sim::IntegrationMode::Dynamic);
  EXPECT_DOUBLE_EQ(m.solver.gravity.z(), -9.81);

  EXPECT_DOUBLE_EQ(m.phantom.size.x(), 0.06);
  EXPECT_DOUBLE_EQ(m.phantom.size.y(), 0.06);
  EXPECT_DOUBLE_EQ(m.phantom.size.z(), 0.05);
  ASSERT_EQ(m.phantom.layer_thickness.size(), 2u);
  EXPECT_DOUBLE_EQ(m.phantom.layer_thickness[0], 0.02);
  EXPECT_DOUBLE_EQ(m.phantom.layer_thickness[1], 0.03);
  EXPECT_DOUBLE_EQ(m.phantom.element_size, 0.006);
  EXPECT_DOUBLE_EQ(m.phantom.refined_size, 0.002);
  EXPECT_DOUBLE_EQ(m.phantom.refine_radius, 0.006);
  EXPECT_DOUBLE_EQ(m.phantom.depth_size, 0.004);
  EXPECT_DOUBLE_EQ(m.phantom.growth, 1.4);
  EXPECT_EQ(m.phantom.axis_xy, Eigen::Vector2d::Zero());
  ASSERT_EQ(m.fixed_faces.size(), 1u);
  EXPECT_EQ(m.fixed_faces[0], sim::BoxFace::ZMin);
  EXPECT_TRUE(m.fixed_planes.empty());

  ASSERT_EQ(m.layers.size(), 2u);
  EXPECT_DOUBLE_EQ(m.layers[0].young_modulus, 25000.0);  // 25 kPa
  EXPECT_DOUBLE_EQ(m.layers[1].young_modulus, 90000.0);  // 90 kPa
  EXPECT_DOUBLE_EQ(m.layers[0].poisson_ratio, 0.45);
  EXPECT_DOUBLE_EQ(m.layers[0].density, 1030.0);
  EXPECT_DOUBLE_EQ(m.layers[0].puncture_force, 0.6);
  EXPECT_DOUBLE_EQ(m.layers[0].cutting_force, 0.3);
  EXPECT_DOUBLE_EQ(m.layers[0].friction, 20.0);  // 0.02 N/mm = 20 N/m
  EXPECT_DOUBLE_EQ(m.layers[1].friction, 40.0);

  EXPECT_EQ(m.needle.name, "18G steel");
  EXPECT_DOUBLE_EQ(m.needle.length, 0.15);
  EXPECT_DOUBLE_EQ(m.needle.outer_diameter, 1.27e-3);
  EXPECT_DOUBLE_EQ(m.needle.inner_diameter, 0.84e-3);
  EXPECT_DOUBLE_EQ(m.needle.young_modulus, 193e9);
  EXPECT_DOUBLE_EQ(m.needle.shear_modulus, 74e9);
  EXPECT_NEAR(m.needle.bevel_angle, 0.5236, 1e-4);  // 30 deg
  EXPECT_EQ(m.needle.beams, 20);

  EXPECT_EQ(s.procedure.entry_point, Eigen::Vector3d::Zero());
  EXPECT_EQ(s.procedure.direction, Eigen::Vector3d(0, 0, -1));
  EXPECT_DOUBLE_EQ(s.procedure.standoff, 0.01);
  EXPECT_DOUBLE_EQ(s.procedure.insertion_speed, 0.005);
  EXPECT_DOUBLE_EQ(s.procedure.insertion_depth, 0.04);

  ASSERT_EQ(s.targets.size(), 1u);
  EXPECT_EQ(s.targets[0].name, "T");
  EXPECT_TRUE(s.targets[0].position.isApprox(Eigen::Vector3d(0, 0, -0.04)));

  EXPECT_DOUBLE_EQ(s.em_tracker.rate, 40.0);
  EXPECT_DOUBLE_EQ(s.em_tracker.position_noise, 1e-4);
  EXPECT_NEAR(s.em_tracker.direction_noise, 0.2 * M_PI / 180.0, 1e-15);
  EXPECT_EQ(s.em_tracker.seed, 1u);
}

TEST(Scenario, SkinFatMuscleLiverLoads) {
  const ScenarioLoad r = load_scenario(shipped("skin-fat-muscle-liver.toml"));
  ASSERT_TRUE(r.ok()) << r.error;
  const sim::ModelParams& m = r.scenario->model;
  ASSERT_EQ(m.layers.size(), 4u);
  const std::vector<std::string> names{"skin", "fat", "muscle", "liver"};
  double depth = 0.0;
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(m.layers[i].name, names[i]);
    EXPECT_GT(m.layers[i].puncture_force, 0.0);
    depth += m.phantom.layer_thickness[i];
  }
  EXPECT_NEAR(depth, m.phantom.size.z(), 1e-12);
  EXPECT_DOUBLE_EQ(m.phantom.layer_thickness[0], 0.002);  // 2 mm of skin
  EXPECT_DOUBLE_EQ(m.layers[0].young_modulus, 200e3);
  EXPECT_DOUBLE_EQ(m.layers[3].young_modulus, 10e3);
  // the skin is the hardest to puncture
  for (int i = 1; i < 4; ++i) EXPECT_GT(m.layers[0].puncture_force, m.layers[i].puncture_force);
  // the needle comes from the catalogue: steel, G = E / (2 (1 + 0.29))
  EXPECT_EQ(m.needle.name, "18G steel");
  EXPECT_NEAR(m.needle.shear_modulus, 193e9 / 2.58, 1e3);
  EXPECT_NEAR(m.needle.outer_diameter, 1.27e-3, 1e-12);
  // the insertion ends in the liver, at the target
  EXPECT_GT(r.scenario->procedure.insertion_depth, 0.03);
  ASSERT_EQ(r.scenario->targets.size(), 1u);
  EXPECT_DOUBLE_EQ(r.scenario->targets[0].position.z(), -r.scenario->procedure.insertion_depth);
}

TEST(Scenario, EveryShippedScenarioLoadsAndBuildsAModestModel) {
  int count = 0;
  for (const auto& entry : fs::directory_iterator(kSourceDir + "/assets/scenarios")) {
    if (entry.path().extension() != ".toml") continue;
    ++count;
    const ScenarioLoad r = load_scenario(entry.path().string());
    ASSERT_TRUE(r.ok()) << r.error;
    const sim::ModelBuild b = sim::build_model(r.scenario->model);
    ASSERT_TRUE(b.model.has_value()) << entry.path() << ": " << b.errors.front();
    EXPECT_TRUE(b.warnings.empty()) << entry.path() << ": " << b.warnings.front();
    EXPECT_LT(b.model->mesh.nodes.cols(), 15000) << entry.path();
    EXPECT_FALSE(b.model->fixed_nodes.empty()) << entry.path();
  }
  EXPECT_GE(count, 2);
}

TEST(Scenario, TeleopAndSensorKeysInSiUnits) {
  const ScenarioLoad r = parse_scenario(kBase + R"([teleop]
operator = "virtual"
motion_scale = 0.25
rotation_scale = 0.5
force_scale = 2
force_limit_n = 8
reaction_delay_ms = 200
max_speed_mm_s = 50
tremor_amplitude_mm = 0.2
seed = 7
guide_range_mm = 25
guide_speed_mm_s = 10
guide_acceleration_mm_s2 = 50
[[teleop.waypoints]]
time_s = 0
position_mm = [0, 0, -30]
[[teleop.waypoints]]
time_s = 2
position_mm = [10, 0, 30]
roll_deg = 90
pedal = true
[devices.em_tracker]
position_noise_rms_mm = 0.6
reference_noise_rms_mm = 0.3
dropout_probability = 0.1
[devices.force_sensor]
rate_hz = 500
force_noise_n = 0.01
torque_noise_n_mm = 0.5
force_drift_n = 0.05
torque_drift_n_mm = 0.2
drift_time_s = 30
force_range_n = 20
torque_range_n_mm = 200
seed = 3
)", "t.toml");
  ASSERT_TRUE(r.ok()) << r.error;
  const Scenario& s = *r.scenario;
  const TeleopParams& t = s.teleop;
  EXPECT_TRUE(t.enabled);
  EXPECT_EQ(t.operator_kind, "virtual");
  EXPECT_EQ(t.robot, "needle-driver");
  EXPECT_DOUBLE_EQ(t.motion_scale, 0.25);
  EXPECT_DOUBLE_EQ(t.rotation_scale, 0.5);
  EXPECT_DOUBLE_EQ(t.force_scale, 2.0);
  EXPECT_DOUBLE_EQ(t.master.force_limit, 8.0);
  EXPECT_DOUBLE_EQ(t.op.reaction_delay, 0.2);
  EXPECT_DOUBLE_EQ(t.op.max_speed, 0.05);
  EXPECT_DOUBLE_EQ(t.op.tremor_amplitude, 2e-4);
  EXPECT_EQ(t.op.seed, 7u);
  // the needle driver's lateral guide: ±25 mm, 10 mm/s, 0.05 m/s²; the other joints untouched
  EXPECT_DOUBLE_EQ(t.needle_driver.guide.min, -0.025);
  EXPECT_DOUBLE_EQ(t.needle_driver.guide.max, 0.025);
  EXPECT_DOUBLE_EQ(t.needle_driver.guide.max_speed, 0.010);
  EXPECT_DOUBLE_EQ(t.needle_driver.guide.max_acceleration, 0.050);
  EXPECT_DOUBLE_EQ(t.needle_driver.insertion.max, devices::NeedleDriverParams{}.insertion.max);
  EXPECT_FALSE(t.path_from_procedure);
  ASSERT_EQ(t.op.path.size(), 2u);
  EXPECT_DOUBLE_EQ(t.op.path[1].time, 2.0);
  EXPECT_DOUBLE_EQ(t.op.path[1].position.x(), 0.01);
  EXPECT_DOUBLE_EQ(t.op.path[1].position.z(), 0.03);
  EXPECT_DOUBLE_EQ(t.op.path[1].roll, M_PI / 2);
  EXPECT_TRUE(t.op.path[1].buttons.pedal);
  EXPECT_FALSE(t.op.path[0].buttons.pedal);
  // RMS in 3-D = sqrt(3) x the per-coordinate standard deviation
  EXPECT_DOUBLE_EQ(s.em_tracker.position_noise, 0.6e-3 / std::sqrt(3.0));
  EXPECT_DOUBLE_EQ(s.em_tracker.reference_position_noise, 0.3e-3 / std::sqrt(3.0));
  EXPECT_DOUBLE_EQ(s.em_tracker.dropout_probability, 0.1);
  EXPECT_EQ(s.igtl_tip_device, "NeedleTipToTracker");  // the default: PLUS's naming
  const devices::ForceSensorParams& f = s.force_sensor;
  EXPECT_DOUBLE_EQ(f.rate, 500.0);
  EXPECT_DOUBLE_EQ(f.force_noise, 0.01);
  EXPECT_DOUBLE_EQ(f.torque_noise, 0.5e-3);
  EXPECT_DOUBLE_EQ(f.force_drift, 0.05);
  EXPECT_DOUBLE_EQ(f.torque_drift, 0.2e-3);
  EXPECT_DOUBLE_EQ(f.drift_time, 30.0);
  EXPECT_DOUBLE_EQ(f.force_range, 20.0);
  EXPECT_DOUBLE_EQ(f.torque_range, 0.2);
  EXPECT_EQ(f.seed, 3u);
  // without [teleop] the scenario is not teleoperated
  const ScenarioLoad plain = parse_scenario(kBase, "p.toml");
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain.scenario->teleop.enabled);
}

TEST(Scenario, ReadmeExamplesLoad) {
  std::ifstream in(shipped("README.md"));
  ASSERT_TRUE(in) << "no README";
  std::stringstream buf;
  buf << in.rdbuf();
  const std::string readme = buf.str();
  const std::string open = "```toml\n", close = "```";
  int count = 0;
  for (std::size_t at = readme.find(open); at != std::string::npos; at = readme.find(open, at)) {
    at += open.size();
    const std::size_t end = readme.find(close, at);
    ASSERT_NE(end, std::string::npos);
    const ScenarioLoad r = parse_scenario(readme.substr(at, end - at), "README.md example");
    EXPECT_TRUE(r.ok()) << r.error;
    ++count;
    at = end + close.size();
  }
  EXPECT_GE(count, 2);
}

// -------------------------------------------------------------------------------------------
// good files: defaults, conversions, normalisation

TEST(Scenario, MinimalFileTakesTheStructDefaults) {
  const ScenarioLoad r = parse_scenario(kBase, "x.toml");
  ASSERT_TRUE(r.ok()) << r.error;
  const Scenario& s = *r.scenario;
  const sim::ModelParams defaults;
  EXPECT_EQ(s.description, "");
  EXPECT_EQ(s.model.solver.time_step, defaults.solver.time_step);
  EXPECT_EQ(s.model.needle.beams, defaults.needle.beams);
  EXPECT_EQ(s.model.needle.shear_modulus, defaults.needle.shear_modulus);
  EXPECT_EQ(s.model.phantom.element_size, defaults.phantom.element_size);
  EXPECT_EQ(s.model.fixed_faces, defaults.fixed_faces);
  ASSERT_EQ(s.model.layers.size(), 1u);
  EXPECT_EQ(s.model.layers[0].name, "gel");
  EXPECT_EQ(s.model.layers[0].poisson_ratio, 0.45);
  EXPECT_EQ(s.model.layers[0].density, 1000.0);
  EXPECT_EQ(s.model.layers[0].friction, sim::Material{}.friction);
  EXPECT_EQ(s.procedure.insertion_depth, ProcedureParams{}.insertion_depth);
  EXPECT_TRUE(s.targets.empty());
  EXPECT_EQ(s.em_tracker.rate, devices::EmTrackerParams{}.rate);
}

TEST(Scenario, NeedleFromTheCatalogueWithOverrides) {
  const std::string path = shipped("catalogue-test.toml");  // only names the folder
  const ScenarioLoad r = parse_scenario(kBase + R"([needle]
catalogue = "21G steel"
length_mm = 120
)",
                                        path);
  ASSERT_TRUE(r.ok()) << r.error;
  const sim::NeedleParams& n = r.scenario->model.needle;
  EXPECT_EQ(n.name, "21G steel");
  EXPECT_NEAR(n.outer_diameter, 0.819e-3, 1e-9);  // 21G regular wall
  EXPECT_DOUBLE_EQ(n.length, 0.12);               // overridden
  EXPECT_DOUBLE_EQ(n.young_modulus, 193e9);
  EXPECT_DOUBLE_EQ(n.density, 8000.0);
  const ScenarioLoad bad = parse_scenario(kBase + "[needle]\ncatalogue = \"21G stel\"\n", path);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error.rfind(path + ":10: needle.catalogue: unknown needle \"21G stel\"", 0), 0u)
      << bad.error;
  EXPECT_NE(bad.error.find("\"21G steel\""), std::string::npos) << bad.error;
  const ScenarioLoad missing = parse_scenario(
      kBase + "[needle]\ncatalogue = \"21G steel\"\ncatalogue_file = \"nope.toml\"\n", path);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error.find(":10: needle.catalogue: cannot be looked up: "), std::string::npos)
      << missing.error;
}

TEST(Scenario, ReadsTheSolverSettings) {
  const ScenarioLoad r = parse_scenario(kBase + R"([simulation]
start_at_equilibrium = false
max_halvings = 5
refactor = "every-n"
refactor_interval = 7
cg_max_iterations = 12
cg_tolerance = 1e-6
threads = 1
)",
                                        "x.toml");
  ASSERT_TRUE(r.ok()) << r.error;
  const sim::SolverParams& p = r.scenario->model.solver;
  EXPECT_FALSE(p.start_at_equilibrium);
  EXPECT_EQ(p.max_halvings, 5);
  EXPECT_EQ(p.tissue.refactor, sim::RefactorPolicy::EveryN);
  EXPECT_EQ(p.tissue.refactor_interval, 7);
  EXPECT_EQ(p.tissue.cg_max_iterations, 12);
  EXPECT_DOUBLE_EQ(p.tissue.cg_tolerance, 1e-6);
  EXPECT_EQ(p.tissue.threads, 1);
  EXPECT_EQ(sim::TissueSolverSettings{}.threads, 2);
}

TEST(Scenario, ConvertsUnitsAndNormalisesDirections) {
  const ScenarioLoad r = parse_scenario(R"([scenario]
name = "x"
[phantom]
size_mm = [60, 60, 50]
fixed_faces = ["x_min", "y_max"]
[[phantom.layers]]
name = "gel"
thickness_mm = 50
young_modulus_kpa = 25
[[phantom.fixed_planes]]
point_mm = [0, 0, -50]
normal = [0, 0, 2]
tolerance_mm = 0.5
[phantom.generator]
axis_mm = [10, -5.5]
[simulation]
time_step_ms = 2.5
mode = "static"
[needle]
young_modulus_gpa = 75
bevel_angle_deg = 45.0
[procedure]
entry_point_mm = [10, -5.5, 0]
direction = [0, 3, -4]
[devices.em_tracker]
seed = 12345678901234
)",
                                        "x.toml");
  ASSERT_TRUE(r.ok()) << r.error;
  const Scenario& s = *r.scenario;
  EXPECT_EQ(s.model.fixed_faces,
            (std::vector<sim::BoxFace>{sim::BoxFace::XMin, sim::BoxFace::YMax}));
  ASSERT_EQ(s.model.fixed_planes.size(), 1u);
  EXPECT_TRUE(s.model.fixed_planes[0].point.isApprox(Eigen::Vector3d(0, 0, -0.05)));
  EXPECT_EQ(s.model.fixed_planes[0].normal, Eigen::Vector3d::UnitZ());
  EXPECT_DOUBLE_EQ(s.model.fixed_planes[0].tolerance, 5e-4);
  EXPECT_TRUE(s.model.phantom.axis_xy.isApprox(Eigen::Vector2d(0.01, -0.0055)));
  EXPECT_DOUBLE_EQ(s.model.solver.time_step, 0.0025);
  EXPECT_EQ(s.model.solver.mode, sim::IntegrationMode::Static);
  EXPECT_DOUBLE_EQ(s.model.needle.young_modulus, 75e9);
  EXPECT_DOUBLE_EQ(s.model.needle.shear_modulus, 75e9 / 2.6);
  EXPECT_NEAR(s.model.needle.bevel_angle, M_PI / 4, 1e-15);
  EXPECT_TRUE(s.procedure.entry_point.isApprox(Eigen::Vector3d(0.01, -0.0055, 0)));
  EXPECT_TRUE(s.procedure.direction.isApprox(Eigen::Vector3d(0, 0.6, -0.8)));
  EXPECT_EQ(s.em_tracker.seed, 12345678901234u);
}

// -------------------------------------------------------------------------------------------
// bad files: one message, naming file:line, the key and what was expected

struct BadCase {
  const char* name;
  std::string text;
  std::string error;  // the whole expected message
};

std::ostream& operator<<(std::ostream& os, const BadCase& c) { return os << c.name; }

class BadScenario : public testing::TestWithParam<BadCase> {};

TEST_P(BadScenario, IsRefusedWithOneExactMessage) {
  const BadCase& c = GetParam();
  const std::string error = error_of(c.text);
  EXPECT_EQ(error, c.error);
  EXPECT_EQ(error.find('\n'), std::string::npos) << "more than one line: " << error;
}

const std::string kPhantomHead = R"([scenario]
name = "x"
[phantom]
)";

INSTANTIATE_TEST_SUITE_P(
    Scenario, BadScenario,
    testing::Values(
        // wrong types
        BadCase{"StringForInteger", kBase + "[needle]\nbeams = \"twenty\"\n",
                "x.toml:10: needle.beams must be an integer, got string \"twenty\""},
        BadCase{"FloatForInteger", kBase + "[needle]\nbeams = 20.0\n",
                "x.toml:10: needle.beams must be an integer, got float 20.0"},
        BadCase{"BooleanForNumber", kBase + "[needle]\nlength_mm = true\n",
                "x.toml:10: needle.length_mm must be a number, got boolean true"},
        BadCase{"NumberForString", "[scenario]\nname = 3\n",
                "x.toml:2: scenario.name must be a non-empty string, got integer 3"},
        BadCase{"KeyAfterALayerBelongsToIt", kBase + "needle = 3\n",
                // a key after [[phantom.layers]] belongs to the layer
                "x.toml:9: unknown key 'phantom.layers[0].needle' (expected one of: name, "
                "thickness_mm, young_modulus_kpa, poisson_ratio, density_kg_m3, rayleigh_mass, "
                "rayleigh_stiffness, puncture_force_n, cutting_force_n, friction_n_per_mm, rigid, hu, echogenicity)"},
        BadCase{"StringForTable", "simulation = \"fast\"\n" + kBase,
                "x.toml:1: simulation must be a table, got string \"fast\""},
        BadCase{"TableForArrayOfTables",
                "[scenario]\nname = \"x\"\n[phantom]\nsize_mm = [1, 1, 1]\n[phantom.layers]\n",
                "x.toml:5: phantom.layers must be an array of tables ([[phantom.layers]]), got "
                "table"},
        BadCase{"ElementOfWrongType", kBase + "[procedure]\nentry_point_mm = [0, \"0\", 0]\n",
                "x.toml:10: procedure.entry_point_mm[1] must be a number, got string \"0\""},
        // missing required keys
        BadCase{"MissingScenarioTable", "[phantom]\nsize_mm = [1, 1, 1]\n",
                "x.toml: missing required key 'scenario'"},
        BadCase{"MissingName", "[scenario]\ndescription = \"d\"\n",
                "x.toml:1: missing required key 'scenario.name'"},
        BadCase{"EmptyName", "[scenario]\nname = \"\"\n",
                "x.toml:2: scenario.name must be a non-empty string, got string \"\""},
        BadCase{"MissingPhantom", "[scenario]\nname = \"x\"\n",
                "x.toml: missing required key 'phantom'"},
        BadCase{"MissingSize", "[scenario]\nname = \"x\"\n\n[phantom]\nfixed_faces = [\"z_min\"]\n",
                "x.toml:4: missing required key 'phantom.size_mm'"},
        BadCase{"MissingLayers", "[scenario]\nname = \"x\"\n[phantom]\nsize_mm = [1, 1, 1]\n",
                "x.toml:3: missing required key 'phantom.layers'"},
        BadCase{"MissingLayerModulus",
                kPhantomHead + "size_mm = [1, 1, 2]\n[[phantom.layers]]\nname = \"a\"\n"
                               "thickness_mm = 1\nyoung_modulus_kpa = 1\n"
                               "[[phantom.layers]]\nname = \"b\"\nthickness_mm = 1\n",
                "x.toml:9: missing required key 'phantom.layers[1].young_modulus_kpa'"},
        BadCase{"MissingTargetPosition", kBase + "[[targets]]\nname = \"T\"\n",
                "x.toml:9: missing required key 'targets[0].position_mm'"},
        // unknown keys, top level and nested
        BadCase{"UnknownTopLevelTable", kBase + "[neddle]\nbeams = 3\n",
                "x.toml:9: unknown key 'neddle' (expected one of: scenario, simulation, phantom, "
                "needle, interaction, procedure, targets, probes, devices, teleop, bench, dorileo, moreira, assistant)"},
        BadCase{
            "UnknownPhantomKey", "[scenario]\nname = \"x\"\n[phantom]\nsise_mm = [60, 60, 50]\n",
            "x.toml:4: unknown key 'phantom.sise_mm' (expected one of: size_mm, mesh, mesh_unit, "
            "fixed_faces, fixed_planes, prescribed, generator, layers)"},
        BadCase{"UnknownLayerKey",
                kBase + "[[phantom.layers]]\nname = \"b\"\nthickness_mm = 1\nyoung_modulus = 3\n",
                "x.toml:12: unknown key 'phantom.layers[1].young_modulus' (expected one of: name, "
                "thickness_mm, young_modulus_kpa, poisson_ratio, density_kg_m3, rayleigh_mass, "
                "rayleigh_stiffness, puncture_force_n, cutting_force_n, friction_n_per_mm, rigid, hu, echogenicity)"},
        BadCase{"UnknownDeviceTable", kBase + "[devices.ct_scanner]\nrate_hz = 1\n",
                "x.toml:9: unknown key 'devices.ct_scanner' (expected one of: em_tracker, force_sensor, ct, ultrasound)"},
        // teleoperation and sensor settings (issue 6)
        BadCase{"TeleopUnknownOperator", kBase + "[teleop]\noperator = \"robot\"\n",
                "x.toml:10: teleop.operator must be one of \"scripted\", \"virtual\", got \"robot\""},
        BadCase{"TeleopScaleZero", kBase + "[teleop]\nmotion_scale = 0\n",
                "x.toml:10: teleop.motion_scale must be > 0 and <= 10, got 0"},
        BadCase{"TeleopGuideRangeTooLarge", kBase + "[teleop]\nguide_range_mm = 300\n",
                "x.toml:10: teleop.guide_range_mm must be > 0 and <= 200, got 300"},
        BadCase{"TeleopRateNotAWholeNumberOfTicksPerStep",
                kBase + "[teleop]\ndevice_rate_hz = 1050\n",
                "x.toml:10: teleop.device_rate_hz must give a whole number of device ticks per "
                "simulation step (simulation.time_step_ms = 10), got 1050 Hz"},
        BadCase{"TeleopWaypointsOutOfOrder",
                kBase + "[teleop]\n[[teleop.waypoints]]\ntime_s = 1\nposition_mm = [0, 0, 0]\n"
                        "[[teleop.waypoints]]\ntime_s = 0.5\nposition_mm = [0, 0, 10]\n",
                "x.toml:14: teleop.waypoints[1].time_s must be greater than the previous "
                "waypoint's (1), got 0.5"},
        BadCase{"TeleopWaypointOutsideTheMasterWorkspace",
                kBase + "[teleop]\n[[teleop.waypoints]]\ntime_s = 0\nposition_mm = [0, 0, 0]\n"
                        "[[teleop.waypoints]]\ntime_s = 1\nposition_mm = [0, 0, 70]\n",
                "x.toml:15: teleop.waypoints[1].position_mm must be inside the master workspace "
                "(radius 95 mm, |z| <= 65 mm), got [0, 0, 70]"},
        BadCase{"TeleopOneWaypoint",
                kBase + "[teleop]\n[[teleop.waypoints]]\ntime_s = 0\nposition_mm = [0, 0, 0]\n",
                "x.toml:10: teleop.waypoints must have at least 2 entries, got 1"},
        BadCase{"EmNoiseGivenTwice",
                kBase + "[devices.em_tracker]\nposition_noise_mm = 0.1\nposition_noise_rms_mm = 0.3\n",
                "x.toml:11: devices.em_tracker.position_noise_rms_mm cannot be given with "
                "position_noise_mm (both set the tip noise: per coordinate, or as the 3-D RMS)"},
        BadCase{"EmDropoutAboveOne", kBase + "[devices.em_tracker]\ndropout_probability = 1.5\n",
                "x.toml:10: devices.em_tracker.dropout_probability must be >= 0 and <= 1, got 1.5"},
        BadCase{"MaxNodesZero", kBase + "[simulation]\nmax_nodes = 0\n",
                "x.toml:10: simulation.max_nodes must be >= 1 and <= 2000000, got 0"},
        BadCase{"IgtlTipNameTooLong",
                kBase + "[devices.em_tracker]\nigtl_tip = \"AVeryLongNeedleTipToTracker\"\n",
                "x.toml:10: devices.em_tracker.igtl_tip must be an OpenIGTLink device name: at most "
                "20 printable ASCII characters without spaces (\"\" to ignore an external tracker)"},
        BadCase{"ForceSensorNegativeNoise", kBase + "[devices.force_sensor]\nforce_noise_n = -1\n",
                "x.toml:10: devices.force_sensor.force_noise_n must be >= 0 and <= 100, got -1"},
        BadCase{"ForceSensorZeroDriftTime", kBase + "[devices.force_sensor]\ndrift_time_s = 0\n",
                "x.toml:10: devices.force_sensor.drift_time_s must be > 0 and <= 1000000, got 0"},
        BadCase{
            "FirstUnknownKeyInFileOrder", kBase + "[needle]\nzz = 1\naa = 2\n",
            "x.toml:10: unknown key 'needle.zz' (expected one of: catalogue, catalogue_file, name, "
            "length_mm, "
            "outer_diameter_mm, inner_diameter_mm, young_modulus_gpa, shear_modulus_gpa, "
            "bevel_angle_deg, beams, constraint_distance_mm)"},
        // out of range
        BadCase{"NegativeModulus",
                kPhantomHead + "size_mm = [1, 1, 2]\n[[phantom.layers]]\nname = \"a\"\n"
                               "thickness_mm = 1\nyoung_modulus_kpa = 1\n"
                               "[[phantom.layers]]\nname = \"b\"\nthickness_mm = 1\n"
                               "young_modulus_kpa = -3\n",
                "x.toml:12: phantom.layers[1].young_modulus_kpa must be > 0, got -3"},
        BadCase{"PoissonHalf", kBase + "poisson_ratio = 0.5\n",
                "x.toml:9: phantom.layers[0].poisson_ratio must be >= 0 and < 0.5, got 0.5"},
        BadCase{"ZeroBeams", kBase + "[needle]\nbeams = 0\n",
                "x.toml:10: needle.beams must be >= 2 and <= 1000, got 0"},
        BadCase{"TimeStepTooLong", kBase + "[simulation]\ntime_step_ms = 250\n",
                "x.toml:10: simulation.time_step_ms must be > 0 and <= 100, got 250"},
        BadCase{"ZeroSize", "[scenario]\nname = \"x\"\n[phantom]\nsize_mm = [60, 0, 50]\n",
                "x.toml:4: phantom.size_mm[1] must be > 0, got 0"},
        BadCase{"GrowthTooLarge", kBase + "[phantom.generator]\ngrowth = 3.5\n",
                "x.toml:10: phantom.generator.growth must be >= 1 and <= 3, got 3.5"},
        BadCase{"BevelRightAngle", kBase + "[needle]\nbevel_angle_deg = 90\n",
                "x.toml:10: needle.bevel_angle_deg must be > 0 and < 90, got 90"},
        BadCase{"NegativeSeed", kBase + "[devices.em_tracker]\nseed = -1\n",
                "x.toml:10: devices.em_tracker.seed must be >= 0, got -1"},
        BadCase{"BadRefactorPolicy", kBase + "[simulation]\nrefactor = \"sometimes\"\n",
                "x.toml:10: simulation.refactor must be one of \"every-step\", \"every-n\", "
                "\"async\", got \"sometimes\""},
        BadCase{"NumberForBoolean", kBase + "[simulation]\nstart_at_equilibrium = 1\n",
                "x.toml:10: simulation.start_at_equilibrium must be true or false, got integer 1"},
        BadCase{"ZeroRefactorInterval", kBase + "[simulation]\nrefactor_interval = 0\n",
                "x.toml:10: simulation.refactor_interval must be >= 1 and <= 100000, got 0"},
        BadCase{"CgToleranceOne", kBase + "[simulation]\ncg_tolerance = 1.0\n",
                "x.toml:10: simulation.cg_tolerance must be > 0 and < 1, got 1.0"},
        BadCase{"ThreeThreads", kBase + "[simulation]\nthreads = 3\n",
                "x.toml:10: simulation.threads must be >= 1 and <= 2, got 3"},
        BadCase{"DuplicateProbeNames",
                kBase + "[[probes]]\nname = \"p\"\nposition_mm = [0, 0, -1]\n"
                        "[[probes]]\nname = \"p\"\nposition_mm = [0, 0, -2]\n",
                "x.toml:13: probes[1].name must be unique among probes, got \"p\" twice"},
        BadCase{"ProbeWithoutPosition", kBase + "[[probes]]\nname = \"p\"\n",
                "x.toml:9: missing required key 'probes[0].position_mm'"},
        BadCase{"PrescribedTwoSelections",
                kBase + "[[phantom.prescribed]]\nface = \"z_max\"\nbox_min_mm = [0, 0, 0]\n"
                        "box_max_mm = [1, 1, 1]\ndisplacement_mm = [0, 0, -1]\n",
                "x.toml:13: phantom.prescribed[0] must select its nodes in exactly one way: face, "
                "or point_mm + normal, or box_min_mm + box_max_mm"},
        BadCase{"PrescribedBoxInsideOut",
                kBase + "[[phantom.prescribed]]\nbox_min_mm = [0, 0, 0]\n"
                        "box_max_mm = [1, -1, 1]\ndisplacement_mm = [0, 0, -1]\n",
                "x.toml:11: phantom.prescribed[0].box_max_mm must be >= box_min_mm in every "
                "coordinate"},
        BadCase{"PrescribedWithoutDisplacement",
                kBase + "[[phantom.prescribed]]\nface = \"z_max\"\n",
                "x.toml:9: missing required key 'phantom.prescribed[0].displacement_mm'"},
        BadCase{"CatalogueFileWithoutCatalogue", kBase + "[needle]\ncatalogue_file = \"x.toml\"\n",
                "x.toml:10: needle.catalogue_file is only used with needle.catalogue"},
        BadCase{"BadMode", kBase + "[simulation]\nmode = \"quasi\"\n",
                "x.toml:10: simulation.mode must be one of \"static\", \"dynamic\", got "
                "\"quasi\""},
        // non-finite values
        BadCase{"NanModulus", kBase + "density_kg_m3 = nan\n",
                "x.toml:9: phantom.layers[0].density_kg_m3 must be a finite number, got nan"},
        BadCase{"InfiniteGravity", kBase + "[simulation]\ngravity_m_s2 = [0, 0, -inf]\n",
                "x.toml:10: simulation.gravity_m_s2[2] must be a finite number, got -inf"},
        // layers
        BadCase{"DuplicateLayerNames",
                kPhantomHead + "size_mm = [1, 1, 2]\n[[phantom.layers]]\nname = \"a\"\n"
                               "thickness_mm = 1\nyoung_modulus_kpa = 1\n"
                               "[[phantom.layers]]\nname = \"a\"\nthickness_mm = 1\n"
                               "young_modulus_kpa = 1\n",
                "x.toml:10: phantom.layers[1].name must be unique among layers, got \"a\" "
                "(already used by phantom.layers[0])"},
        BadCase{"ThicknessSumMismatch",
                "[scenario]\nname = \"x\"\n[phantom]\nsize_mm = [60, 60, 50]\n"
                "[[phantom.layers]]\nname = \"a\"\nthickness_mm = 20\nyoung_modulus_kpa = 1\n"
                "[[phantom.layers]]\nname = \"b\"\nthickness_mm = 25\nyoung_modulus_kpa = 1\n",
                "x.toml:4: phantom.layers: thicknesses sum to 45 mm but phantom.size_mm[2] is 50"},
        BadCase{"EmptyLayersArray",
                "[scenario]\nname = \"x\"\n[phantom]\nsize_mm = [60, 60, 50]\nlayers = []\n",
                "x.toml:5: phantom.layers must have at least 1 entry, got 0"},
        // faces, arrays, vectors
        BadCase{"BadFaceName",
                kBase.substr(0, kBase.find("[[")) + "fixed_faces = [\"z_min\", \"bottom\"]\n" +
                    kBase.substr(kBase.find("[[")),
                "x.toml:5: phantom.fixed_faces[1] must be one of \"x_min\", \"x_max\", "
                "\"y_min\", \"y_max\", \"z_min\", \"z_max\", got \"bottom\""},
        BadCase{"DuplicateFace",
                kBase.substr(0, kBase.find("[[")) + "fixed_faces = [\"z_min\", \"z_min\"]\n" +
                    kBase.substr(kBase.find("[[")),
                "x.toml:5: phantom.fixed_faces[1] must not repeat a face, got \"z_min\" twice"},
        BadCase{"FacesNotAnArray",
                kBase.substr(0, kBase.find("[[")) + "fixed_faces = \"z_min\"\n" +
                    kBase.substr(kBase.find("[[")),
                "x.toml:5: phantom.fixed_faces must be an array of strings, got string "
                "\"z_min\""},
        BadCase{"WrongArrayLength", "[scenario]\nname = \"x\"\n[phantom]\nsize_mm = [60, 60]\n",
                "x.toml:4: phantom.size_mm must be an array of 3 numbers, got array of 2 "
                "elements"},
        BadCase{"ZeroDirection", kBase + "[procedure]\ndirection = [0, 0, 0]\n",
                "x.toml:10: procedure.direction must be a nonzero vector, got [0, 0, 0]"},
        BadCase{"ZeroPlaneNormal",
                kBase + "[[phantom.fixed_planes]]\npoint_mm = [0, 0, 0]\nnormal = [0, 0.0, 0]\n",
                "x.toml:11: phantom.fixed_planes[0].normal must be a nonzero vector, got [0, 0, "
                "0]"},
        // consistency between keys
        BadCase{"RefinedCoarserThanElement",
                kBase + "[phantom.generator]\nelement_size_mm = 4\nrefined_size_mm = 5\n",
                "x.toml:11: phantom.generator.refined_size_mm must be <= element_size_mm (4), "
                "got 5"},
        BadCase{"ElementFinerThanDefaultRefined",
                kBase + "[phantom.generator]\nelement_size_mm = 1\n",
                "x.toml:10: phantom.generator.element_size_mm must be >= refined_size_mm (2, the "
                "default), got 1"},
        BadCase{"AxisOutsideBox", kBase + "[phantom.generator]\naxis_mm = [0, 31]\n",
                "x.toml:10: phantom.generator.axis_mm[1] must be >= -30 and <= 30 (inside "
                "phantom.size_mm), got 31"},
        BadCase{"AbsurdMesh",
                kBase + "[phantom.generator]\nrefined_size_mm = 0.01\n"
                        "refine_radius_mm = 30\n",
                "x.toml:10: phantom.generator.refined_size_mm gives an estimated 504504126 "
                "nodes (6003 x 6003 x 14), more than 2000000; use larger elements"},
        BadCase{"AbsurdMeshFromDefaults",
                "[scenario]\nname = \"x\"\n[phantom]\nsize_mm = [60, 60, 50000]\n"
                "[[phantom.layers]]\nname = \"a\"\nthickness_mm = 50000\nyoung_modulus_kpa = 1\n",
                "x.toml:4: phantom.size_mm with phantom.generator.depth_size_mm = 4 (the "
                "default) gives an estimated 3612789 nodes (17 x 17 x 12501), more than "
                "2000000; use larger elements"},
        BadCase{"InnerNotInsideOuter", kBase + "[needle]\nouter_diameter_mm = 0.5\n",
                "x.toml:10: needle.outer_diameter_mm must be > inner_diameter_mm (0.838, the "
                "default; set inner_diameter_mm = 0 for a solid needle), got 0.5"},
        BadCase{"InsertionDeeperThanNeedle",
                kBase + "[needle]\nlength_mm = 100\n[procedure]\ninsertion_depth_mm = 120\n",
                "x.toml:12: procedure.insertion_depth_mm must be <= needle.length_mm (100), got "
                "120"},
        BadCase{"NeedleShorterThanDefaultDepth", kBase + "[needle]\nlength_mm = 30\n",
                "x.toml:10: needle.length_mm must be >= procedure.insertion_depth_mm (40, the "
                "default), got 30"},
        // only the first problem is reported
        BadCase{"OnlyTheFirstError",
                "[scenario]\nname = \"\"\n[phantom]\nsize_mm = [0, 0, 0]\n[needle]\nbeams = 0\n",
                "x.toml:2: scenario.name must be a non-empty string, got string \"\""}),
    [](const testing::TestParamInfo<BadCase>& info) { return std::string(info.param.name); });

TEST(Scenario, SyntaxErrorNamesLineAndColumn) {
  const std::string error = error_of("[scenario]\nname = \"x\"\nsize_mm = [60, 60\n");
  EXPECT_EQ(error.rfind("x.toml:3:", 0), 0u) << error;
  EXPECT_NE(error.find(": TOML syntax error: "), std::string::npos) << error;
  EXPECT_EQ(error.find('\n'), std::string::npos) << error;
}

TEST(Scenario, DuplicateKeyIsASyntaxError) {
  const std::string error = error_of(kBase + "thickness_mm = 50\n");
  EXPECT_EQ(error.rfind("x.toml:9:", 0), 0u) << error;
  EXPECT_NE(error.find("TOML syntax error"), std::string::npos) << error;
}

TEST(Scenario, TooManyLayers) {
  std::string text = "[scenario]\nname = \"x\"\n[phantom]\nsize_mm = [60, 60, 17]\n";
  for (int i = 0; i < 17; ++i) {
    text += "[[phantom.layers]]\nname = \"l" + std::to_string(i) +
            "\"\nthickness_mm = 1\nyoung_modulus_kpa = 1\n";
  }
  EXPECT_EQ(error_of(text), "x.toml:5: phantom.layers must have at most 16 entries, got 17");
}

// -------------------------------------------------------------------------------------------
// files on disk

TEST(Scenario, MissingFileCannotBeOpened) {
  const std::string path = bad_file("no_such_file.toml");
  const ScenarioLoad r = load_scenario(path);
  EXPECT_FALSE(r.ok());
  EXPECT_EQ(r.error, path + ": cannot open file");
  const ScenarioLoad dir = load_scenario(kSourceDir + "/tests/app/data/bad");
  EXPECT_FALSE(dir.ok());
  EXPECT_EQ(dir.error, kSourceDir + "/tests/app/data/bad: cannot open file");
}

TEST(Scenario, MissingMeshFileNamesWhereItLooked) {
  const std::string path = bad_file("missing_mesh.toml");
  const ScenarioLoad r = load_scenario(path);
  EXPECT_FALSE(r.ok());
  const std::string looked =
      (fs::path(kSourceDir) / "tests/app/data/bad/meshes/nope.msh").lexically_normal().string();
  EXPECT_EQ(r.error, path + ":9: phantom.mesh: file 'meshes/nope.msh' not found (looked for " +
                         looked + ")");
}

TEST(Scenario, MeshFileScenarioLoadsAndBuildsItsModel) {
  const ScenarioLoad r = load_scenario(shipped("spine-block.toml"));
  ASSERT_TRUE(r.ok()) << r.error;
  const sim::ModelParams& m = r.scenario->model;
  ASSERT_TRUE(m.mesh_file.has_value());
  EXPECT_EQ(fs::path(*m.mesh_file).filename(), "spine-block.msh");
  EXPECT_TRUE(fs::path(*m.mesh_file).is_absolute());
  EXPECT_DOUBLE_EQ(m.mesh_unit, 1e-3);
  const sim::ModelBuild b = sim::build_model(m);
  ASSERT_TRUE(b.model) << b.errors[0];
  EXPECT_EQ(b.model->mesh.nodes.cols(), 2909);
  EXPECT_EQ(b.model->mesh.tets.size(), 14643u);
  EXPECT_NEAR(b.model->box_max.z(), 0.0, 1e-9);
  EXPECT_NEAR(b.model->box_min.z(), -0.05, 1e-9);
  EXPECT_EQ(b.model->probes.size(), 1u);
}

TEST(Scenario, MeshFileRefusesTheGeneratorsKeys) {
  const std::string head = R"([scenario]
name = "x"
[phantom]
mesh = "../../../../assets/meshes/spine-block.msh"
)";
  const std::string layers = R"([[phantom.layers]]
name = "soft tissue"
young_modulus_kpa = 20
[[phantom.layers]]
name = "bone"
young_modulus_kpa = 500000
)";
  const std::string path = bad_file("inline.toml");
  EXPECT_EQ(error_of(head + "size_mm = [60, 40, 50]\n" + layers, path),
            path +
                ":5: phantom.size_mm is not used with phantom.mesh (the mesh file gives the "
                "shape); remove one of them");
  EXPECT_EQ(error_of(head + "mesh_unit = \"cm\"\n" + layers, path),
            path + ":5: phantom.mesh_unit must be one of \"mm\", \"m\", got \"cm\"");
  std::string thick = layers;
  thick.insert(thick.find("young_modulus_kpa = 20"), "thickness_mm = 10\n");
  EXPECT_EQ(error_of(head + thick, path),
            path +
                ":7: phantom.layers[0].thickness_mm is not used with phantom.mesh (the layers "
                "are the mesh's physical groups)");
  EXPECT_EQ(error_of(R"([scenario]
name = "x"
[phantom]
mesh = "missing_mesh.toml"
)" + layers,
                     path),
            path +
                ":4: phantom.mesh must be a Gmsh .msh or a TetGen .node/.ele file, got "
                "'missing_mesh.toml'");
}

TEST(Scenario, MeshFileWithAnUnknownLayerNameFailsWhenBuilt) {
  const ScenarioLoad r = parse_scenario(R"([scenario]
name = "x"
[phantom]
mesh = "../../../../assets/meshes/spine-block.msh"
[[phantom.layers]]
name = "soft tissue"
young_modulus_kpa = 20
[[phantom.layers]]
name = "cortical bone"
young_modulus_kpa = 500000
)",
                                        bad_file("inline.toml"));
  ASSERT_TRUE(r.ok()) << r.error;
  const sim::ModelBuild b = sim::build_model(r.scenario->model);
  ASSERT_FALSE(b.model);
  ASSERT_FALSE(b.errors.empty());
  EXPECT_NE(b.errors[0].find("spine-block.msh:7"), std::string::npos) << b.errors[0];
  EXPECT_NE(b.errors[0].find("bone"), std::string::npos) << b.errors[0];
}

TEST(Scenario, BadFilesOnDiskNameTheirPathLineAndKey) {
  struct OnDisk {
    const char* file;
    std::string expected;  // message after "<path>:"
  };
  const std::vector<OnDisk> cases{
      {"syntax_error.toml", "6:"},  // then column and toml++'s description
      {"unknown_key.toml",
       "7: unknown key 'phantom.sise_mm' (expected one of: size_mm, mesh, mesh_unit, fixed_faces, "
       "fixed_planes, prescribed, generator, layers)"},
      {"thickness_mismatch.toml",
       "5: phantom.layers: thicknesses sum to 45 mm but phantom.size_mm[2] is 50"},
      {"wrong_type.toml", "17: needle.beams must be an integer, got string \"twenty\""},
  };
  for (const OnDisk& c : cases) {
    const std::string path = bad_file(c.file);
    const ScenarioLoad r = load_scenario(path);
    EXPECT_FALSE(r.ok()) << c.file;
    EXPECT_EQ(r.error.rfind(path + ":" + c.expected, 0), 0u) << r.error;
  }
  const ScenarioLoad syntax = load_scenario(bad_file("syntax_error.toml"));
  EXPECT_NE(syntax.error.find("TOML syntax error"), std::string::npos) << syntax.error;
}

}  // namespace
}  // namespace acus::app

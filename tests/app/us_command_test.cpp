// The simulated ultrasound from the scenario and the command line (issue 8 item 2):
// [devices.ultrasound] keys, the layers' `echogenicity`, and `acus us` with its output and its
// bad-input messages.

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "app/experiments/truth_world.h"
#include "app/scenario.h"
#include "sim/core/pose.h"
#include "tests/app/run_acus.h"

namespace acus::app {
namespace {

namespace fs = std::filesystem;

// A valid scenario of fourteen lines; cases append from line 15 on.
const std::string kBase = R"([scenario]
name = "x"
[phantom]
size_mm = [60, 40, 50]
[[phantom.layers]]
name = "gel"
thickness_mm = 30
young_modulus_kpa = 25
echogenicity = 0.35
[[phantom.layers]]
)" + std::string(R"(name = "bone"
thickness_mm = 20
young_modulus_kpa = 1000
rigid = true
)");

TEST(UsScenario, LayersGetTheirEchogenicityOrTheDefaultAndDevicesUltrasoundIsReadInSi) {
  const ScenarioLoad plain = parse_scenario(kBase, "x.toml");
  ASSERT_TRUE(plain.ok()) << plain.error;
  const devices::UltrasoundParams& d = plain.scenario->ultrasound;
  EXPECT_EQ(d.layer_echogenicity, (std::vector<double>{0.35, 0.6}));  // bone's default
  EXPECT_DOUBLE_EQ(d.rate, 25.0);
  EXPECT_DOUBLE_EQ(d.pixel_size, 0.1e-3);
  EXPECT_TRUE(d.axis.isApprox(-Eigen::Vector3d::UnitZ()));  // [procedure] direction's default
  EXPECT_TRUE(d.follow_tip);
  EXPECT_FALSE(d.standoff);

  const ScenarioLoad r = parse_scenario(kBase + R"([devices.ultrasound]
rate_hz = 20
pixel_mm = 0.2
width_mm = 30
depth_mm = 50
beam_direction = [1, 0, 0]
standoff_mm = 25
follow_tip = false
plane_mm = 12
placement_noise_mm = 0.1
slice_thickness_mm = 2
psf_axial_mm = 0.15
psf_lateral_mm = 0.3
needle_echogenicity = 3
reverberations = 2
reverberation_decay = 0.4
attenuation_db_cm = 0.5
speckle = false
noise_gray = 4
seed = 5
)",
                                        "x.toml");
  ASSERT_TRUE(r.ok()) << r.error;
  const devices::UltrasoundParams& u = r.scenario->ultrasound;
  EXPECT_DOUBLE_EQ(u.rate, 20.0);
  EXPECT_DOUBLE_EQ(u.pixel_size, 0.2e-3);
  EXPECT_DOUBLE_EQ(u.width, 0.03);
  EXPECT_DOUBLE_EQ(u.depth, 0.05);
  EXPECT_TRUE(u.beam_direction.isApprox(Eigen::Vector3d::UnitX()));
  EXPECT_DOUBLE_EQ(*u.standoff, 0.025);
  EXPECT_FALSE(u.follow_tip);
  EXPECT_DOUBLE_EQ(u.plane_position, 0.012);
  EXPECT_DOUBLE_EQ(u.placement_noise, 0.1e-3);
  EXPECT_DOUBLE_EQ(u.slice_thickness, 2e-3);
  EXPECT_DOUBLE_EQ(u.psf_axial, 0.15e-3);
  EXPECT_DOUBLE_EQ(u.psf_lateral, 0.3e-3);
  EXPECT_DOUBLE_EQ(u.needle_echogenicity, 3.0);
  EXPECT_EQ(u.reverberations, 2);
  EXPECT_DOUBLE_EQ(u.reverberation_decay, 0.4);
  EXPECT_DOUBLE_EQ(u.attenuation, 0.5);
  EXPECT_FALSE(u.speckle);
  EXPECT_DOUBLE_EQ(u.noise, 4.0);
  EXPECT_EQ(u.seed, 5u);
  EXPECT_EQ(devices::check_ultrasound(u), "");
}

TEST(UsScenario, BadKeysNameTheFileLineAndKey) {
  auto error = [](const std::string& extra) {
    const ScenarioLoad r = parse_scenario(kBase + extra, "x.toml");
    EXPECT_FALSE(r.ok());
    return r.error;
  };
  EXPECT_EQ(error("[devices.ultrasound]\npixel_mm = 0\n"),
            "x.toml:16: devices.ultrasound.pixel_mm must be >= 0.01 and <= 5, got 0");
  EXPECT_EQ(error("[devices.ultrasound]\nrate_hz = 0\n"),
            "x.toml:16: devices.ultrasound.rate_hz must be > 0 and <= 1000, got 0");
  EXPECT_EQ(error("[devices.ultrasound]\nwidth_mm = 1\npixel_mm = 2\n"),
            "x.toml:17: devices.ultrasound.pixel_mm must leave at least one pixel across the image "
            "(width_mm and depth_mm >= pixel_mm)");
  EXPECT_EQ(error("[devices.ultrasound]\nbeam_direction = [0, 0, 2]\n"),
            "x.toml:16: devices.ultrasound.beam_direction must not be parallel to "
            "procedure.direction (the beam looks across the needle)");
  EXPECT_EQ(error("[devices.ultrasound]\nplane_mm = 5\n"),
            "x.toml:16: devices.ultrasound.plane_mm is used only with follow_tip = false (the "
            "plane follows the tip)");
  EXPECT_EQ(error("[devices.ultrasound]\nreverberation_decay = 1.5\n"),
            "x.toml:16: devices.ultrasound.reverberation_decay must be >= 0 and <= 1, got 1.5");
  EXPECT_NE(error("[devices.ultrasound]\nfollow_tip = 1\n")
                .find("x.toml:16: devices.ultrasound.follow_tip"),
            std::string::npos);
  EXPECT_NE(
      error("[devices.ultrasound]\npixels = 1\n").find("unknown key 'devices.ultrasound.pixels'"),
      std::string::npos);
  const std::string e =
      parse_scenario(
          "[scenario]\nname = \"x\"\n[phantom]\nsize_mm = [6, 6, 5]\n[[phantom.layers]]\n"
          "name = \"gel\"\nthickness_mm = 5\nyoung_modulus_kpa = 25\nechogenicity = -1\n",
          "y.toml")
          .error;
  EXPECT_EQ(e, "y.toml:9: phantom.layers[0].echogenicity must be >= 0 and <= 10, got -1");
}

using test_support::AcusRun;

AcusRun acus(const std::string& args) {
  // per process: ctest runs the tests of this file in parallel
  const fs::path dir =
      fs::temp_directory_path() / ("acus_us_run_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return test_support::run_acus(args, dir);
}

TEST(UsCommand, RunsAnInsertionPrintsTheDetectionErrorAndWritesThePng) {
  const fs::path png =
      fs::temp_directory_path() / ("acus_us_" + std::to_string(::getpid()) + ".png");
  fs::remove(png);
  // 1.2 s of seed 004's case 1: the tip enters the gel at 0.6 s (3 mm standoff at 5 mm/s), the
  // plane 0.5 mm behind it at 0.7 s; 31 frames at 25 Hz (t = 0 ... 1.2 s), the first 18 or so
  // in air (the needle does not echo there)
  const AcusRun r = acus("us assets/scenarios/experiment-moreira-case1.toml --seconds 1.2 --out '" +
                         png.string() + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("31 frames in 1.20 s"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("detection error |tip - truth|: mean"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("last frame t = 1.200 s: FOUND"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(png));
  EXPECT_GT(fs::file_size(png), 1000u);
  fs::remove(png);
}

TEST(UsTruthWorld, TheTipComesFromTheKinematicsUntilTheNeedleIsSeenThenFromTheImage) {
  std::string error;
  auto s =
      experiments::load_asset_scenario("assets/scenarios/experiment-moreira-case1.toml", &error);
  ASSERT_TRUE(s) << error;
  const Eigen::Vector3d axis = s->procedure.direction.normalized();
  const double length = s->model.needle.length;
  auto base_at = [&](double advance) {
    const Eigen::Vector3d tip =
        s->procedure.entry_point - axis * s->procedure.standoff + axis * advance;
    return pose_from_z_axis(tip - axis * length, axis);
  };
  auto world = experiments::TruthWorld::create(*s, 3, base_at(0.0), &error);
  ASSERT_TRUE(world) << error;
  guidance::UsTipDetectionParams detection;
  detection.needle_diameter = s->model.needle.outer_diameter;
  world->use_ultrasound(s->ultrasound, detection);
  // at t = 0 the tip is 3 mm above the gel: not imaged, so the robot's kinematic tip
  guidance::Measurements m = world->measurements();
  ASSERT_TRUE(m.tip);
  EXPECT_LT((m.tip->position - base_at(0.0) * Eigen::Vector3d(0, 0, length)).norm(), 1e-12);
  // 1 s at 5 mm/s: in the gel from 0.6 s, seen from about 0.7 s (the plane 0.5 mm behind)
  const double h = world->time_step();
  double advance = 0.0;
  while (world->time() < 1.0 - 1e-9) {
    advance += s->procedure.insertion_speed * h;
    ASSERT_TRUE(world->step(base_at(advance)));
  }
  m = world->measurements();
  ASSERT_TRUE(m.tip);
  const guidance::UsTipErrorStats* us = world->ultrasound_errors();
  ASSERT_NE(us, nullptr);
  EXPECT_EQ(us->frames, 26);     // t = 0, 0.04, ..., 1.0
  EXPECT_GE(us->found, 5);       // from ~0.7 s on
  EXPECT_GE(us->not_found, 15);  // in air
  // the detected tip against the truth: the in-plane error (< 0.2 mm, us_tip_detection_test)
  // and the placement noise along the axis (0.2 mm std): well within 1 mm
  EXPECT_LT((m.tip->position - world->truth().needle_tip).norm(), 1e-3);
  EXPECT_LT(us->max, 1e-3);
  EXPECT_GT(m.tip->direction.dot(axis), 0.99);
}

TEST(UsCommand, BadArgumentsExitWithTwoAndAMessage) {
  AcusRun r = acus("us assets/scenarios/default.toml --out x.nrrd");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--out must be a .png file"), std::string::npos) << r.err;
  const fs::path bad =
      fs::temp_directory_path() / ("acus_us_bad_" + std::to_string(::getpid()) + ".toml");
  std::ofstream(bad) << kBase << "[devices.ultrasound]\nnoise_gray = -3\n";
  r = acus("us '" + bad.string() + "'");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find(bad.filename().string() + ":16: devices.ultrasound.noise_gray must be >= 0"),
            std::string::npos)
      << r.err;
  fs::remove(bad);
}

}  // namespace
}  // namespace acus::app

// The simulated CT from the scenario and the command line (issue 8): [devices.ct] keys, the
// layers' `hu`, and `acus ct` with its outputs and its bad-input messages.

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "app/scenario.h"
#include "devices/ct_export.h"
#include "tests/app/run_acus.h"

namespace acus::app {
namespace {

namespace fs = std::filesystem;

// A valid scenario of fourteen lines; cases append from line 15 on.
const std::string kBase = R"([scenario]
name = "x"
[phantom]
size_mm = [60, 60, 50]
[[phantom.layers]]
name = "gel"
thickness_mm = 30
young_modulus_kpa = 25
hu = 35
[[phantom.layers]]
)" + std::string(R"(name = "bone"
thickness_mm = 20
young_modulus_kpa = 1000
rigid = true
)");

TEST(CtScenario, LayersGetTheirHuOrTheDefaultAndDevicesCtIsReadInSi) {
  const ScenarioLoad plain = parse_scenario(kBase, "x.toml");
  ASSERT_TRUE(plain.ok()) << plain.error;
  EXPECT_EQ(plain.scenario->ct.layer_hu, (std::vector<double>{35.0, 1000.0}));  // bone default
  EXPECT_EQ(plain.scenario->ct.holders.size(), 3u);  // one per default EM reference
  EXPECT_EQ(plain.scenario->ct.holders[0].markers.size(), 6u);
  EXPECT_DOUBLE_EQ(plain.scenario->ct.voxel_size, 0.46e-3);

  const ScenarioLoad r = parse_scenario(kBase + R"([devices.ct]
voxel_mm = 0.5
roi_min_mm = [-40, -40, -60]
roi_max_mm = [40, 40, 20]
frame_origin_mm = [1, 2, 3]
frame_rpy_deg = [0, 0, 90]
noise_hu = 5
psf_mm = 0.2
seed = 9
markers_mm = [[10, 0, 0], [20, 0, 0], [10, 10, 5]]
)", "x.toml");
  ASSERT_TRUE(r.ok()) << r.error;
  const devices::CtScannerParams& ct = r.scenario->ct;
  EXPECT_DOUBLE_EQ(ct.voxel_size, 0.5e-3);
  EXPECT_TRUE(ct.roi_min->isApprox(Eigen::Vector3d(-0.04, -0.04, -0.06)));
  EXPECT_TRUE(ct.frame.translation().isApprox(Eigen::Vector3d(1e-3, 2e-3, 3e-3)));
  EXPECT_TRUE((ct.frame.linear() * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitY()));
  EXPECT_DOUBLE_EQ(ct.noise_sigma, 5.0);
  EXPECT_DOUBLE_EQ(ct.psf_sigma, 0.2e-3);
  EXPECT_EQ(ct.seed, 9u);
  ASSERT_EQ(ct.holders.size(), 3u);
  ASSERT_EQ(ct.holders[1].markers.size(), 3u);
  EXPECT_TRUE(ct.holders[1].markers[2].isApprox(Eigen::Vector3d(0.01, 0.01, 0.005)));
}

TEST(CtScenario, BadKeysNameTheFileLineAndKey) {
  auto error = [](const std::string& extra) {
    const ScenarioLoad r = parse_scenario(kBase + extra, "x.toml");
    EXPECT_FALSE(r.ok());
    return r.error;
  };
  EXPECT_EQ(error("[devices.ct]\nvoxel_mm = 0\n"),
            "x.toml:16: devices.ct.voxel_mm must be >= 0.05 and <= 10, got 0");
  EXPECT_EQ(error("[devices.ct]\nroi_min_mm = [0, 0, 0]\nroi_max_mm = [1, 1, 0]\n"),
            "x.toml:17: devices.ct.roi_max_mm must be > roi_min_mm in every coordinate");
  EXPECT_NE(error("[devices.ct]\nmarkers_mm = [[1, 2, 3], [4, 5], [6, 7, 8]]\n")
                .find("x.toml:16: devices.ct.markers_mm[1] must be an array of 3 numbers"),
            std::string::npos);
  EXPECT_EQ(error("[devices.ct]\nmarkers_mm = [[1, 2, 3], [4, 5, 6]]\n"),
            "x.toml:16: devices.ct.markers_mm must have at least 3 entries, got 2");
  EXPECT_NE(error("[devices.ct]\nvoxels = 1\n").find("unknown key 'devices.ct.voxels'"),
            std::string::npos);
  const std::string hu = parse_scenario(
      "[scenario]\nname = \"x\"\n[phantom]\nsize_mm = [6, 6, 5]\n[[phantom.layers]]\n"
      "name = \"gel\"\nthickness_mm = 5\nyoung_modulus_kpa = 25\nhu = -2000\n", "y.toml").error;
  EXPECT_EQ(hu, "y.toml:9: phantom.layers[0].hu must be >= -1000 and <= 30000, got -2000");
}

using test_support::AcusRun;

AcusRun acus(const std::string& args) {
  // per process: ctest runs the tests of this file in parallel
  const fs::path dir =
      fs::temp_directory_path() / ("acus_ct_run_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return test_support::run_acus(args, dir);
}

TEST(CtCommand, WritesANrrdAndADicomSeriesOfTheScenario) {
  const fs::path dir = fs::temp_directory_path() / ("acus_ct_command_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string nrrd = (dir / "scan.nrrd").string();
  AcusRun r = acus("ct assets/scenarios/spine-block.toml --voxel-mm 1 --out '" + nrrd + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("NRRD"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("100% done"), std::string::npos) << r.err;  // progress lines
  const devices::CtVolumeLoad v = devices::read_nrrd(nrrd);
  ASSERT_TRUE(v.volume) << v.error;
  EXPECT_DOUBLE_EQ(v.volume->spacing.x(), 1e-3);
  // the soft tissue (default 40 HU) at the phantom's centre 10 mm deep; the bone is 1000 HU
  const Eigen::Vector3d at = (Eigen::Vector3d(0, 0, -0.01) - v.volume->origin) / 1e-3;
  const int16_t centre = v.volume->at(static_cast<int>(std::lround(at.x())),
                                      static_cast<int>(std::lround(at.y())),
                                      static_cast<int>(std::lround(at.z())));
  EXPECT_NEAR(centre, 40, 5 * 20);

  const std::string series = (dir / "series").string() + "/";
  r = acus("ct assets/scenarios/spine-block.toml --voxel-mm 1.5 --out '" + series + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  const devices::CtVolumeLoad d = devices::read_dicom_series(series);
  ASSERT_TRUE(d.volume) << d.error;
  EXPECT_DOUBLE_EQ(d.volume->spacing.z(), 1.5e-3);
  fs::remove_all(dir);
}

TEST(CtCommand, BadArgumentsExitWithTwoAndAMessage) {
  AcusRun r = acus("ct assets/scenarios/default.toml --out scan.png");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--out must be a .nrrd file or a directory"), std::string::npos) << r.err;
  r = acus("ct assets/scenarios/default.toml --out /tmp/x.nrrd --voxel-mm 0");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--voxel-mm must be in [0.05, 10], got 0"), std::string::npos) << r.err;
  r = acus("ct no/such.toml --out /tmp/x.nrrd");
  EXPECT_EQ(r.code, 2);
  r = acus("ct assets/scenarios/default.toml");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--out"), std::string::npos) << r.err;
  // a scenario with a bad [devices.ct] key: the file and the line
  const fs::path bad = fs::temp_directory_path() / ("acus_ct_bad_" + std::to_string(::getpid()) + ".toml");
  std::ofstream(bad) << kBase << "[devices.ct]\nnoise_hu = -3\n";
  r = acus("ct '" + bad.string() + "' --out /tmp/x.nrrd");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find(bad.filename().string() + ":16: devices.ct.noise_hu must be >= 0"),
            std::string::npos)
      << r.err;
  // a region of interest too large for the voxel size
  std::ofstream(bad, std::ios::trunc)
      << kBase << "[devices.ct]\nvoxel_mm = 0.05\nroi_min_mm = [-500, -500, -500]\nroi_max_mm = [500, 500, 500]\n";
  r = acus("ct '" + bad.string() + "' --out /tmp/x.nrrd");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("more than the limit"), std::string::npos) << r.err;
  fs::remove(bad);
}

}  // namespace
}  // namespace acus::app

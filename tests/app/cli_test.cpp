// End-to-end tests of the `acus` command line: exit codes, messages, reports.

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "tests/app/run_acus.h"

namespace {

namespace fs = std::filesystem;

using Result = acus::test_support::AcusRun;
using acus::test_support::slurp;

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("acus_cli_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  Result run(const std::string& args) { return acus::test_support::run_acus(args, dir_); }

  fs::path write(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / name;
    std::ofstream(p) << text;
    return p;
  }

  fs::path dir_;
};

TEST_F(Cli, HelpListsEverySubcommand) {
  const Result r = run("--help");
  EXPECT_EQ(r.code, 0);
  for (const char* sub : {"gui", "run", "screenshot", "bench"}) {
    EXPECT_NE(r.out.find(sub), std::string::npos) << sub;
  }
}

TEST_F(Cli, EverySubcommandHasHelp) {
  for (const char* sub : {"gui", "run", "screenshot", "bench"}) {
    const Result r = run(std::string(sub) + " --help");
    EXPECT_EQ(r.code, 0) << sub;
    EXPECT_NE(r.out.find("Usage"), std::string::npos) << sub;
  }
  EXPECT_NE(run("screenshot --help").out.find("--out"), std::string::npos);
  EXPECT_NE(run("bench --help").out.find("--steps"), std::string::npos);
  EXPECT_NE(run("run --help").out.find("--report"), std::string::npos);
}

TEST_F(Cli, BadArgumentsExitWithTwo) {
  Result r = run("frobnicate");
  EXPECT_EQ(r.code, 2);
  r = run("screenshot assets/scenarios/default.toml");  // --out missing
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--out"), std::string::npos) << r.err;
  r = run("run no/such/file.toml");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("no/such/file.toml"), std::string::npos) << r.err;
  r = run("bench assets/scenarios/default.toml --steps 0");
  EXPECT_EQ(r.code, 2);
  r = run("screenshot assets/scenarios/default.toml --out x.png --width 10");
  EXPECT_EQ(r.code, 2);
  r = run("screenshot assets/scenarios/default.toml --out x.png --view sideways");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--view"), std::string::npos) << r.err;
  r = run("screenshot assets/scenarios/default.toml --out x.png --cut diagonal");
  EXPECT_EQ(r.code, 2);
  r = run("screenshot assets/scenarios/default.toml --out x.png --device-thread");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--device-thread needs a scenario with [teleop]"), std::string::npos) << r.err;
}

// the window's way offscreen: the device thread's statistics are printed (counts exist; no
// timing is checked)
TEST_F(Cli, ScreenshotWithTheDeviceThreadPrintsItsPeriod) {
  const fs::path a = dir_ / "d.png";
  const Result r = run("screenshot assets/scenarios/teleop-training.toml --device-thread --seconds 0.2 "
                       "--width 320 --height 200 --out '" + a.string() + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("device thread"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("p99.9"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(a));
}

// the OpenIGTLink server of `acus run` (issue 8 item 6): a bad address or port exits with 2,
// an ephemeral port serves and says where
TEST_F(Cli, RunServesOpenIgtLinkAndRefusesBadAddresses) {
  EXPECT_NE(run("run --help").out.find("--igtl-bind"), std::string::npos);
  const std::string small = write("small.toml", R"([scenario]
name = "small"
[phantom]
size_mm = [20, 20, 20]
[phantom.generator]
element_size_mm = 5
refined_size_mm = 5
depth_size_mm = 5
[[phantom.layers]]
name = "gel"
thickness_mm = 20
young_modulus_kpa = 25
)").string();
  Result r = run("run '" + small + "' --seconds 0.01 --igtl 0 --igtl-bind 300.1.1.1");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--igtl-bind: '300.1.1.1' is not an IPv4 address"), std::string::npos) << r.err;
  r = run("run '" + small + "' --igtl 70000");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--igtl"), std::string::npos) << r.err;
  r = run("run '" + small + "' --seconds 0.02 --igtl 0");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("acus: igtl: listening on 127.0.0.1:"), std::string::npos) << r.err;
}

// a preset view and a cut plane chosen on the command line give another picture
TEST_F(Cli, ScreenshotTakesAViewAndACutPlane) {
  const fs::path a = dir_ / "a.png", b = dir_ / "b.png";
  Result r = run("screenshot assets/scenarios/default.toml --width 320 --height 200 --out '" +
                 a.string() + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  r = run("screenshot assets/scenarios/default.toml --width 320 --height 200 --view top --cut off "
          "--out '" + b.string() + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  ASSERT_TRUE(fs::exists(a));
  ASSERT_TRUE(fs::exists(b));
  EXPECT_NE(slurp(a), slurp(b));
}

TEST_F(Cli, BadScenarioFileExitsWithTwoAndNamesFileLineAndKey) {
  const fs::path bad = write("bad.toml",
                             "[scenario]\nname = \"x\"\n\n[phantom]\nsize_mm = [60, 60, 50]\n"
                             "[[phantom.layers]]\nname = \"a\"\nthickness_mm = 50\n"
                             "young_modulus_kpa = -3\n");
  for (const char* sub : {"run", "bench", "gui"}) {
    const Result r = run(std::string(sub) + " '" + bad.string() + "'");
    EXPECT_EQ(r.code, 2) << sub;
    EXPECT_NE(r.err.find(bad.string() + ":9:"), std::string::npos) << sub << ": " << r.err;
    EXPECT_NE(r.err.find("young_modulus_kpa"), std::string::npos) << sub << ": " << r.err;
  }
}

TEST_F(Cli, RunWritesAReportWithTheProcedure) {
  const fs::path report = dir_ / "report.json";
  const Result r = run("run assets/scenarios/default.toml --seconds 1 --report '" +
                       report.string() + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(slurp(report));
  EXPECT_NEAR(j["simulated_s"].get<double>(), 1.0, 1e-9);
  EXPECT_EQ(j["steps"].get<int>(), 100);  // default time step 10 ms
  EXPECT_GT(j["model"]["nodes"].get<int>(), 100);
  EXPECT_GT(j["model"]["tetrahedra"].get<int>(), 100);
  // the default procedure starts 10 mm above the entry at 5 mm/s: after 1 s the tip is 5 mm
  // short of the surface, so the insertion depth is still zero
  EXPECT_NEAR(j["insertion_depth_mm"].get<double>(), 0.0, 1e-9);
  // the needle is an elastic beam hanging from its base: it sags by micrometres
  EXPECT_NEAR(j["needle_tip_mm"][2].get<double>(), 5.0, 1e-3);
  EXPECT_TRUE(j["timing"].contains("step_median_ms"));
  ASSERT_EQ(j["tip_trajectory"].size(), 100u);
  EXPECT_NEAR(j["tip_trajectory"][99]["tip_m"][2].get<double>(), 0.005, 1e-6);
  ASSERT_EQ(j["base_force"].size(), 100u);
  EXPECT_EQ(j["base_force"][99]["force_n"][2].get<double>(), 0.0);  // not touching yet
  EXPECT_TRUE(j["events"].empty());
}

TEST_F(Cli, WholeProcedureReachesTheTargetDepth) {
  const fs::path report = dir_ / "report.json";
  const Result r = run("run assets/scenarios/default.toml --report '" + report.string() + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(slurp(report));
  // (10 mm standoff + 40 mm depth) / 5 mm/s = 10 s
  EXPECT_NEAR(j["simulated_s"].get<double>(), 10.0, 1e-9);
  // the tip's depth: the base went 40 mm in, the needle gives by a few micrometres
  EXPECT_NEAR(j["insertion_depth_mm"].get<double>(), 40.0, 0.05);
  // tracked distance to the target at 40 mm depth: the bevel tip bends the path towards its
  // point (+x of the tip frame) by a few millimetres over 40 mm (unsteered), plus the EM noise
  EXPECT_LT(j["tracked_tip_target_distance_mm"].get<double>(), 5.0);
  EXPECT_GT(j["needle_tip_mm"][0].get<double>(), 0.5) << "towards the bevel's point";
  // both gelatin layers punctured, in order, the second at its 20 mm interface (rest depth)
  std::vector<std::string> punctured;
  for (const auto& e : j["events"]) {
    if (e["kind"] == "puncture") {
      punctured.push_back(e["layer"].get<std::string>());
      if (punctured.size() == 2) {
        EXPECT_NEAR(e["material_depth_m"].get<double>(), 0.02, 0.005);
      }
    }
  }
  EXPECT_EQ(punctured, (std::vector<std::string>{"gelatin 25 kPa", "gelatin 90 kPa"}));
  // the tissue pushes back on the needle while it goes in (cutting and friction)
  const auto& last = j["base_force"].back()["force_n"];
  EXPECT_GT(last[2].get<double>(), 0.5);
  EXPECT_EQ(j["base_force"].size(), j["tip_trajectory"].size());
}

// A 50 mm column (nu = 0, fixed at its base) settling under its own weight: the probes follow
// u(z) = rho g (z^2 - H^2) / (2E) and sigma_zz = rho g z (1D closed form).
const char* kColumn = R"([scenario]
name = "column under gravity"
[simulation]
mode = "static"
[phantom]
size_mm = [20, 20, 50]
[phantom.generator]
element_size_mm = 5
refined_size_mm = 5
depth_size_mm = 2.5
[[phantom.layers]]
name = "gel"
thickness_mm = 50
young_modulus_kpa = 10
poisson_ratio = 0.0
density_kg_m3 = 1000
[[probes]]
name = "top"
position_mm = [0, 0, 0]
[[probes]]
name = "mid"
position_mm = [1, 2, -23.75]
)";

TEST_F(Cli, ProbesReportTheClosedFormOfAColumnUnderGravity) {
  const fs::path scenario = write("column.toml", kColumn);
  const fs::path report = dir_ / "r.json";
  const Result r = run("run '" + scenario.string() + "' --seconds 0.05 --report '" +
                       report.string() + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(slurp(report));
  ASSERT_EQ(j["probes"].size(), 2u);
  const double rho_g = 1000 * 9.81, e = 1e4, h = 0.05;
  auto u = [&](double z) { return rho_g * (z * z - h * h) / (2 * e); };
  EXPECT_EQ(j["probes"][0]["name"], "top");
  EXPECT_NEAR(j["probes"][0]["displacement_m"][2].get<double>(), u(0.0), 0.01 * std::abs(u(0.0)));
  EXPECT_NEAR(j["probes"][1]["displacement_m"][2].get<double>(), u(-0.02375),
              0.01 * std::abs(u(-0.02375)));
  // uniaxial: von Mises = |sigma_zz| = rho g |z|; the probe sits mid-way through a 2.5 mm layer
  // of elements, whose centroids lie within 0.7 mm of it (3%)
  EXPECT_NEAR(j["probes"][1]["von_mises_pa"].get<double>(), rho_g * 0.02375,
              0.04 * rho_g * 0.02375);
  EXPECT_EQ(j["solver"]["paused"], false);
}

TEST_F(Cli, ProbeOutsideTheMeshIsABadFile) {
  std::string text = kColumn;
  text.replace(text.find("[1, 2, -23.75]"), 14, "[1, 2, -55]");
  const fs::path scenario = write("outside.toml", text);
  const Result r = run("run '" + scenario.string() + "'");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find(scenario.string() + ":21: probes[1]: probe 'mid' at [1, 2, -55] mm lies "
                                            "outside the mesh"),
            std::string::npos)
      << r.err;
}

TEST_F(Cli, MeshWritesVtuAndAMshThatAScenarioCanImportAgain) {
  const fs::path vtu = dir_ / "state.vtu", msh = dir_ / "rest.msh";
  Result r = run("mesh assets/scenarios/default.toml --seconds 0.1 --out '" + vtu.string() + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string text = slurp(vtu);
  EXPECT_NE(text.find("NumberOfPoints=\"4046\" NumberOfCells=\"19968\""), std::string::npos);
  EXPECT_NE(text.find("Name=\"von_mises\""), std::string::npos);
  EXPECT_NE(text.find("Name=\"layer\""), std::string::npos);
  r = run("mesh assets/scenarios/default.toml --out '" + msh.string() + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  // the exported mesh (in metres) drives a scenario: same layers by name, same counts
  const fs::path scenario = write("reimport.toml", R"([scenario]
name = "re-imported default mesh"
[phantom]
mesh = "rest.msh"
mesh_unit = "m"
[[phantom.layers]]
name = "gelatin 25 kPa"
young_modulus_kpa = 25
[[phantom.layers]]
name = "gelatin 90 kPa"
young_modulus_kpa = 90
)");
  const fs::path report = dir_ / "r.json";
  r = run("run '" + scenario.string() + "' --seconds 0.05 --report '" + report.string() + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(slurp(report));
  EXPECT_EQ(j["model"]["nodes"].get<int>(), 4046);
  EXPECT_EQ(j["model"]["tetrahedra"].get<int>(), 19968);
  EXPECT_EQ(run("mesh assets/scenarios/default.toml --out x.obj").code, 2);
}

TEST_F(Cli, BrokenMeshFileIsABadFileNamingTheMeshLine) {
  const fs::path mesh = write("broken.msh", "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n4\n"
                                            "1 0 0 0\n2 1 0 0\n");
  const fs::path scenario = write("broken.toml", R"([scenario]
name = "broken mesh"
[phantom]
mesh = "broken.msh"
[[phantom.layers]]
name = "gel"
young_modulus_kpa = 25
)");
  const Result r = run("run '" + scenario.string() + "'");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find(mesh.string() + ":"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("end of file"), std::string::npos) << r.err;
}

TEST_F(Cli, GuiWithoutADisplayFallsBackToOffscreenAndSaysSo) {
  const std::string cmd = std::string("cd '") + dir_.string() + "' && env -u DISPLAY -u " +
                          "WAYLAND_DISPLAY '" + ACUS_BINARY + "' gui '" + ACUS_SOURCE_DIR +
                          "/assets/scenarios/default.toml' >out.txt 2>err.txt";
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << slurp(dir_ / "err.txt");
  EXPECT_NE(slurp(dir_ / "err.txt").find("no display"), std::string::npos);
  EXPECT_TRUE(fs::exists(dir_ / "acus-gui.png"));
  EXPECT_GT(fs::file_size(dir_ / "acus-gui.png"), 10000u);
}

TEST_F(Cli, BenchPrintsJson) {
  const Result r = run("bench assets/scenarios/default.toml --steps 5 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["steps"].get<int>(), 5);
  EXPECT_GT(j["nodes"].get<int>(), 0);
  EXPECT_EQ(j["dofs"].get<int>(), 3 * j["nodes"].get<int>());
  EXPECT_GT(j["elements"].get<int>(), 0);
  EXPECT_EQ(j["threads"].get<int>(), 2);  // [simulation] threads' default
  ASSERT_FALSE(j["stages"].empty());
  for (const auto& [name, st] : j["stages"].items()) {
    EXPECT_LE(st["min_ms"].get<double>(), st["mean_ms"].get<double>()) << name;
    EXPECT_LE(st["mean_ms"].get<double>(), st["max_ms"].get<double>()) << name;
  }
  EXPECT_GT(j["total"]["hz"].get<double>(), 0.0);
  EXPECT_FALSE(j.contains("frame"));
  const Result f = run("bench assets/scenarios/default.toml --steps 2 --frames 3 --width 320 "
                       "--height 240 --json");
  ASSERT_EQ(f.code, 0) << f.err;
  const auto jf = nlohmann::json::parse(f.out);
  EXPECT_EQ(jf["frame"]["width"].get<int>(), 320);
  EXPECT_EQ(jf["frame"]["frames"].get<int>(), 2);  // the first frame (buffer upload) is dropped
  EXPECT_GT(jf["frame"]["median_ms"].get<double>(), 0.0);
  EXPECT_GE(j["total"]["p99_ms"].get<double>(), j["total"]["median_ms"].get<double>());
}

}  // namespace

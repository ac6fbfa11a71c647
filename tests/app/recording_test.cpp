// Session recordings (app/recording.h): exact round trip of every field, and every kind of bad
// file refused with a message naming the file and the record; `acus replay` answers them with
// exit code 2.

#include "app/recording.h"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "devices/crc32.h"

namespace acus::app {
namespace {

namespace fs = std::filesystem;

RecordingHeader header() {
  RecordingHeader h;
  h.acus_version = "acus test";
  h.scenario_path = "assets/scenarios/x.toml";
  h.scenario_text = "[scenario]\nname = \"x\"\n";
  h.robot = "needle-driver";
  h.operator_kind = "scripted";
  h.device_period = 1e-3;
  h.time_step = 0.01;
  h.joint_count = 2;
  return h;
}

TickRecord tick(int64_t n) {
  TickRecord t;
  t.tick = n;
  t.time = 1e-3 * static_cast<double>(n);
  t.master.time = t.time;
  t.master.pose.translation() = Eigen::Vector3d(0.1, -1e-300, 1.0 / 3.0);
  t.master.pose.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
  t.master.grasp = 0.0125;
  t.master.buttons.pedal = true;
  t.master.buttons.reinit = n % 2 == 0;
  t.master_force = Eigen::Vector3d(-0.0, 1.5, -2.25);
  t.safety_state = 2;
  t.flags = 0x0003;
  t.tool.translation() = Eigen::Vector3d(0, 0, 0.0123456789012345678);
  t.joints = {0.0123456789012345678, -3.0};
  t.environment_force = Eigen::Vector3d(0.1, 0.2, 0.3);
  t.has_ft = true;
  t.ft << 1, 2, 3, 4e-3, 5e-3, 6e-3;
  return t;
}

StepRecord step(int64_t k) {
  StepRecord s;
  s.step = k;
  s.time = 0.01 * static_cast<double>(k);
  s.tip = Eigen::Vector3d(1e-3, 2e-3, -0.1 * static_cast<double>(k));
  s.base_force = Eigen::Vector3d(0.5, 0, -1);
  s.base_torque = Eigen::Vector3d(1e-4, 0, 0);
  s.insertion_depth = 0.02;
  s.tip_layer = 1;
  s.has_em = true;
  s.em_tip = Eigen::Vector3d(1, 2, 3);
  return s;
}

// preamble, header, 20 ticks with a step after each 10 and an event, end
std::vector<uint8_t> good_file(std::vector<size_t>* record_offsets = nullptr) {
  std::vector<uint8_t> b = encode_preamble();
  auto add = [&](RecordType t, const std::vector<uint8_t>& payload) {
    if (record_offsets) record_offsets->push_back(b.size());
    const auto r = encode_record(t, payload);
    b.insert(b.end(), r.begin(), r.end());
  };
  add(RecordType::kHeader, encode_header(header()));
  for (int n = 1; n <= 20; ++n) {
    add(RecordType::kTick, encode_tick(tick(n)));
    if (n % 10 == 0) add(RecordType::kStep, encode_step(step(n / 10)));
  }
  EndRecord end;
  end.ticks = 20;
  end.steps = 2;
  end.score.valid = true;
  end.score.peak_force = 1.25;
  add(RecordType::kEnd, encode_end(end));
  return b;
}

std::string error_of(const std::vector<uint8_t>& b) {
  const RecordingLoad r = parse_recording(b, "s.acrec");
  EXPECT_FALSE(r.ok());
  return r.error;
}

TEST(Recording, WriterAndReaderRoundTripEveryFieldExactly) {
  const fs::path p = fs::temp_directory_path() / ("acus_rec_" + std::to_string(::getpid()));
  std::string error;
  {
    auto w = RecordingWriter::open(p.string(), header(), &error);
    ASSERT_TRUE(w) << error;
    for (int n = 1; n <= 10; ++n) w->tick(tick(n));
    w->step(step(1));
    sim::SimEvent e;
    e.t_s = 0.01;
    e.kind = "puncture";
    e.layer = 0;
    e.layer_name = "gel";
    e.depth_m = 0.002;
    e.material_depth_m = 0.0;
    e.rupture = true;
    w->event(e);
    SessionScore sc;
    sc.valid = true;
    sc.targeting_error = 0.1 + 0.2;
    sc.time = 1.0 / 3.0;
    sc.steps = 1;
    ASSERT_TRUE(w->finish(sc, &error)) << error;
  }
  const RecordingLoad load = read_recording(p.string());
  fs::remove(p);
  ASSERT_TRUE(load.ok()) << load.error;
  const Recording& r = *load.recording;
  EXPECT_EQ(r.header.scenario_text, header().scenario_text);
  EXPECT_EQ(r.header.robot, "needle-driver");
  EXPECT_EQ(r.header.joint_count, 2u);
  ASSERT_EQ(r.ticks.size(), 10u);
  const TickRecord want = tick(7);
  const TickRecord& got = r.ticks[6];
  EXPECT_EQ(got.tick, 7);
  EXPECT_EQ(got.time, want.time);
  EXPECT_EQ(got.master.pose.translation(), want.master.pose.translation());  // bit for bit
  // the rotation goes through a quaternion: equal to rounding
  EXPECT_LT((got.master.pose.linear() - want.master.pose.linear()).norm(), 1e-15);
  EXPECT_EQ(got.master.grasp, want.master.grasp);
  EXPECT_TRUE(got.master.buttons.pedal);
  EXPECT_FALSE(got.master.buttons.reinit);
  EXPECT_TRUE(r.ticks[7].master.buttons.reinit);
  EXPECT_EQ(got.master_force, want.master_force);
  EXPECT_TRUE(std::signbit(got.master_force.x()));  // -0.0 survives
  EXPECT_EQ(got.safety_state, 2);
  EXPECT_EQ(got.flags, 3);
  EXPECT_EQ(got.joints, want.joints);
  EXPECT_EQ(got.ft, want.ft);
  ASSERT_EQ(r.steps.size(), 1u);
  EXPECT_EQ(r.steps[0].tip, step(1).tip);
  EXPECT_EQ(r.steps[0].tip_layer, 1);
  ASSERT_EQ(r.events.size(), 1u);
  EXPECT_EQ(r.events[0].kind, "puncture");
  EXPECT_EQ(r.events[0].layer_name, "gel");
  EXPECT_TRUE(r.events[0].rupture);
  EXPECT_EQ(r.end.ticks, 10);
  EXPECT_EQ(r.end.score.targeting_error, 0.1 + 0.2);
  EXPECT_EQ(r.end.score.time, 1.0 / 3.0);
}

TEST(Recording, SizesOfTheRecordsAreTheDocumentedOnes) {
  // devices/README.md, "Session recordings": tick 238 + 8·joints, step 181 bytes of payload
  EXPECT_EQ(encode_tick(tick(1)).size(), 238u + 16u);
  EXPECT_EQ(encode_step(step(1)).size(), 181u);
  EXPECT_EQ(encode_end(EndRecord{}).size(), 81u);
  EXPECT_EQ(encode_preamble().size(), 16u);
  EXPECT_EQ(encode_record(RecordType::kTick, encode_tick(tick(1))).size(), 254u + 12u);
  const auto b = good_file();
  EXPECT_TRUE(parse_recording(b, "s.acrec").ok()) << parse_recording(b, "s.acrec").error;
}

TEST(Recording, TruncatedAnywhereIsRefusedNamingTheRecord) {
  std::vector<size_t> at;
  const auto b = good_file(&at);
  // record 0 header, 1..10 ticks, 11 step, 12..21 ticks, 22 step, 23 end
  ASSERT_EQ(at.size(), 24u);
  std::vector<uint8_t> cut(b.begin(), b.begin() + static_cast<long>(at[5] + 100));
  EXPECT_EQ(error_of(cut), "s.acrec: record 5 (byte " + std::to_string(at[5]) +
                               "), tick: truncated: the record needs 266 bytes, 100 are left");
  cut.assign(b.begin(), b.begin() + static_cast<long>(at[23]));  // no end record
  EXPECT_EQ(error_of(cut), "s.acrec: truncated: no end record after record 22 (the session did "
                           "not finish writing it)");
  cut.assign(b.begin(), b.begin() + static_cast<long>(at[7] + 5));
  EXPECT_EQ(error_of(cut), "s.acrec: record 7 (byte " + std::to_string(at[7]) +
                               "): truncated: 5 bytes left, a record needs at least 12");
  cut.assign(b.begin(), b.begin() + 10);
  EXPECT_EQ(error_of(cut), "s.acrec: not an Acus session recording (it does not start with "
                           "\"ACRECORD\")");
  // every cut is refused, none crashes
  for (size_t n = 0; n < b.size(); ++n) {
    EXPECT_FALSE(parse_recording(std::span(b.data(), n), "s.acrec").ok()) << n;
  }
}

TEST(Recording, CorruptBytesAreCaughtByTheChecksum) {
  std::vector<size_t> at;
  auto b = good_file(&at);
  b[at[3] + 40] ^= 0x10;  // inside tick 3's payload
  const std::string e = error_of(b);
  EXPECT_EQ(e.rfind("s.acrec: record 3 (byte " + std::to_string(at[3]) + "), tick: bad CRC (stored 0x", 0), 0u) << e;
  // flipping any single byte is caught
  const auto good = good_file();
  for (size_t i = 0; i < good.size(); ++i) {
    auto d = good;
    d[i] ^= 0x01;
    EXPECT_FALSE(parse_recording(d, "s.acrec").ok()) << "byte " << i;
  }
}

TEST(Recording, WellFramedButInvalidRecordsNameTheField) {
  const auto pre = encode_preamble();
  auto file = [&](std::vector<std::vector<uint8_t>> records) {
    std::vector<uint8_t> b = pre;
    for (const auto& r : records) b.insert(b.end(), r.begin(), r.end());
    return b;
  };
  const auto hdr = encode_record(RecordType::kHeader, encode_header(header()));
  const size_t t1 = pre.size() + hdr.size();  // byte of record 1
  TickRecord nan = tick(1);
  nan.master.pose.translation().y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(error_of(file({hdr, encode_record(RecordType::kTick, encode_tick(nan))})),
            "s.acrec: record 1 (byte " + std::to_string(t1) + "), tick: field 'master.pose' is not finite");
  TickRecord gap = tick(3);
  EXPECT_EQ(error_of(file({hdr, encode_record(RecordType::kTick, encode_tick(tick(1))),
                           encode_record(RecordType::kTick, encode_tick(gap))})),
            "s.acrec: record 2 (byte " + std::to_string(t1 + 266) +
                "), tick: tick 3 where tick 2 was expected (ticks are consecutive)");
  TickRecord three = tick(1);
  three.joints.push_back(0.0);
  EXPECT_EQ(error_of(file({hdr, encode_record(RecordType::kTick, encode_tick(three))})),
            "s.acrec: record 1 (byte " + std::to_string(t1) + "), tick: 3 joints, the header says 2");
  auto short_tick = encode_tick(tick(1));
  short_tick.resize(100);
  EXPECT_EQ(error_of(file({hdr, encode_record(RecordType::kTick, short_tick)})),
            "s.acrec: record 1 (byte " + std::to_string(t1) +
                "), tick: payload too short at field 'master_force' (100 bytes)");
  auto long_step = encode_step(step(1));
  long_step.push_back(0);
  EXPECT_EQ(error_of(file({hdr, encode_record(RecordType::kStep, long_step)})),
            "s.acrec: record 1 (byte " + std::to_string(t1) + "), step: step payload has 182 bytes, expected 181");
  EXPECT_EQ(error_of(file({encode_record(RecordType::kTick, encode_tick(tick(1)))})),
            "s.acrec: record 0 (byte 16), tick: the first record must be the header");
  EXPECT_EQ(error_of(file({hdr, encode_record(static_cast<RecordType>(9), {})})),
            "s.acrec: record 1 (byte " + std::to_string(t1) + "), unknown: unknown record type 9");
  const auto end = encode_record(RecordType::kEnd, encode_end(EndRecord{}));
  EXPECT_EQ(error_of(file({hdr, end, end})),
            "s.acrec: record 2 (byte " + std::to_string(t1 + end.size()) + "): data after the end record");
  EndRecord lying;
  lying.ticks = 5;
  EXPECT_EQ(error_of(file({hdr, encode_record(RecordType::kEnd, encode_end(lying))})),
            "s.acrec: end record: 5 ticks announced, the file has 0");
  EXPECT_EQ(error_of(encode_preamble(2)), "s.acrec: recording version 2, this acus reads version 1");
  // a huge size field is refused before anything is allocated
  auto huge = encode_record(RecordType::kTick, encode_tick(tick(1)));
  huge[7] = 0x7F;
  EXPECT_EQ(error_of(file({hdr, huge})),
            "s.acrec: record 1 (byte " + std::to_string(t1) + "), tick: payload size " +
                std::to_string(0x7F000000u + 254u) + " is beyond 64 MiB");
}

// `acus replay` on bad files: exit code 2, one message naming the file and the record.
int run_replay(const std::string& file, std::string* err) {
  const fs::path e = fs::temp_directory_path() / ("acus_replay_err_" + std::to_string(::getpid()));
  const std::string cmd = std::string("cd '") + ACUS_SOURCE_DIR + "' && '" + ACUS_BINARY +
                          "' replay '" + file + "' >/dev/null 2>'" + e.string() + "'";
  const int status = std::system(cmd.c_str());
  std::ifstream in(e);
  std::stringstream s;
  s << in.rdbuf();
  *err = s.str();
  fs::remove(e);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(Recording, ReplayCommandRefusesBadFilesWithExitCode2) {
  const fs::path dir = fs::temp_directory_path() / ("acus_replay_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::vector<size_t> at;
  const auto b = good_file(&at);
  auto write = [&](const std::string& name, std::span<const uint8_t> bytes) {
    const fs::path p = dir / name;
    std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()),
                                             static_cast<std::streamsize>(bytes.size()));
    return p.string();
  };
  std::string err;
  const std::string truncated = write("truncated.acrec", std::span(b.data(), at[12] + 30));
  EXPECT_EQ(run_replay(truncated, &err), 2);
  EXPECT_EQ(err, "acus: " + truncated + ": record 12 (byte " + std::to_string(at[12]) +
                     "), tick: truncated: the record needs 266 bytes, 30 are left\n");
  auto corrupt = b;
  corrupt[at[11] + 20] ^= 0xFF;
  const std::string bad = write("corrupt.acrec", corrupt);
  EXPECT_EQ(run_replay(bad, &err), 2);
  EXPECT_NE(err.find(bad + ": record 11 (byte " + std::to_string(at[11]) + "), step: bad CRC"),
            std::string::npos)
      << err;
  const std::string text = write("text.acrec", std::span(reinterpret_cast<const uint8_t*>("hello\n"), 6));
  EXPECT_EQ(run_replay(text, &err), 2);
  EXPECT_EQ(err, "acus: " + text + ": not an Acus session recording (it does not start with \"ACRECORD\")\n");
  // a well-formed recording whose scenario is not teleoperated: nothing to replay into
  const std::string plain = write("plain.acrec", b);
  EXPECT_EQ(run_replay(plain, &err), 2);
  EXPECT_EQ(err, "acus: " + plain + ": the recorded scenario does not load: "
                 "assets/scenarios/x.toml: missing required key 'phantom'\n");
  EXPECT_EQ(run_replay((dir / "missing.acrec").string(), &err), 2);
  EXPECT_NE(err.find("missing.acrec"), std::string::npos) << err;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace acus::app

namespace acus::app {
namespace {

// Across processes: `acus run --record` then `acus replay`, each in its own process, agree bit
// for bit (the replay's report says identical, and its score equals the run's report's).
TEST(Recording, RunRecordThenReplayInAnotherProcess) {
  const fs::path dir = fs::temp_directory_path() / ("acus_rr_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path scenario = dir / "small.toml";
  std::ofstream(scenario) << R"([scenario]
name = "small teleop"
[simulation]
refactor = "every-step"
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
puncture_force_n = 0.3
[procedure]
standoff_mm = 2
insertion_speed_mm_s = 20
insertion_depth_mm = 8
[teleop]
reaction_delay_ms = 50
)";
  auto sh = [&](const std::string& args) {
    const std::string cmd = std::string("cd '") + ACUS_SOURCE_DIR + "' && '" + ACUS_BINARY + "' " +
                            args + " >'" + (dir / "out").string() + "' 2>&1";
    const int status = std::system(cmd.c_str());
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  };
  const std::string rec = (dir / "s.acrec").string();
  ASSERT_EQ(sh("run '" + scenario.string() + "' --record '" + rec + "' --report '" +
               (dir / "run.json").string() + "'"),
            0);
  ASSERT_EQ(sh("replay '" + rec + "' --report '" + (dir / "replay.json").string() + "'"), 0);
  auto json = [&](const char* name) {
    std::ifstream in(dir / name);
    return nlohmann::json::parse(in);
  };
  const nlohmann::json run = json("run.json"), replay = json("replay.json");
  EXPECT_TRUE(replay["identical"].get<bool>());
  EXPECT_EQ(replay["max_tip_deviation_m"].get<double>(), 0.0);
  EXPECT_EQ(replay["steps"].get<int64_t>(), run["steps"].get<int64_t>());
  EXPECT_GT(run["steps"].get<int64_t>(), 50);
  for (const char* key : {"targeting_error_mm", "peak_force_n", "lateral_tissue_displacement_mm",
                          "time_s"}) {
    EXPECT_EQ(replay["score"][key].get<double>(), run["score"][key].get<double>()) << key;
  }
  EXPECT_GT(run["score"]["peak_force_n"].get<double>(), 0.1);  // the needle went in
  fs::remove_all(dir);
}

}  // namespace
}  // namespace acus::app

#include "app/replay_commands.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "app/run_export.h"
#include "app/scenario.h"
#include "app/session.h"
#include "sim/core/units.h"

namespace acus::app {

std::optional<ReplayResult> replay_recording(const Recording& rec, const std::string& name,
                                             const std::optional<std::string>& scenario_file,
                                             std::string* error, int* exit_code) {
  auto bad = [&](const std::string& what) -> std::optional<ReplayResult> {
    *error = what;
    *exit_code = kExitBadInput;
    return std::nullopt;
  };
  const RecordingHeader& h = rec.header;
  // the scenario carried in the recording (relative files resolve from its original path)
  const ScenarioLoad load = scenario_file ? load_scenario(*scenario_file)
                                          : parse_scenario(h.scenario_text, h.scenario_path);
  if (!load.ok()) {
    return bad(scenario_file ? load.error
                             : name + ": the recorded scenario does not load: " + load.error);
  }
  const Scenario& sc = *load.scenario;
  const std::string where = scenario_file ? *scenario_file : name + " (recorded scenario)";
  if (!sc.teleop.enabled) return bad(where + ": has no [teleop] table: nothing to replay into");
  if (rec.ticks.empty() || rec.steps.empty()) {
    return bad(name + ": the recording has no ticks or no steps: nothing to replay");
  }
  if (rec.ticks.front().tick != 1 || rec.steps.front().step != 1) {
    return bad(name + ": the recording starts at tick " + std::to_string(rec.ticks.front().tick) +
               ", step " + std::to_string(rec.steps.front().step) +
               "; a replay needs it from the session's start (tick 1, step 1)");
  }
  if (std::abs(sc.model.solver.time_step - h.time_step) > 1e-15 ||
      std::abs(1.0 / sc.teleop.device_rate - h.device_period) > 1e-15) {
    return bad(where + ": time step or device rate differ from the recording's (" +
               std::to_string(h.time_step / units::kMs) + " ms, " +
               std::to_string(1.0 / h.device_period) + " Hz)");
  }
  if (sc.teleop.robot != h.robot) {
    return bad(where + ": teleop.robot is '" + sc.teleop.robot + "', the recording's is '" +
               h.robot + "'");
  }
  SessionOptions opt;
  opt.recorded = master_samples(rec);
  std::string why;
  auto session = Session::create(sc, &why, opt);
  if (!session) return bad(why);

  ReplayResult r;
  r.recorded_score = rec.end.score;
  const int64_t first_tick = rec.ticks.front().tick;
  for (const StepRecord& want : rec.steps) {
    session->step();
    const sim::Snapshot& snap = session->snapshot();
    const double dtip = (snap.needle_tip - want.tip).norm();
    const bool tip_same = snap.needle_tip == want.tip;  // bit for bit
    double dq = 0.0;
    bool q_same = true;
    const TeleopView& tv = session->status().teleop;
    const int64_t k = tv.ticks - first_tick;
    if (k >= 0 && k < static_cast<int64_t>(rec.ticks.size())) {
      const std::vector<double>& q0 = rec.ticks[static_cast<size_t>(k)].joints;
      for (size_t j = 0; j < q0.size() && j < tv.joints.size(); ++j) {
        dq = std::max(dq, std::abs(tv.joints[j] - q0[j]));
        q_same = q_same && tv.joints[j] == q0[j];
      }
    }
    r.max_tip_deviation = std::max(r.max_tip_deviation, dtip);
    r.max_joint_deviation = std::max(r.max_joint_deviation, dq);
    if ((!tip_same || !q_same || snap.step != want.step) && r.first_divergent_step < 0) {
      r.first_divergent_step = want.step;
    }
    ++r.steps;
    if (session->simulation().paused()) break;
  }
  r.ticks = session->status().teleop.ticks;
  r.score = session->status().score;
  *exit_code = r.identical() ? kExitOk : kExitFailure;
  return r;
}

int cmd_replay(const ReplayOptions& o) {
  std::string error;
  if (o.csv && !prepare_output_dir(*o.csv, "--csv", &error)) {
    std::cerr << "acus: replay: " << error << "\n";
    return kExitBadInput;
  }
  const RecordingLoad load = read_recording(o.file);
  if (!load.ok()) {
    std::cerr << "acus: " << load.error << "\n";
    return kExitBadInput;
  }
  const Recording& rec = *load.recording;
  if (o.csv) {
    // the recording as it was recorded, before (and whatever) the replay does
    std::vector<std::string> written;
    if (!write_recording_csv(rec, *o.csv, &written, &error)) {
      std::cerr << "acus: replay: " << error << "\n";
      return kExitBadInput;
    }
    std::printf("csv             %zu files in %s\n", written.size(), o.csv->c_str());
  }
  int code = kExitFailure;
  const auto r = replay_recording(rec, o.file, o.scenario, &error, &code);
  if (!r) {
    std::cerr << "acus: " << error << "\n";
    return code;
  }
  std::printf("recording       %s: %zu ticks, %zu steps, %zu events (%s, %s)\n", o.file.c_str(),
              rec.ticks.size(), rec.steps.size(), rec.events.size(), rec.header.robot.c_str(),
              rec.header.operator_kind.c_str());
  std::printf("replayed        %lld steps, %lld ticks\n", static_cast<long long>(r->steps),
              static_cast<long long>(r->ticks));
  if (r->identical()) {
    std::printf("trajectory      identical to the recording (tip and joints, bit for bit)\n");
  } else {
    std::printf("trajectory      DIVERGES from step %lld: tip deviation up to %.3g mm, joints up "
                "to %.3g\n",
                static_cast<long long>(r->first_divergent_step), units::to_mm(r->max_tip_deviation),
                r->max_joint_deviation);
  }
  std::cout.flush();
  print_score(r->score, std::cout);
  if (o.report) {
    nlohmann::json j;
    j["recording"] = o.file;
    j["scenario"] = o.scenario ? *o.scenario : rec.header.scenario_path;
    j["steps"] = r->steps;
    j["ticks"] = r->ticks;
    j["identical"] = r->identical();
    j["first_divergent_step"] = r->first_divergent_step;
    j["max_tip_deviation_m"] = r->max_tip_deviation;
    j["max_joint_deviation"] = r->max_joint_deviation;
    j["score"] = score_json(r->score);
    j["recorded_score"] = score_json(r->recorded_score);
    std::ofstream f(*o.report);
    if (!f) {
      std::cerr << "acus: " << *o.report << ": cannot write the report\n";
      return kExitBadInput;
    }
    f << j.dump(2) << "\n";
  }
  if (!r->identical()) {
    std::cerr << "acus: " << o.file << ": the replay diverged from the recording at step "
              << r->first_divergent_step << "\n";
  }
  return code;
}

}  // namespace acus::app

#include "app/experiments/truth_world.h"

#include <filesystem>

#include "app/session.h"

namespace acus::app::experiments {

std::string asset_path(const std::string& relative) {
  std::error_code ec;
  if (std::filesystem::exists(relative, ec)) return relative;
#ifdef ACUS_SOURCE_DIR
  const std::string in_tree = std::string(ACUS_SOURCE_DIR) + "/" + relative;
  if (std::filesystem::exists(in_tree, ec)) return in_tree;
#endif
  return relative;
}

std::optional<Scenario> load_asset_scenario(const std::string& relative, std::string* error) {
  ScenarioLoad load = load_scenario(asset_path(relative));
  if (!load.ok()) {
    if (error) *error = load.error;
    return std::nullopt;
  }
  return std::move(load.scenario);
}

void scale_stiffness(Scenario& s, double factor) {
  for (sim::Material& m : s.model.layers) {
    if (!m.rigid) m.young_modulus *= factor;
  }
}

uint64_t run_seed(uint64_t experiment_seed, int run, int stream) {
  // splitmix64 of the three numbers: neighbouring seeds give unrelated streams
  uint64_t z = experiment_seed * 0x9E3779B97F4A7C15ULL + static_cast<uint64_t>(run) * 0xBF58476D1CE4E5B9ULL +
               static_cast<uint64_t>(stream) * 0x94D049BB133111EBULL + 0x2545F4914F6CDD1DULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

std::unique_ptr<TruthWorld> TruthWorld::create(const Scenario& s, uint64_t seed,
                                               const Pose& initial_base, std::string* error) {
  std::optional<sim::Model> model = build_scenario_model(s, nullptr, error);
  if (!model) return nullptr;
  std::unique_ptr<TruthWorld> w(new TruthWorld());
  w->scenario_ = s;
  w->base_ = initial_base;
  w->sim_ = std::make_unique<sim::Simulation>(std::move(*model), initial_base);
  devices::EmTrackerParams em = s.em_tracker;
  em.seed = run_seed(seed, 0, 1);
  w->tracker_ = std::make_unique<devices::EmTracker>(em);
  devices::ForceSensorParams ft;
  ft.seed = run_seed(seed, 0, 2);
  w->force_sensor_ = std::make_unique<devices::ForceSensor>(ft);
  w->sample();
  return w;
}

bool TruthWorld::step(const Pose& base) {
  if (sim_->paused()) return false;
  base_ = base;
  sim::StepInputs in;
  in.needle_base = base;
  sim_->step(in);
  sample();
  return !sim_->paused();
}

void TruthWorld::use_ultrasound(const devices::UltrasoundParams& probe,
                                const guidance::UsTipDetectionParams& detection) {
  us_ = std::make_unique<guidance::UsTipSource>(probe, detection);
  tip_.reset();
  sample();
}

void TruthWorld::sample() {
  sim_->fill_snapshot(snapshot_);
  tip_fresh_ = false;
  em_frame_fresh_ = false;
  if (us_) {
    const Eigen::Vector3d axis = scenario_.procedure.direction.normalized();
    if (auto t = us_->sample(snapshot_, base_, sim_->model().needle.length, axis)) {
      tip_ = t;
      tip_fresh_ = true;
    }
  } else if (auto f = tracker_->sample_frame(snapshot_)) {
    // the same draws as EmTracker::sample(), which keeps only an OK tip
    em_frame_fresh_ = true;
    if (f->tip_status == devices::ToolStatus::kOk) {
      tip_ = f->tip;
      tip_fresh_ = true;
    }
    em_frame_ = std::move(f);
  }
  if (auto f = force_sensor_->sample(snapshot_)) force_ = f;
}

guidance::Measurements TruthWorld::measurements() const {
  guidance::Measurements m;
  m.time = snapshot_.time;
  m.tip = tip_;
  m.tip_fresh = tip_fresh_;
  m.tip_age = tip_ ? snapshot_.time - tip_->time : 0.0;
  m.base_force = force_;
  m.base_pose = base_;
  const ProcedureParams& p = scenario_.procedure;
  m.entry_point = p.entry_point;
  m.insertion_direction = p.direction.normalized();
  m.target = scenario_.targets.empty()
                 ? Eigen::Vector3d(p.entry_point + m.insertion_direction * p.insertion_depth)
                 : scenario_.targets.front().position;
  return m;
}

}  // namespace acus::app::experiments

#include "app/assistants.h"

#include <algorithm>
#include <atomic>
#include <thread>

#include "app/experiments/cem_planning.h"
#include "app/experiments/moreira_curvature.h"
#include "app/experiments/truth_world.h"
#include "app/session.h"
#include "guidance/cem_planning.h"
#include "guidance/dorileo_steering.h"
#include "guidance/force_events.h"
#include "guidance/inverse_fe_tracking.h"
#include "guidance/moreira_curvature.h"
#include "guidance/straight_line.h"

namespace acus::app {

const std::vector<std::string>& assistant_methods() {
  static const std::vector<std::string> k = {"straight-line", "dorileo-steering",
                                             "moreira-curvature", "inverse-fe-tracking",
                                             "force-events"};
  return k;
}

namespace {

Eigen::Vector3d first_target(const Scenario& s) {
  const ProcedureParams& p = s.procedure;
  return s.targets.empty() ? Eigen::Vector3d(p.entry_point + p.direction.normalized() * p.insertion_depth)
                           : s.targets.front().position;
}

// The method's layer map from the generated phantom's layer thicknesses (an imported mesh has
// no depth map: one layer with the first material).
guidance::moreira::MoreiraParams moreira_from_layers(const Scenario& s, double factor) {
  guidance::moreira::MoreiraParams p;
  p.layers.clear();
  const sim::ModelParams& m = s.model;
  double top = 0.0;
  const bool generated = !m.mesh_file.has_value();
  const size_t n = generated ? std::min(m.phantom.layer_thickness.size(), m.layers.size()) : 1;
  for (size_t i = 0; i < std::max<size_t>(n, 1); ++i) {
    const double e = m.layers.empty() ? 25e3 : m.layers[std::min(i, m.layers.size() - 1)].young_modulus;
    p.layers.push_back({top, e * factor});
    if (generated && i < m.phantom.layer_thickness.size()) top += m.phantom.layer_thickness[i];
  }
  p.insertion_speed = s.procedure.insertion_speed;
  return p;
}

// Seed 003's planner takes tens of seconds (it samples dozens of FE insertions): it plans on a
// worker thread from construction, and until the plan exists the assistance says so and
// suggests nothing. Destroying it (a reset, another method) cancels the planning.
class BackgroundCemPlanner final : public guidance::Assistant {
 public:
  BackgroundCemPlanner(guidance::CemAssistantParams params, sim::Model model) {
    params.settings.cancel = &cancel_;
    inner_ = std::make_unique<guidance::CemPlanningAssistant>(params, std::move(model));
    worker_ = std::thread([this] {
      inner_->plan();
      ready_.store(true, std::memory_order_release);
    });
  }
  ~BackgroundCemPlanner() override {
    cancel_.store(true);
    if (worker_.joinable()) worker_.join();
  }
  const char* name() const override { return "cem-planning"; }
  guidance::Assistance update(const guidance::Measurements& m) override {
    if (!ready_.load(std::memory_order_acquire)) {
      guidance::Assistance a;
      a.valid = m.tip.has_value();
      a.busy = true;
      a.suggestion.text = "planning (cross-entropy over the coarse FE model)...";
      return a;
    }
    if (worker_.joinable()) worker_.join();
    return inner_->update(m);
  }

 private:
  std::atomic<bool> cancel_{false};
  std::atomic<bool> ready_{false};
  std::unique_ptr<guidance::CemPlanningAssistant> inner_;
  std::thread worker_;  // last: it uses the members above
};

}  // namespace

std::unique_ptr<guidance::Assistant> make_assistant(const std::string& method,
                                                    const Scenario& s, const Pose& start_base,
                                                    std::string* error) {
  const AssistantSettings& a = s.assistant;
  const double factor = a.model_stiffness_factor;
  if (method == "straight-line") return std::make_unique<guidance::StraightLineAssistant>();
  if (method == "dorileo-steering") {
    guidance::DorileoParams p;
    p.tissue_stiffness = a.tissue_stiffness * factor;
    p.needle_young_modulus = s.model.needle.young_modulus;
    p.needle_outer_diameter = s.model.needle.outer_diameter;
    p.needle_inner_diameter = s.model.needle.inner_diameter;
    if (s.dorileo) {
      p.step = s.dorileo->step;
      p.max_steering_angle = s.dorileo->max_steering_angle;
      p.three_d = s.dorileo->three_d;
    }
    return std::make_unique<guidance::DorileoSteering>(p);
  }
  if (method == "moreira-curvature") {
    // a [moreira] table is the method's own layer map (its moduli already the method's
    // estimates); without one the map is the phantom's, off by the mismatch factor
    guidance::moreira::MoreiraParams p =
        s.moreira.present ? experiments::moreira_params(s) : moreira_from_layers(s, factor);
    return std::make_unique<guidance::moreira::MoreiraAssistant>(p);
  }
  if (method == "inverse-fe-tracking") {
    // the method's own model: the scenario with its tissue stiffness off by the factor
    Scenario model_scenario = s;
    experiments::scale_stiffness(model_scenario, factor);
    std::optional<sim::Model> model = build_scenario_model(model_scenario, nullptr, error);
    if (!model) return nullptr;
    // the plan: straight from the tip's start through the entry point to the target
    const ProcedureParams& pr = s.procedure;
    const Eigen::Vector3d dir = pr.direction.normalized();
    const Eigen::Vector3d tip0 = start_base.translation() + start_base.linear().col(2) *
                                                                s.model.needle.length;
    std::vector<Eigen::Vector3d> pts = {tip0};
    if ((pr.entry_point - tip0).dot(dir) > 1e-4) pts.push_back(pr.entry_point);
    pts.push_back(first_target(s));
    guidance::InverseFeSettings set;
    set.speed = std::min(pr.insertion_speed, a.max_insertion_speed);
    return std::make_unique<guidance::InverseFeTracker>(
        std::make_unique<sim::Simulation>(std::move(*model), start_base),
        guidance::PolylinePath(std::move(pts)), set, 0.0);
  }
  if (method == "cem-planning") {
    // the planner's own model: the scenario's E off by the factor, a 1.5 times coarser mesh and
    // a twice longer time step (as in `acus experiment cem-planning`)
    const Scenario model_scenario = experiments::cem_planning_model_scenario(s, factor, 1.5, 2.0);
    std::optional<sim::Model> model = build_scenario_model(model_scenario, nullptr, error);
    if (!model) return nullptr;
    guidance::CemAssistantParams p;
    p.geometry = experiments::cem_driver_geometry(s);
    p.target = first_target(s);
    p.settings.insertion_speed = std::min(s.procedure.insertion_speed, a.max_insertion_speed);
    p.settings.control_period = s.model.solver.time_step;
    return std::make_unique<BackgroundCemPlanner>(p, std::move(*model));
  }
  if (method == "force-events") {
    guidance::ForceEventsParams p;
    p.period = s.model.solver.time_step;
    p.kalman.period = p.period;
    p.min_friction_span = guidance::friction_span_for(s.model.interaction.constraint_distance);
    // the method's own model simulation: the scenario with E off by the factor, run along the
    // insertion and updated online from the estimates (guidance::OnlineModelParams)
    Scenario model_scenario = s;
    experiments::scale_stiffness(model_scenario, factor);
    std::optional<sim::Model> model = build_scenario_model(model_scenario, nullptr, error);
    if (!model) return nullptr;
    std::vector<sim::Material> layers = model->layers;
    auto fe = std::make_unique<guidance::ForceEventsAssistant>(p, std::move(layers));
    if (model->interaction.enabled) {
      fe->attach_model(std::make_unique<sim::Simulation>(std::move(*model), start_base));
    }
    return fe;
  }
  if (error) {
    std::string list;
    for (const std::string& m : assistant_methods()) list += (list.empty() ? "" : ", ") + m;
    *error = "unknown assistant method '" + method + "' (expected one of: " + list + ")";
  }
  return nullptr;
}

}  // namespace acus::app

#include "sim/simulation.h"

#include <cstdio>

#include <chrono>
#include <string_view>

#include "sim/needle_tissue.h"
#include "sim/tissue_solver.h"

namespace acus::sim {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::shared_ptr<const SurfaceTopology> make_topology_impl(const Model& m) {
  auto t = std::make_shared<SurfaceTopology>();
  t->triangles.reserve(m.surface.size());
  t->triangle_layer.reserve(m.surface.size());
  for (const auto& tri : m.surface) {
    t->triangles.push_back(tri.v);
    t->triangle_layer.push_back(m.mesh.tet_layer[tri.tet]);
  }
  t->boundary_triangles = static_cast<int>(t->triangles.size());
  t->tets = m.mesh.tets;  // for cut planes and slice views (with their layers)
  t->tet_layer = m.mesh.tet_layer;
  // inner interfaces (layer boundaries, inclusions) so a transparent view shows them
  for (const auto& tri : layer_interfaces(m.mesh)) {
    t->triangles.push_back(tri.v);
    t->triangle_layer.push_back(m.mesh.tet_layer[tri.tet]);
  }
  // depth range of each layer from its elements' nodes (layers by depth and inclusions alike)
  const double top = m.box_max.z();
  std::vector<double> highest(m.layers.size(), -1e300), lowest(m.layers.size(), 1e300);
  for (const auto& layer : m.layers) t->layer_names.push_back(layer.name);
  for (size_t e = 0; e < m.mesh.tets.size(); ++e) {
    const int l = m.mesh.tet_layer[e];
    for (int k = 0; k < 4; ++k) {
      const double z = m.mesh.nodes(2, m.mesh.tets[e][k]);
      highest[l] = std::max(highest[l], z);
      lowest[l] = std::min(lowest[l], z);
    }
  }
  for (size_t l = 0; l < m.layers.size(); ++l) {
    t->layer_top_depth.push_back(top - highest[l]);
    t->layer_bottom_depth.push_back(top - lowest[l]);
  }
  return t;
}

}  // namespace

std::shared_ptr<const SurfaceTopology> make_surface_topology(const Model& model) {
  return make_topology_impl(model);
}

State make_rest_state(const Model& model, const Pose& needle_base) {
  State s;
  s.x = model.mesh.nodes;
  s.v = Eigen::Matrix3Xd::Zero(3, model.mesh.nodes.cols());
  s.f_ext = Eigen::Matrix3Xd::Zero(3, model.mesh.nodes.cols());
  s.tet_von_mises = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(model.mesh.tets.size()));
  s.needle_base = needle_base;
  s.needle = make_straight_beam_state(beam_params_from_needle(model.needle, model.needle.density),
                                      needle_base);
  s.interaction.punctured.assign(model.layers.size(), 0);
  s.interaction.last_tip = s.needle.x.col(s.needle.x.cols() - 1);
  return s;
}

Simulation::Simulation(Model model, const Pose& initial_base)
    : model_(std::move(model)), initial_base_(initial_base) {
  topology_ = make_surface_topology(model_);
  stages_.reserve(8);
  start();
}

// The state at t = 0 and solvers without history (factor, PCG start, compliance cache), as
// after construction: reset() calls it too, so a reset run repeats a fresh one.
void Simulation::start() {
  state_ = make_rest_state(model_, initial_base_);
  report_ = StepReport{};
  paused_ = false;
  rupture_retry_ = false;
  retried_steps_ = 0;
  needle_.reset();
  tissue_.reset();  // its worker thread (async refactorisation) ends here
  tissue_ = std::make_unique<TissueSolver>(model_, model_.solver.tissue);
  if (model_.interaction.enabled) needle_ = std::make_unique<NeedleTissue>(model_);
  apply_prescribed(0.0);
  if (model_.solver.start_at_equilibrium || model_.solver.mode == IntegrationMode::Static) {
    const TissueSolveReport r = tissue_->static_solve(state_);
    if (!r.ok) {
      // not fatal: start from the unloaded mesh and say so
      report_.problem = "initial equilibrium: " + r.problem;
      state_ = make_rest_state(model_, initial_base_);
    }
  }
  tissue_->compute_stress(state_);
  backup_ = state_;
}

Simulation::~Simulation() = default;

void Simulation::reset() { start(); }

bool Simulation::set_layer_interaction(int k, const LayerInteraction& li, std::string* error) {
  if (!needle_) {
    if (error) *error = "layer interaction: the model has no needle–tissue interaction";
    return false;
  }
  if (!needle_->set_layer_interaction(k, li, error)) return false;
  Material& m = model_.layers[static_cast<size_t>(k)];
  m.puncture_force = li.puncture_force;
  m.cutting_force = li.cutting_force;
  m.friction = li.friction;
  return true;
}

// One tissue step of length h, retried with h/2, h/4, ... (as sub-steps covering h) when the
// solve fails, produces non-finite values or inverts an element. Returns false when even the
// smallest sub-step fails; the state is then the one before the step.
bool Simulation::advance_tissue(double h) {
  backup_ = state_;  // same sizes: no allocation
  const double t0 = state_.time;
  for (int halving = 0; halving <= model_.solver.max_halvings; ++halving) {
    const int substeps = 1 << halving;
    const double hs = h / substeps;
    bool ok = true;
    report_.cg_iterations = 0;
    report_.tissue_solves = 0;
    report_.factorised = false;
    for (int k = 0; k < substeps && ok; ++k) {
      // boundary conditions: prescribed nodes move to their place at the end of the sub-step
      apply_prescribed(t0 + (k + 1) * hs);
      const TissueSolveReport r = model_.solver.mode == IntegrationMode::Static
                                      ? tissue_->static_solve(state_)
                                      : tissue_->dynamic_step(state_, hs);
      report_.cg_iterations += r.cg_iterations;
      report_.tissue_solves += r.factor_solves;
      report_.guess_residual = r.guess_residual;
      report_.from_guess = r.from_guess;
      report_.factorised |= r.factorised;
      report_.residual = r.residual;
      stage_add("assemble", r.assemble_seconds);
      stage_add("factorise", r.factor_seconds);
      stage_add("solve", r.solve_seconds);
      // with the needle, the correction moves the tissue again before the stress is wanted:
      // only the inversion check here, the element pass after the correction
      const int bad = !r.ok   ? r.bad_element
                      : needle_ ? tissue_->find_inverted_element(state_)
                                : tissue_->find_bad_element(state_);
      if (!r.ok || bad >= 0) {
        ok = false;
        report_.bad_element = bad;
        report_.problem = r.ok ? "element " + std::to_string(bad) + " inverted or not finite"
                               : r.problem + (bad >= 0 ? " (element " + std::to_string(bad) + ")"
                                                       : std::string());
      }
    }
    if (ok) {
      report_.halvings = halving;
      if (halving > 0) ++retried_steps_;
      return true;
    }
    state_ = backup_;
    tissue_->reset_rotations(state_);
  }
  report_.halvings = model_.solver.max_halvings;
  return false;
}

void Simulation::apply_prescribed(double t) {
  for (size_t i = 0; i < model_.prescribed_nodes.size(); ++i) {
    const int node = model_.prescribed_nodes[i];
    const PrescribedDisplacement& pd = model_.prescribed[model_.prescribed_set[i]];
    const double f = pd.ramp_time > 0.0 ? std::min(1.0, t / pd.ramp_time) : 1.0;
    state_.x.col(node) = model_.mesh.nodes.col(node) + f * pd.displacement;
    state_.v.col(node).setZero();
  }
}

void Simulation::stage_add(const char* name, double seconds) {
  for (StageTime& st : stages_) {
    if (std::string_view(st.name) == name) {
      st.seconds += seconds;
      return;
    }
  }
  stages_.push_back({name, seconds});
}

void Simulation::step(const StepInputs& inputs) {
  if (paused_) return;
  const auto t0 = Clock::now();
  stages_.clear();
  report_ = StepReport{};
  const double h = model_.solver.time_step;
  StepInputs in = inputs;
  if (!in.needle_base.matrix().allFinite()) {
    // a bad command is refused, the needle stays where it was
    report_.problem = "step " + std::to_string(state_.step + 1) +
                      ": the needle base pose is not finite (NaN or infinite); it was ignored "
                      "and the needle kept its last pose";
    in.needle_base = state_.needle_base;
  }
  const auto fm0 = Clock::now();
  if (needle_) needle_->apply_predicted_forces(state_);
  // FM: free motion of the tissue (the needle acts on it through the correction below)
  const std::string input_problem = report_.problem;
  if (!advance_tissue(h)) {
    paused_ = true;
    report_.ok = false;
    report_.problem = "step " + std::to_string(state_.step + 1) + " (t = " +
                      std::to_string(state_.time + h) + " s): " + report_.problem + " after " +
                      std::to_string(model_.solver.max_halvings) +
                      " halvings of the time step; simulation paused";
    step_seconds_ = seconds_since(t0);
    return;
  }
  if (report_.problem.empty()) report_.problem = input_problem;
  stage_add("FM", seconds_since(fm0));
  if (needle_) {
    rupture_retry_ = false;
    if (!interact(in, h, t0)) {
      if (!rupture_retry_) return;
      // redo the step once with the ruptured layer
      needle_->apply_predicted_forces(state_);
      if (!advance_tissue(h)) {
        paused_ = true;
        report_.ok = false;
        report_.problem = "step " + std::to_string(state_.step + 1) + ": " + report_.problem +
                          " after a rupture; simulation paused";
        step_seconds_ = seconds_since(t0);
        return;
      }
      if (!interact(in, h, t0)) return;
    }
  } else {
    // kinematic needle: the shaft follows the base pose rigidly and does not touch the tissue
    const auto ts = Clock::now();
    state_.needle_base = inputs.needle_base;
    state_.needle = make_straight_beam_state(
        beam_params_from_needle(model_.needle, model_.needle.density), state_.needle_base);
    stage_add("needle kinematics", seconds_since(ts));
  }
  {
    const auto ts = Clock::now();
    tissue_->compute_stress(state_);
    stage_add("stress", seconds_since(ts));
  }
  state_.time += h;
  ++state_.step;
  step_seconds_ = seconds_since(t0);
}

// The needle's free motion (part of FM) and the constraint stages CD, CC, SC and the
// correction; false when the step failed (the state is rolled back and the simulation paused).
bool Simulation::interact(const StepInputs& in, double h, Clock::time_point t0) {
  NeedleTissue& nt = *needle_;
  auto fail = [&](const std::string& why) {
    state_ = backup_;  // the state at the start of the step
    tissue_->reset_rotations(state_);
    paused_ = true;
    report_.ok = false;
    report_.problem = "step " + std::to_string(state_.step + 1) + " (t = " +
                      std::to_string(state_.time + h) + " s): " + why + "; simulation paused";
    step_seconds_ = seconds_since(t0);
    return false;
  };
  if (!nt.free_motion(state_, in.needle_base, h)) return fail(nt.report().problem);
  stage_add("FM", nt.report().needle_fm_seconds);
  nt.define(state_);
  stage_add("CD", nt.report().cd_seconds);
  if (!nt.compliance(*tissue_)) return fail(nt.report().problem);
  stage_add("CC", nt.report().cc_seconds);
  if (!nt.solve()) return fail(nt.report().problem);
  stage_add("SC", nt.report().sc_seconds);
  nt.correct(state_, *tissue_, h);
  stage_add("correction", nt.report().correction_seconds);
  {
    // the beam cannot stretch: a node farther from the base node than its arc length (1%
    // and 0.1 mm of slack), or not finite, means the interaction diverged; say so rather
    // than publish a needle flying off
    const Eigen::Matrix3Xd& x = state_.needle.x;
    const int nn = static_cast<int>(x.cols());
    const double length = model_.needle.length;
    for (int i = 1; i < nn; ++i) {
      const double arc = length * i / (nn - 1);
      const double d = (x.col(i) - x.col(0)).norm();
      if (!(d <= 1.01 * arc + 1e-4)) {
        char why[160];
        std::snprintf(why, sizeof why,
                      "the needle diverged: node %d is %.3g mm from its base, %.3g mm along it", i,
                      d * 1e3, arc * 1e3);
        return fail(why);
      }
    }
  }
  report_.constraint_rows = nt.report().rows;
  report_.constraint_iterations = nt.report().iterations;
  report_.constraint_residual = nt.report().residual;
  report_.constraint_converged = nt.report().converged;
  if (!nt.report().converged && report_.problem.empty()) {
    report_.problem = "step " + std::to_string(state_.step + 1) +
                      ": the constraint solve stopped at its iteration cap (residual " +
                      std::to_string(nt.report().residual) + " m)";
  }
  if (nt.report().rows > 0) {
    const int bad = tissue_->find_bad_element(state_);
    if (bad >= 0) {
      // a tip pressing on an intact layer: the tissue under it fails, i.e. punctures; the
      // step is redone from its start with the layer punctured
      if (!rupture_retry_) {
        State start = backup_;
        if (nt.rupture(start)) {
          state_ = std::move(start);
          tissue_->reset_rotations(state_);
          rupture_retry_ = true;
          return false;
        }
      }
      report_.bad_element = bad;
      return fail("the needle's correction inverted element " + std::to_string(bad));
    }
  }
  return true;
}

double Simulation::compliance_error() const {
  return needle_ ? needle_->compliance_error(*tissue_) : 0.0;
}

void Simulation::fill_snapshot(Snapshot& out) const {
  out.time = state_.time;
  out.step = state_.step;
  out.topology = topology_;
  const int n = static_cast<int>(state_.x.cols());
  out.nodes.resize(n);
  for (int i = 0; i < n; ++i) out.nodes[i] = state_.x.col(i).cast<float>();
  // per-node von Mises: average of the elements sharing the node
  out.node_von_mises.assign(n, 0.0f);
  std::vector<int> count(n, 0);
  for (size_t e = 0; e < model_.mesh.tets.size(); ++e) {
    for (int k = 0; k < 4; ++k) {
      const int i = model_.mesh.tets[e][k];
      out.node_von_mises[i] += static_cast<float>(state_.tet_von_mises[static_cast<Eigen::Index>(e)]);
      ++count[i];
    }
  }
  for (int i = 0; i < n; ++i) {
    if (count[i] > 0) out.node_von_mises[i] /= static_cast<float>(count[i]);
  }
  const int nn = static_cast<int>(state_.needle.x.cols());
  out.needle.resize(nn);
  for (int i = 0; i < nn; ++i) out.needle[i] = state_.needle.x.col(i).cast<float>();
  out.needle_radius = static_cast<float>(0.5 * model_.needle.outer_diameter);
  out.needle_base = state_.needle_base;
  out.needle_tip = state_.needle.x.col(nn - 1);
  const InteractionState& is = state_.interaction;
  out.base_force = is.base_force;
  out.base_torque = is.base_torque;
  out.tip_contact = is.phase == TipPhase::Contact ||
                    (is.phase == TipPhase::Inside && is.anchor_layer >= 0 &&
                     !is.punctured[is.anchor_layer]);
  out.tip_layer = is.phase == TipPhase::Inside ? is.anchor_layer : -1;
  out.insertion_depth = 0.0;
  out.sliding_points.resize(is.sliding.size());
  for (size_t i = 0; i < is.sliding.size(); ++i) {
    out.sliding_points[i] = tissue_point_position(state_.x, is.sliding[i].point).cast<float>();
    out.insertion_depth = std::max(out.insertion_depth, model_.needle.length - is.sliding[i].s);
  }
  if (is.phase == TipPhase::Inside) {
    out.insertion_depth = std::max(out.insertion_depth, 0.0);
  }
  out.events = is.events;
  out.constraint_rows = report_.constraint_rows;
  out.constraint_iterations = report_.constraint_iterations;
  out.constraint_residual = report_.constraint_residual;
  out.constraint_converged = report_.constraint_converged;
  out.box_min = model_.box_min;
  out.box_max = model_.box_max;
  out.stages = stages_;
  out.paused = paused_;
  out.problem = report_.problem;
  out.cg_iterations = report_.cg_iterations;
  out.halvings = report_.halvings;
  out.retried_steps = retried_steps_;
  out.tissue_residual = report_.residual;
  out.step_seconds = step_seconds_;
}

}  // namespace acus::sim

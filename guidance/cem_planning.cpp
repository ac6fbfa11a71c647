#include "guidance/cem_planning.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cassert>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>
#include <thread>

#include "sim/simulation.h"

namespace acus::guidance {

namespace {

constexpr double kPi = 3.14159265358979323846;

// splitmix64: per-sample seeds from (seed, iteration, index), independent of thread timing
uint64_t mix(uint64_t a, uint64_t b, uint64_t c) {
  uint64_t z = a * 0x9E3779B97F4A7C15ULL + b * 0xBF58476D1CE4E5B9ULL + c * 0x94D049BB133111EBULL +
               0x2545F4914F6CDD1DULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

std::string mm(double metres) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f mm", metres * 1e3);
  return buf;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// obstacles and cost terms

bool PointObstacle::contains(const Eigen::Vector3d& x) const {
  if (shape == Shape::Sphere) return (x - a).norm() <= radius;
  const Eigen::Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  if (len2 <= 0.0) return (x - a).norm() <= radius;
  const double t = (x - a).dot(ab) / len2;
  if (t < 0.0 || t > 1.0) return false;
  return (x - (a + t * ab)).norm() <= radius;
}

PointObstacle sample_sphere(const ObstacleSphere& sphere, double spacing) {
  assert(spacing > 0.0);
  PointObstacle o;
  o.shape = PointObstacle::Shape::Sphere;
  o.a = sphere.centre;
  o.radius = sphere.radius;
  const double r = sphere.radius;
  const int rings = std::max(2, static_cast<int>(std::ceil(kPi * r / spacing)));
  for (int i = 0; i <= rings; ++i) {
    const double polar = kPi * i / rings;
    const double ring_r = r * std::sin(polar);
    const int count = std::max(1, static_cast<int>(std::ceil(2.0 * kPi * ring_r / spacing)));
    for (int j = 0; j < count; ++j) {
      const double az = 2.0 * kPi * j / count;
      o.points.push_back(sphere.centre + Eigen::Vector3d(ring_r * std::cos(az),
                                                         ring_r * std::sin(az),
                                                         r * std::cos(polar)));
    }
  }
  return o;
}

PointObstacle sample_cylinder(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius,
                              double spacing) {
  assert(spacing > 0.0);
  PointObstacle o;
  o.shape = PointObstacle::Shape::Cylinder;
  o.a = a;
  o.b = b;
  o.radius = radius;
  const Eigen::Vector3d ab = b - a;
  const double len = ab.norm();
  const Eigen::Vector3d w = len > 0.0 ? Eigen::Vector3d(ab / len) : Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d u = w.unitOrthogonal();
  const Eigen::Vector3d v = w.cross(u);
  const int around = std::max(3, static_cast<int>(std::ceil(2.0 * kPi * radius / spacing)));
  const int along = std::max(1, static_cast<int>(std::ceil(len / spacing)));
  for (int i = 0; i <= along; ++i) {
    const Eigen::Vector3d c = a + ab * (static_cast<double>(i) / along);
    for (int j = 0; j < around; ++j) {
      const double az = 2.0 * kPi * j / around;
      o.points.push_back(c + radius * (std::cos(az) * u + std::sin(az) * v));
    }
  }
  // the caps: rings inside the rim, and the centres
  const int rings = static_cast<int>(std::floor(radius / spacing));
  for (const Eigen::Vector3d& c : {a, b}) {
    o.points.push_back(c);
    for (int k = 1; k <= rings; ++k) {
      const double rr = radius * k / (rings + 1);
      const int n = std::max(3, static_cast<int>(std::ceil(2.0 * kPi * rr / spacing)));
      for (int j = 0; j < n; ++j) {
        const double az = 2.0 * kPi * j / n;
        o.points.push_back(c + rr * (std::cos(az) * u + std::sin(az) * v));
      }
    }
  }
  return o;
}

double obstacle_distance(const Eigen::Vector3d& x, const PointObstacle& o) {
  // eq. (5), seed 003: d(x_n, O_m) = min_i |x_n − o_m^(i)|
  double d2 = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& p : o.points) d2 = std::min(d2, (x - p).squaredNorm());
  return std::sqrt(d2);
}

int obstacle_inside_count(const std::vector<Eigen::Vector3d>& needle_points,
                          const std::vector<PointObstacle>& obstacles) {
  // eq. (3), seed 003: J_in = Σ_n Σ_m 1(x_n ∈ O_m)
  int count = 0;
  for (const Eigen::Vector3d& x : needle_points) {
    for (const PointObstacle& o : obstacles) count += o.contains(x) ? 1 : 0;
  }
  return count;
}

double obstacle_proximity(const std::vector<Eigen::Vector3d>& needle_points,
                          const std::vector<PointObstacle>& obstacles, double d_thresh) {
  // eq. (4), seed 003: J_dist = Σ_n Σ_m max(0, d_thresh − d(x_n, O_m))
  double sum = 0.0;
  for (const Eigen::Vector3d& x : needle_points) {
    for (const PointObstacle& o : obstacles) {
      sum += std::max(0.0, d_thresh - obstacle_distance(x, o));
    }
  }
  return sum;
}

std::vector<Eigen::Vector3d> refine_polyline(const std::vector<Eigen::Vector3d>& nodes,
                                             double spacing) {
  assert(spacing > 0.0);
  std::vector<Eigen::Vector3d> out;
  if (nodes.empty()) return out;
  out.push_back(nodes.front());
  for (size_t i = 1; i < nodes.size(); ++i) {
    const Eigen::Vector3d d = nodes[i] - nodes[i - 1];
    const int parts = std::max(1, static_cast<int>(std::ceil(d.norm() / spacing - 1e-12)));
    for (int k = 1; k <= parts; ++k) out.push_back(nodes[i - 1] + d * (static_cast<double>(k) / parts));
  }
  return out;
}

double tissue_compression(const Eigen::Matrix3Xd& x, const Eigen::Matrix3Xd& rest) {
  assert(x.cols() == rest.cols());
  if (x.cols() == 0) return 0.0;
  return (x - rest).colwise().norm().sum() / static_cast<double>(x.cols());
}

void plan_step_costs(const CemPlan& plan, const CemSettings& s, CemCost& out) {
  // the step costs of eq. (1), seed 003: J_s = w_g Δg_s² + w_r 1(r_s ≠ r_{s−1}), r_{−1} = 0
  out.guide = 0.0;
  out.rotation = 0.0;
  int prev = 0;
  for (int k = 0; k < plan.segments(); ++k) {
    out.guide += s.w_guide * plan.guide[k] * plan.guide[k];
    if (plan.flip[k] != prev) out.rotation += s.w_rotation;
    prev = plan.flip[k];
  }
}

void final_costs(const Eigen::Vector3d& tip, const std::vector<Eigen::Vector3d>& needle_nodes,
                 double compression, const Eigen::Vector3d& target,
                 const std::vector<PointObstacle>& obstacles, const CemSettings& s,
                 CemCost& out) {
  // J_f of eq. (1), seed 003: targeting error and total tissue compression
  out.target_error = (tip - target).norm();
  out.target = s.w_target * out.target_error * out.target_error;
  out.compression_m = compression;
  out.compression = s.w_compression * compression;
  // J_obs = α J_in + β J_dist, eq. (2), seed 003
  const std::vector<Eigen::Vector3d> pts = refine_polyline(needle_nodes, s.needle_point_spacing);
  out.inside_count = obstacle_inside_count(pts, obstacles);
  out.inside = s.alpha * out.inside_count;
  out.proximity = s.beta * obstacle_proximity(pts, obstacles, s.d_thresh);
  out.min_obstacle_distance = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& x : pts) {
    for (const PointObstacle& o : obstacles) {
      out.min_obstacle_distance = std::min(out.min_obstacle_distance, obstacle_distance(x, o));
    }
  }
  out.total = out.target + out.compression + out.guide + out.rotation + out.inside + out.proximity;
}

// ---------------------------------------------------------------------------------------------
// the driver

Eigen::Vector3d DriverGeometry::lateral() const {
  return pose_from_z_axis(Eigen::Vector3d::Zero(), axis).linear().col(0);
}

Pose DriverGeometry::base_pose(double travel, double rotation, double guide) const {
  const Eigen::Vector3d d = axis.normalized();
  const Eigen::Vector3d origin =
      entry - d * (standoff + needle_length) + d * travel + lateral() * guide;
  Pose p = pose_from_z_axis(origin, d);
  p.rotate(Eigen::AngleAxisd(rotation, Eigen::Vector3d::UnitZ()));
  return p;
}

std::vector<DriverCommand> plan_schedule(const CemPlan& plan, const CemSettings& s, double h) {
  assert(h > 0.0);
  std::vector<DriverCommand> out;
  DriverCommand c;
  const double dv = s.insertion_speed * h;
  const double dr = s.max_roll_speed * h;
  for (int k = 0; k < plan.segments(); ++k) {
    // rotation first, insertion paused
    const double goal = plan.flip[k] ? kPi : 0.0;
    while (std::abs(goal - c.rotation) > 1e-12) {
      c.rotation += std::clamp(goal - c.rotation, -dr, dr);
      out.push_back(c);
    }
    // then insertion with the guide moving in proportion ("contour mode")
    const double start_travel = c.travel, start_guide = c.guide;
    const double len = std::max(0.0, plan.insertion[k]);
    const int steps = std::max(1, static_cast<int>(std::ceil(len / dv - 1e-9)));
    for (int i = 1; i <= steps; ++i) {
      const double u = static_cast<double>(i) / steps;
      c.travel = start_travel + len * u;
      c.guide = start_guide + plan.guide[k] * u;
      out.push_back(c);
    }
  }
  return out;
}

CemRollout rollout_plan(const sim::Model& model, const DriverGeometry& g, const CemPlan& plan,
                        const Eigen::Vector3d& target, const std::vector<PointObstacle>& obstacles,
                        const CemSettings& s) {
  CemRollout r;
  r.commands = plan_schedule(plan, s, model.solver.time_step);
  // a fresh simulation per rollout: Simulation::reset() restores the state but not the tissue
  // solver's stale factor nor the needle-tissue compliance cache (keyed by tissue-point ids,
  // which restart at reset), so a reset-based rollout would depend on the one before it
  sim::Model m = model;
  // several rollouts already run side by side, one per core: their steps stay on one thread
  if (s.workers > 1) m.solver.tissue.threads = 1;
  sim::Simulation sim(std::move(m), g.base_pose(0.0, 0.0, 0.0));
  const auto tip = [&] {
    const Eigen::Matrix3Xd& x = sim.state().needle.x;
    return Eigen::Vector3d(x.col(x.cols() - 1));
  };
  r.tip_path.reserve(r.commands.size() + 1);
  r.tip_path.push_back(tip());
  for (const DriverCommand& c : r.commands) {
    sim::StepInputs in;
    in.needle_base = g.base_pose(c.travel, c.rotation, c.guide);
    sim.step(in);
    if (sim.paused()) {
      r.cost.failed = true;
      r.cost.total = std::numeric_limits<double>::infinity();
      return r;
    }
    r.tip_path.push_back(tip());
  }
  r.tip_final = tip();
  const Eigen::Matrix3Xd& nx = sim.state().needle.x;
  for (int i = 0; i < nx.cols(); ++i) r.needle_final.push_back(nx.col(i));
  plan_step_costs(plan, s, r.cost);
  final_costs(r.tip_final, r.needle_final, tissue_compression(sim.state().x, model.mesh.nodes),
              target, obstacles, s, r.cost);
  return r;
}

// ---------------------------------------------------------------------------------------------
// the cross-entropy method

CemPlanResult cem_plan(const sim::Model& model, const DriverGeometry& g,
                       const Eigen::Vector3d& target, const std::vector<PointObstacle>& obstacles,
                       const CemSettings& s) {
  const auto t0 = std::chrono::steady_clock::now();
  CemPlanResult res;
  const int K = std::max(1, s.segments);
  const int N = std::max(2, s.samples);
  const int E = std::clamp(s.elites, 1, N);
  const double depth = g.depth(target);
  const Eigen::Vector3d lat = g.lateral();

  // the model's curvature: one straight rollout at 0° (for the tracker's prediction)
  {
    CemPlan straight;
    straight.insertion.assign(K, depth / K);
    straight.insertion[0] += g.standoff;
    straight.flip.assign(K, 0);
    straight.guide.assign(K, 0.0);
    CemRollout r = rollout_plan(model, g, straight, target, obstacles, s);
    ++res.samples;
    if (!r.cost.failed) {
      const double d = g.depth(r.tip_final), x = (r.tip_final - g.entry).dot(lat);
      if (d > 1e-3) res.curvature = 2.0 * x / (d * d);  // circular arc: x ≈ κ d² / 2
    }
  }

  // the distributions: Gaussian ℓ_k and Δg_k, Bernoulli r_k
  Eigen::VectorXd ins_mean = Eigen::VectorXd::Constant(K, depth / K);
  ins_mean[0] += g.standoff;
  Eigen::VectorXd ins_std = Eigen::VectorXd::Constant(K, s.initial_insertion_std);
  Eigen::VectorXd guide_mean = Eigen::VectorXd::Zero(K);
  Eigen::VectorXd guide_std = Eigen::VectorXd::Constant(K, s.initial_guide_std);
  Eigen::VectorXd flip_p = Eigen::VectorXd::Constant(K, s.initial_flip_probability);

  const auto clamp_plan = [&](CemPlan& p) {
    double gsum = 0.0;
    for (int k = 0; k < K; ++k) {
      p.insertion[k] = std::max(p.insertion[k], 0.5e-3);
      const double next = std::clamp(gsum + p.guide[k], -s.max_guide, s.max_guide);
      p.guide[k] = next - gsum;
      gsum = next;
    }
  };

  CemRollout best;
  CemPlan best_plan;
  best.cost.total = std::numeric_limits<double>::infinity();
  const int workers = std::max(1, s.workers);
  for (int it = 0; it < s.max_iterations; ++it) {
    // sample N plans; plan 0 is the current mean (flips rounded), so the mean is always scored
    std::vector<CemPlan> plans(N);
    for (int i = 0; i < N; ++i) {
      std::mt19937_64 rng(mix(s.seed, static_cast<uint64_t>(it), static_cast<uint64_t>(i)));
      std::normal_distribution<double> normal(0.0, 1.0);
      std::uniform_real_distribution<double> uni(0.0, 1.0);
      CemPlan& p = plans[i];
      p.insertion.resize(K);
      p.flip.resize(K);
      p.guide.resize(K);
      for (int k = 0; k < K; ++k) {
        if (i == 0) {
          p.insertion[k] = ins_mean[k];
          p.guide[k] = guide_mean[k];
          p.flip[k] = flip_p[k] >= 0.5 ? 1 : 0;
        } else {
          p.insertion[k] = ins_mean[k] + ins_std[k] * normal(rng);
          p.guide[k] = guide_mean[k] + guide_std[k] * normal(rng);
          p.flip[k] = uni(rng) < flip_p[k] ? 1 : 0;
        }
      }
      clamp_plan(p);
    }
    // run them on `workers` threads, each a fixed set of indices (i mod workers)
    std::vector<CemRollout> outs(N);
    std::vector<std::thread> pool;
    for (int w = 0; w < workers; ++w) {
      pool.emplace_back([&, w] {
        for (int i = w; i < N; i += workers) {
          if (s.cancel && s.cancel->load(std::memory_order_relaxed)) {
            outs[i].cost.total = std::numeric_limits<double>::infinity();
            continue;
          }
          outs[i] = rollout_plan(model, g, plans[i], target, obstacles, s);
        }
      });
    }
    for (std::thread& t : pool) t.join();
    if (s.cancel && s.cancel->load(std::memory_order_relaxed)) {
      res.cancelled = true;
      break;
    }
    res.samples += N;
    // elites in index order of ties (stable sort on cost)
    std::vector<int> order(N);
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return outs[a].cost.total < outs[b].cost.total; });
    if (outs[order[0]].cost.total < best.cost.total) {
      best = outs[order[0]];
      best_plan = plans[order[0]];
    }
    res.best_cost.push_back(best.cost.total);
    res.iterations = it + 1;
    // refit from the elites, smoothed
    const double a = s.smoothing;
    bool converged = true;
    for (int k = 0; k < K; ++k) {
      double im = 0, gm = 0, fp = 0;
      for (int e = 0; e < E; ++e) {
        im += plans[order[e]].insertion[k];
        gm += plans[order[e]].guide[k];
        fp += plans[order[e]].flip[k];
      }
      im /= E;
      gm /= E;
      fp /= E;
      double iv = 0, gv = 0;
      for (int e = 0; e < E; ++e) {
        iv += std::pow(plans[order[e]].insertion[k] - im, 2);
        gv += std::pow(plans[order[e]].guide[k] - gm, 2);
      }
      const double is = std::sqrt(iv / E), gs = std::sqrt(gv / E);
      ins_mean[k] = a * im + (1 - a) * ins_mean[k];
      guide_mean[k] = a * gm + (1 - a) * guide_mean[k];
      ins_std[k] = std::max(s.min_std, a * is + (1 - a) * ins_std[k]);
      guide_std[k] = std::max(s.min_std, a * gs + (1 - a) * guide_std[k]);
      flip_p[k] = a * fp + (1 - a) * flip_p[k];
      if (ins_std[k] > s.converged_std || guide_std[k] > s.converged_std ||
          std::min(flip_p[k], 1.0 - flip_p[k]) > s.converged_probability) {
        converged = false;
      }
    }
    if (converged) {
      res.converged = true;
      break;
    }
  }
  res.plan = best_plan;
  res.rollout = std::move(best);
  if (res.rollout.cost.failed) {
    res.warnings.push_back("cem-planning: every sampled plan made the planning model diverge");
  } else if (res.rollout.cost.target_error > s.unreachable_error) {
    res.warnings.push_back("cem-planning: target unreachable within the guide and bevel limits: "
                           "the best plan misses it by " +
                           mm(res.rollout.cost.target_error) + " in the planning model");
  }
  if (!res.rollout.cost.failed && res.rollout.cost.inside_count > 0) {
    res.warnings.push_back("cem-planning: the best plan passes through an obstacle (" +
                           std::to_string(res.rollout.cost.inside_count) + " needle points)");
  }
  res.wall_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

// ---------------------------------------------------------------------------------------------
// the tracker

CemPlanningAssistant::CemPlanningAssistant(const CemAssistantParams& params,
                                           sim::Model planning_model)
    : p_(params), model_(std::move(planning_model)) {}

CemPlanningAssistant::~CemPlanningAssistant() = default;

const CemPlanResult& CemPlanningAssistant::plan() {
  set_plan(cem_plan(model_, p_.geometry, p_.target, p_.obstacles, p_.settings));
  return result_;
}

void CemPlanningAssistant::set_plan(CemPlanResult result) {
  result_ = std::move(result);
  // the depth below which no obstacle point lies (plus the margin): the tracker follows the
  // planned path down to it, then aims at the target
  clear_depth_ = -std::numeric_limits<double>::infinity();
  for (const PointObstacle& o : p_.obstacles) {
    for (const Eigen::Vector3d& q : o.points) {
      clear_depth_ = std::max(clear_depth_, p_.geometry.depth(q) + p_.settings.obstacle_margin);
    }
  }
  planned_ = true;
  cmd_ = DriverCommand{};
  bevel_ = result_.plan.flip.empty() ? 0 : result_.plan.flip[0];
  overridden_ = false;
  last_flip_travel_ = -1.0;
  last_sample_time_ = -1.0;
  last_update_time_ = -1.0;
  done_ = false;
}

Pose CemPlanningAssistant::command_pose() const {
  return p_.geometry.base_pose(cmd_.travel, cmd_.rotation, cmd_.guide);
}

double CemPlanningAssistant::plan_guide_at(double travel) const {
  // the plan's guide offset as a function of insertion travel (piecewise linear per segment)
  double t = 0.0, gsum = 0.0;
  const CemPlan& p = result_.plan;
  for (int k = 0; k < p.segments(); ++k) {
    const double len = std::max(0.0, p.insertion[k]);
    if (travel <= t + len) {
      const double u = len > 0.0 ? (travel - t) / len : 1.0;
      return gsum + p.guide[k] * std::clamp(u, 0.0, 1.0);
    }
    t += len;
    gsum += p.guide[k];
  }
  return gsum;
}

Eigen::Vector3d CemPlanningAssistant::plan_tip_at_depth(double depth) const {
  // the planned tip where it first reaches `depth` (interpolated), or its end
  const std::vector<Eigen::Vector3d>& path = result_.rollout.tip_path;
  if (path.empty()) return p_.geometry.entry + p_.geometry.axis.normalized() * depth;
  for (size_t i = 1; i < path.size(); ++i) {
    const double d0 = p_.geometry.depth(path[i - 1]), d1 = p_.geometry.depth(path[i]);
    if (d1 >= depth && d1 > d0) {
      const double u = std::clamp((depth - d0) / (d1 - d0), 0.0, 1.0);
      return path[i - 1] + u * (path[i] - path[i - 1]);
    }
  }
  return path.back();
}

Assistance CemPlanningAssistant::update(const Measurements& m) {
  if (!planned_) plan();
  Assistance a;
  a.planned_path = result_.rollout.tip_path;
  a.warnings = result_.warnings;
  const CemSettings& s = p_.settings;
  const DriverGeometry& g = p_.geometry;
  const Eigen::Vector3d axis = g.axis.normalized();
  const Eigen::Vector3d lat = g.lateral();
  const double target_depth = g.depth(p_.target);
  const double target_lat = (p_.target - g.entry).dot(lat);
  last_.flipped = false;
  // the controller period: the time since the last update (the first one: the setting's)
  const double dt = last_update_time_ < 0.0 ? s.control_period
                                            : std::clamp(m.time - last_update_time_, 0.0, 0.1);
  last_update_time_ = m.time;
  if (!m.tip) {
    a.stale = true;
    a.warnings.push_back("cem-planning: no tip measurement yet: holding");
    last_.command = cmd_;
    return a;
  }
  a.valid = true;
  if (m.tip_age > s.stale_after) {
    a.stale = true;
    a.warnings.push_back("cem-planning: tip tracker silent for " +
                         std::to_string(static_cast<int>(m.tip_age * 1e3)) +
                         " ms: motion stopped (stale)");
    last_.command = cmd_;
    return a;
  }
  const Eigen::Vector3d tip = m.tip->position;
  const Eigen::Vector3d dir = m.tip->direction.normalized();
  const double depth = g.depth(tip);
  const double remaining = std::max(0.0, target_depth - depth);
  a.tip_target_distance = (tip - p_.target).norm();
  a.remaining_depth = remaining;
  if (depth >= target_depth) done_ = true;

  // the bevel: the plan's at this travel unless the prediction says it misses (MPC step) —
  // evaluated on fresh EM samples only
  const double travel = cmd_.travel;
  int plan_bevel = 0;
  {
    double t = 0.0;
    for (int k = 0; k < result_.plan.segments(); ++k) {
      plan_bevel = result_.plan.flip[k];
      t += std::max(0.0, result_.plan.insertion[k]);
      if (travel < t) break;
    }
  }
  const double x = (tip - g.entry).dot(lat);
  const double along = std::max(1e-6, dir.dot(axis));
  const double theta = dir.dot(lat) / along;  // lateral slope dx/dd
  const double kappa = result_.curvature;     // towards +lateral at 0°
  const auto predict = [&](int bevel) {
    const double sigma = bevel ? -1.0 : 1.0;
    return x + theta * remaining + 0.5 * sigma * kappa * remaining * remaining - target_lat;
  };
  // following the plan from here: the plan's end corrected by the deviation from it
  const Eigen::Vector3d ref = plan_tip_at_depth(depth);
  const Eigen::Vector3d ref2 = plan_tip_at_depth(depth + 1e-3);
  const double ref_lat = (ref - g.entry).dot(lat);
  const double ref_theta = (ref2 - ref).dot(lat) / std::max(1e-6, (ref2 - ref).dot(axis));
  const double plan_end_lat = (plan_tip_at_depth(target_depth) - g.entry).dot(lat);
  const double follow_pred =
      plan_end_lat + (x - ref_lat) + (theta - ref_theta) * remaining - target_lat;
  last_.reference_lateral = ref_lat;
  if (m.tip_fresh && m.tip->time != last_sample_time_ && !done_) {
    last_sample_time_ = m.tip->time;
    int want = bevel_;
    if (depth < clear_depth_) {
      // above an obstacle's deepest point: track the planned path (which goes round it), with
      // the prediction at the look-ahead depth d + H against the plan's tip there
      const double r = std::min(s.obstacle_horizon, std::max(0.0, target_depth - depth));
      const double aim = (plan_tip_at_depth(depth + r) - g.entry).dot(lat);
      const double follow = (x - ref_lat) + (theta - ref_theta) * r;
      const auto predict_aim = [&](int bevel) {
        const double sigma = bevel ? -1.0 : 1.0;
        return x + theta * r + 0.5 * sigma * kappa * r * r - aim;
      };
      if (std::abs(follow) <= s.band) {
        want = plan_bevel;
      } else {
        want = std::abs(predict_aim(0)) <= std::abs(predict_aim(1)) ? 0 : 1;
      }
    } else if (!overridden_ && std::abs(follow_pred) <= s.band) {
      want = plan_bevel;
    } else if (overridden_ && std::abs(predict(bevel_)) <= s.band) {
      want = bevel_;
    } else {
      // bang-bang: the side whose terminal prediction is nearer the target
      want = std::abs(predict(0)) <= std::abs(predict(1)) ? 0 : 1;
      overridden_ = true;
    }
    // the constraint of the predictive step: a side whose arc over the horizon comes within
    // the margin of an obstacle is not taken when the other side's arc does not
    if (!p_.obstacles.empty()) {
      const auto arc_hits = [&](int bevel) {
        const double sigma = bevel ? -1.0 : 1.0;
        const double horizon = std::min(remaining, s.obstacle_horizon);
        const Eigen::Vector3d off = tip - g.entry - lat * x - axis * depth;  // off-plane part
        for (double r = 0.0; r <= horizon + 1e-12; r += 0.5e-3) {
          const double xl = x + theta * r + 0.5 * sigma * kappa * r * r;
          const Eigen::Vector3d q = g.entry + off + axis * (depth + r) + lat * xl;
          for (const PointObstacle& o : p_.obstacles) {
            if (o.contains(q) || obstacle_distance(q, o) < s.obstacle_margin) return true;
          }
        }
        return false;
      };
      if (arc_hits(want) && !arc_hits(1 - want)) {
        want = 1 - want;
        overridden_ = true;
      }
    }
    const bool may_flip = remaining > s.freeze_depth &&
                          (last_flip_travel_ < 0.0 || travel - last_flip_travel_ >= s.min_flip_travel);
    if (want != bevel_ && may_flip) {
      bevel_ = want;
      last_flip_travel_ = travel;
      last_.flipped = true;
    }
  }
  last_.predicted_keep = overridden_ ? predict(bevel_) : follow_pred;
  last_.predicted_flip = predict(1 - bevel_);

  // the next command: rotate (insertion paused) or advance with the plan's guide
  rotation_target_ = bevel_ ? kPi : 0.0;
  a.suggestion = Suggestion{};
  if (std::abs(rotation_target_ - cmd_.rotation) > 1e-9) {
    const double dr = s.max_roll_speed * dt;
    cmd_.rotation += std::clamp(rotation_target_ - cmd_.rotation, -dr, dr);
  } else if (!done_) {
    cmd_.travel += s.insertion_speed * dt;
    cmd_.guide = std::clamp(plan_guide_at(cmd_.travel), -s.max_guide, s.max_guide);
  }
  last_.command = cmd_;
  last_.done = done_;
  // the suggestion as increments from what the robot reports
  const double reported_guide = (m.base_pose.translation() - g.base_pose(m.insertion, 0.0, 0.0).translation()).dot(lat);
  a.suggestion.insertion = cmd_.travel - m.insertion;
  a.suggestion.rotation = cmd_.rotation - m.rotation;
  a.suggestion.base_translation = lat * (cmd_.guide - reported_guide);
  a.suggestion.base_pose = command_pose();  // the tracker's own schedule (autonomous mode)
  a.suggestion.any = std::abs(a.suggestion.insertion) > 1e-9 ||
                     std::abs(a.suggestion.rotation) > 1e-9 ||
                     a.suggestion.base_translation.norm() > 1e-9;
  {
    std::ostringstream text;
    if (done_) {
      text << "target depth reached";
    } else if (std::abs(a.suggestion.rotation) > 1e-9) {
      text << "rotate to " << (bevel_ ? 180 : 0) << " deg";
    } else {
      text << "insert " << mm(remaining) << ", guide to " << mm(cmd_.guide);
    }
    a.suggestion.text = text.str();
  }
  // predicted path: a circular arc from the tip with the chosen bevel to the target depth
  {
    const double sigma = bevel_ ? -1.0 : 1.0;
    const int n = std::max(2, static_cast<int>(std::ceil(remaining / 1e-3)) + 1);
    for (int i = 0; i < n; ++i) {
      const double r = remaining * i / (n - 1);
      const double xl = x + theta * r + 0.5 * sigma * kappa * r * r;
      const Eigen::Vector3d off = tip - g.entry - lat * x - axis * depth;  // off-plane part
      a.predicted_path.push_back(g.entry + off + axis * (depth + r) + lat * xl);
    }
    a.predicted_miss = overridden_ ? predict(bevel_) : follow_pred;
  }
  return a;
}

}  // namespace acus::guidance

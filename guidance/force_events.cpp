#include "guidance/force_events.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdio>

namespace acus::guidance {

// ---------------------------------------------------------------------------------------------
// [SECTION] Kalman velocity estimate

KalmanCv::KalmanCv(const KalmanCvParams& params) : params_(params) {
  assert(params.period > 0.0 && params.measurement_noise > 0.0 && params.accel_noise >= 0.0);
}

void KalmanCv::reset(double p, double v) {
  x_ << p, v;
  // wide prior: the first readings set the state
  P_ << 1.0, 0.0, 0.0, 1.0;
  K_.setZero();
  started_ = true;
}

void KalmanCv::update(double y) {
  if (!started_) {
    reset(y, 0.0);
    P_(0, 0) = params_.measurement_noise * params_.measurement_noise;
    return;
  }
  const double T = params_.period;
  // x_{k+1} = A x_k + G γ_k with A = [[1, T], [0, 1]], G = (T²/2, T)ᵀ (seed 002, slide
  // "III - Layer change detection"); γ white with variance σ_γ², so Q = G Gᵀ σ_γ²
  Eigen::Matrix2d A;
  A << 1.0, T, 0.0, 1.0;
  const Eigen::Vector2d G(0.5 * T * T, T);
  const double q = params_.accel_noise * params_.accel_noise;
  x_ = A * x_;
  P_ = A * P_ * A.transpose() + G * G.transpose() * q;
  // y_k = C x_k + w_k with C = (1 0), w white with variance σ_w² (same slide)
  const double r = params_.measurement_noise * params_.measurement_noise;
  const double s = P_(0, 0) + r;            // innovation variance C P Cᵀ + R
  K_ = P_.col(0) / s;                       // K = P Cᵀ / s
  const double innovation = y - x_(0);
  x_ += K_ * innovation;
  P_ = (Eigen::Matrix2d::Identity() - K_ * Eigen::RowVector2d(1.0, 0.0)) * P_;
  P_ = 0.5 * (P_ + P_.transpose());
}

Eigen::Vector2d kalman_cv_steady_gain(double period, double accel_noise,
                                      double measurement_noise) {
  // tracking index Λ = σ_γ T² / σ_w and the α–β gains of the steady-state Kalman filter of the
  // piecewise-constant white-acceleration model (Kalata 1984) — the same model as seed 002's
  // slide "III - Layer change detection"
  const double lam = accel_noise * period * period / measurement_noise;
  const double root = std::sqrt(lam * lam + 8.0 * lam);
  const double alpha = -(lam * lam + 8.0 * lam - (lam + 4.0) * root) / 8.0;
  const double beta = (lam * lam + 4.0 * lam - lam * root) / 4.0;
  return {alpha, beta / period};
}

// ---------------------------------------------------------------------------------------------
// [SECTION] Kelvin–Voigt recursive least squares

KelvinVoigtRls::KelvinVoigtRls(const KelvinVoigtRlsParams& params) : params_(params) {
  assert(params.forgetting > 0.0 && params.forgetting <= 1.0);
  reset(0.0);
}

void KelvinVoigtRls::reset(double p0) {
  p0_ = p0;
  theta_ = params_.initial_theta;
  P_ = Eigen::Matrix2d::Identity() * params_.initial_covariance;
}

double KelvinVoigtRls::predict(double p, double v) const {
  // ŷ_k = Φ_kᵀ Θ_{k−1}, Φ_k = [p_k − p_0, v_k] (seed 002, "II - Tissue elasticity estimation")
  return theta_(0) * (p - p0_) + theta_(1) * v;
}

double KelvinVoigtRls::update(double p, double v, double y) {
  const Eigen::Vector2d phi(p - p0_, v);
  // e_k = y_k − Φ_kᵀ Θ_{k−1} (seed 002)
  const double e = y - phi.dot(theta_);
  // L_k = P_{k−1} Φ_k / (λ + Φ_kᵀ P_{k−1} Φ_k) (seed 002)
  const Eigen::Vector2d Pphi = P_ * phi;
  const double lambda = params_.forgetting;
  const Eigen::Vector2d L = Pphi / (lambda + phi.dot(Pphi));
  // Θ_k = Θ_{k−1} + L_k e_k (seed 002)
  theta_ += L * e;
  // P_k = (P_{k−1} − L_k Φ_kᵀ P_{k−1}) / λ (the standard RLS covariance update with forgetting
  // that goes with seed 002's gain)
  P_ = (P_ - L * Pphi.transpose()) / lambda;
  P_ = 0.5 * (P_ + P_.transpose());
  // keep P bounded when the regressor stops exciting a direction (constant velocity): without
  // it 1/λ^n blows the unexcited direction up ("covariance wind-up")
  const double cap = params_.initial_covariance;
  if (P_.trace() > 2.0 * cap) P_ *= 2.0 * cap / P_.trace();
  return e;
}

// ---------------------------------------------------------------------------------------------
// [SECTION] Layer-change (puncture) detector

PunctureDetector::PunctureDetector(const PunctureDetectorParams& params) : params_(params) {}

void PunctureDetector::start_phase(double f, double t) {
  phase_force_ = f;
  phase_peak_ = f;
  (void)t;
}

double PunctureDetector::error_sigma() const { return std::sqrt(var_); }

bool PunctureDetector::update(double f, double f_prev, double e, double t) {
  const double sigma = std::sqrt(var_);
  const bool risen = phase_peak_ - phase_force_ >= params_.min_rise;
  const bool drop = f - f_prev < -params_.min_drop;
  const bool surprise =
      samples_ >= 5 && e < -std::max(params_.min_error, params_.error_sigmas * sigma);
  const bool ready = t - last_detection_ >= params_.refractory;
  if (risen && drop && surprise && ready) {
    last_detection_ = t;
    return true;
  }
  // the running error variance learns from ordinary samples only: jumps (a sliding point that
  // starts to slip, the lag of the RLS behind a steep rise) are not noise and would blind the
  // detector
  if (std::abs(e) <= params_.sigma_cap) {
    var_ = samples_ == 0 ? e * e
                         : params_.sigma_memory * var_ + (1.0 - params_.sigma_memory) * e * e;
    ++samples_;
  }
  phase_peak_ = std::max(phase_peak_, f);
  return false;
}

// ---------------------------------------------------------------------------------------------
// [SECTION] Friction: hinge fit

HingeFit fit_hinge(const std::vector<double>& s, const std::vector<double>& f, int grid) {
  HingeFit best;
  const size_t n = std::min(s.size(), f.size());
  if (n < 6 || grid < 1) return best;
  const double s0 = s.front();
  const double s1 = *std::max_element(s.begin(), s.begin() + static_cast<long>(n));
  if (!(s1 > s0)) return best;
  double best_sse = 1e300;
  // candidates: the breakpoint at s1 (a single line) and `grid` points inside
  for (int g = 0; g <= grid; ++g) {
    const double sc = g == grid ? s1 : s0 + (s1 - s0) * (g + 0.5) / grid;
    // f = a + μ (s − s0) + β max(0, s − sc), β = k − μ: linear least squares in (a, μ, β)
    Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d row(1.0, s[i] - s0, std::max(0.0, s[i] - sc));
      N += row * row.transpose();
      b += row * f[i];
    }
    Eigen::Vector3d x;
    if (g == grid || N(2, 2) < 1e-18) {
      const Eigen::Matrix2d N2 = N.topLeftCorner<2, 2>();
      if (std::abs(N2.determinant()) < 1e-30) continue;
      const Eigen::Vector2d x2 = N2.ldlt().solve(b.head<2>());
      x << x2(0), x2(1), 0.0;
    } else {
      Eigen::LDLT<Eigen::Matrix3d> ldlt(N);
      if (ldlt.info() != Eigen::Success || std::abs(N.determinant()) < 1e-40) continue;
      x = ldlt.solve(b);
    }
    double sse = 0.0;
    for (size_t i = 0; i < n; ++i) {
      const double r = f[i] - (x(0) + x(1) * (s[i] - s0) + x(2) * std::max(0.0, s[i] - sc));
      sse += r * r;
    }
    if (sse < best_sse) {
      best_sse = sse;
      best.ok = true;
      best.intercept = x(0);
      best.friction_slope = x(1);
      best.stiffness_slope = x(1) + x(2);
      best.breakpoint = sc;
    }
  }
  if (best.ok) best.rms = std::sqrt(best_sse / static_cast<double>(n));
  return best;
}

// ---------------------------------------------------------------------------------------------
// [SECTION] Parametrisation

double friction_span_for(double constraint_distance) {
  return std::max(4e-3, 2.0 * constraint_distance);
}

void correct_materials(const std::vector<LayerEstimate>& measured,
                       const std::vector<LayerEstimate>& model,
                       std::vector<sim::Material>& layers) {
  for (size_t i = 0; i < layers.size() && i < measured.size() && i < model.size(); ++i) {
    const LayerEstimate& e = measured[i];
    const LayerEstimate& me = model[i];
    if (!e.punctured || !me.punctured) continue;
    sim::Material& m = layers[i];
    if (m.rigid) continue;
    m.puncture_force = std::max(0.0, m.puncture_force + e.puncture_force - me.puncture_force);
    m.cutting_force = std::max(0.0, m.cutting_force + e.cutting_force - me.cutting_force);
    if (e.friction_known && me.friction_known) {
      m.friction = std::max(0.0, m.friction + e.friction - me.friction);
    }
    if (me.stiffness > 0.0 && e.stiffness > 0.0) m.young_modulus *= e.stiffness / me.stiffness;
  }
}

// ---------------------------------------------------------------------------------------------
// [SECTION] The assistant

double axial_force(const devices::FtSample& s, const Eigen::Vector3d& axis) {
  return -(s.frame.linear() * s.force).dot(axis.normalized());
}

ForceEventsAssistant::ForceEventsAssistant(const ForceEventsParams& params,
                                           std::vector<sim::Material> layers)
    : params_(params),
      layers_(std::move(layers)),
      kalman_(params.kalman),
      rls_(params.rls),
      detector_(params.detector) {
  estimates_.resize(layers_.size());
}

double ForceEventsAssistant::shaft_friction(double insertion) const {
  // friction on the shaft: Σ_j μ_j × (length of shaft inside layer j), the layers bounded by the
  // detected punctures (entry) and the hinge breakpoints (where the tip met the next layer)
  double total = 0.0;
  for (size_t j = 0; j < estimates_.size(); ++j) {
    const LayerEstimate& e = estimates_[j];
    if (!e.punctured || e.insertion >= insertion) continue;
    const double mu = e.friction_known ? e.friction : layers_[j].friction;
    // the layer ends where the tip met the next one (hinge), else at the next puncture
    double end = insertion;
    if (e.friction_known) {
      end = std::min(insertion, e.exit_insertion);
    } else if (j + 1 < estimates_.size() && estimates_[j + 1].punctured) {
      end = std::min(insertion, estimates_[j + 1].insertion);
    }
    total += mu * std::max(0.0, end - e.insertion);
  }
  return total;
}

void ForceEventsAssistant::close_segment() {
  // the segment since the last puncture: the punctured layer's friction slope and the force
  // level after the drop (intercept) -> cutting force
  const int layer = static_cast<int>(events_.size()) - 1;
  if (layer < 0 || layer >= static_cast<int>(estimates_.size())) return;
  LayerEstimate& e = estimates_[layer];
  const HingeFit fit = fit_hinge(seg_s_, seg_f_);
  if (!fit.ok) return;
  // the friction part needs samples of its own before the breakpoint (a tip that meets the next
  // layer at once gives no friction slope)
  int before = 0;
  for (double s : seg_s_) before += s < fit.breakpoint ? 1 : 0;
  e.after_force = fit.intercept;
  // friction before the cutting force: everything but this layer's own (not known yet)
  const double others = shaft_friction(seg_start_);
  e.cutting_force = fit.intercept - others;
  if (before >= 5 && fit.breakpoint - seg_s_.front() >= params_.min_friction_span) {
    e.friction_known = true;
    e.friction = std::max(0.0, fit.friction_slope);
    e.exit_insertion = fit.breakpoint;
    friction_ = e.friction;
  }
}

void ForceEventsAssistant::finish() {
  close_segment();
  seg_s_.clear();
  seg_f_.clear();
}

std::vector<sim::Material> ForceEventsAssistant::corrected_layers(
    const std::vector<LayerEstimate>& model) const {
  std::vector<sim::Material> out = layers_;
  correct_materials(estimates_, model, out);
  return out;
}

void ForceEventsAssistant::attach_model(std::unique_ptr<sim::Simulation> model,
                                        const OnlineModelParams& p) {
  model_ = std::move(model);
  online_ = p;
  initial_puncture_.clear();
  if (model_) {
    for (const sim::Material& l : model_->model().layers) {
      initial_puncture_.push_back(l.puncture_force);
    }
  }
  online_updates_.clear();
  pending_.clear();
  win_layer_ = -1;
  model_problem_.clear();
}

void ForceEventsAssistant::step_model(const Measurements& m) {
  if (!model_ || model_->paused()) return;
  // the model follows the robot's base pose, one step of its own per elapsed time step
  const double h = model_->model().solver.time_step;
  sim::StepInputs in;
  in.needle_base = m.base_pose;
  while (!model_->paused() && model_->state().time + 0.5 * h <= m.time) model_->step(in);
  if (model_->paused() && model_problem_.empty()) model_problem_ = model_->last_report().problem;
}

void ForceEventsAssistant::set_model_law(int layer, const sim::LayerInteraction& li, double time,
                                         const char* field, double before, double after) {
  std::string err;
  if (!model_->set_layer_interaction(layer, li, &err)) {
    // cannot happen with the clamped values below; kept as the model's problem if it does
    if (model_problem_.empty()) model_problem_ = err;
    return;
  }
  online_updates_.push_back({time, layer, field, before, after});
}

void ForceEventsAssistant::update_model_online(double f, double f_model, double insertion,
                                               double time, int detected,
                                               const Eigen::Vector3d& dir) {
  if (!model_ || model_->paused() || !online_.enabled) return;
  const sim::State& st = model_->state();
  const sim::InteractionState& is = st.interaction;
  const int n = static_cast<int>(model_->model().layers.size());
  auto law = [&](int j) { return sim::layer_interaction_of(model_->model().layers[j]); };
  auto rigid = [&](int j) { return model_->model().layers[j].rigid; };
  // 1. event-driven puncture
  if (online_.event_punctures && detected >= 0 && detected < n && !rigid(detected) &&
      !is.punctured[detected]) {
    pending_.push_back(detected);
  }
  for (size_t i = 0; i < pending_.size();) {
    const int j = pending_[i];
    if (is.punctured[j]) {
      pending_.erase(pending_.begin() + static_cast<long>(i));  // it gave way by itself
      continue;
    }
    const bool pressing = is.anchor_layer == j && is.phase != sim::TipPhase::Outside;
    if (pressing) {
      sim::LayerInteraction li = law(j);
      const double push = std::max(0.0, -is.tip_force.dot(dir));
      const double before = li.puncture_force;
      li.puncture_force = std::min(before, 0.999 * push);
      set_model_law(j, li, time, "puncture_force", before, li.puncture_force);
      pending_.erase(pending_.begin() + static_cast<long>(i));
      continue;
    }
    ++i;
  }
  // 1b. hold: the model's next layer does not give way before the measurement shows it
  const int next = static_cast<int>(events_.size());
  if (online_.hold_punctures && next < n && next < static_cast<int>(initial_puncture_.size()) &&
      !rigid(next) && !is.punctured[next] && is.anchor_layer == next &&
      is.phase != sim::TipPhase::Outside) {
    const double push = std::max(0.0, -is.tip_force.dot(dir));
    sim::LayerInteraction li = law(next);
    const double cap = online_.hold_factor * initial_puncture_[next];
    if (push > 0.95 * li.puncture_force && li.puncture_force < cap) {
      const double before = li.puncture_force;
      li.puncture_force = std::min(cap, std::max(li.puncture_force, 1.1 * push));
      set_model_law(next, li, time, "puncture_force", before, li.puncture_force);
    }
  }
  // 2. and 3.: the layer both are cutting through, the model's tip at its cutting bound (its
  // force then follows the law: after a change the tissue must first take up the new load)
  const int j = static_cast<int>(events_.size()) - 1;
  const bool cutting = j >= 0 && j < n && !rigid(j) && settle_ < 0 && is.punctured[j] &&
                       is.anchor_layer == j && is.phase == sim::TipPhase::Inside &&
                       -is.tip_force.dot(dir) >= 0.98 * law(j).cutting_force;
  if (!cutting) {
    win_layer_ = -1;
    return;
  }
  if (win_layer_ != j) {
    win_layer_ = j;
    win_r_.clear();
    fr_s_.clear();
    fr_r_.clear();
    fr_cut0_ = law(j).cutting_force;
  }
  const double r = f - f_model;
  win_r_.push_back(r);
  // the friction window's residual without the cutting updates made since it began (the
  // model's force moved one-to-one with them)
  fr_s_.push_back(insertion);
  fr_r_.push_back(r + (law(j).cutting_force - fr_cut0_));
  const double period = model_->model().solver.time_step;
  if (static_cast<double>(win_r_.size()) * period < online_.interval - 1e-9) return;
  sim::LayerInteraction li = law(j);
  const sim::LayerInteraction old = li;
  double mean = 0.0;
  for (double v : win_r_) mean += v;
  mean /= static_cast<double>(win_r_.size());
  double cut = li.cutting_force + online_.cutting_gain * mean;
  win_r_.clear();
  bool friction_changed = false;
  const double span = fr_s_.back() - fr_s_.front();
  if (online_.friction && fr_s_.size() >= 6 && span >= params_.min_friction_span) {
    // least-squares slope of r against the insertion: the friction per length the model lacks
    double sm = 0.0, rm = 0.0;
    for (size_t i = 0; i < fr_s_.size(); ++i) {
      sm += fr_s_[i];
      rm += fr_r_[i];
    }
    sm /= static_cast<double>(fr_s_.size());
    rm /= static_cast<double>(fr_s_.size());
    double sxx = 0.0, sxy = 0.0;
    for (size_t i = 0; i < fr_s_.size(); ++i) {
      sxx += (fr_s_[i] - sm) * (fr_s_[i] - sm);
      sxy += (fr_s_[i] - sm) * (fr_r_[i] - rm);
    }
    if (sxx > 0.0) {
      const double mu = std::max(0.0, li.friction + online_.friction_gain * sxy / sxx);
      // the new bound applies to the model's sliding points in j at once: keep today's force
      // level, change only its slope
      int points = 0;
      for (const sim::SlidingPoint& sp : is.sliding) points += sp.layer == j ? 1 : 0;
      cut -= (mu - li.friction) * model_->model().interaction.constraint_distance * points;
      li.friction = mu;
      friction_changed = true;
    }
    fr_s_.clear();
    fr_r_.clear();
  }
  li.cutting_force = std::max(0.0, cut);
  if (friction_changed) {
    set_model_law(j, li, time, "friction", old.friction, li.friction);
  }
  set_model_law(j, li, time, "cutting_force", old.cutting_force, li.cutting_force);
  if (fr_s_.empty()) fr_cut0_ = li.cutting_force;
}

Assistance ForceEventsAssistant::update(const Measurements& m) {
  step_model(m);
  Assistance a;
  if (!m.base_force) {
    a.stale = true;
    a.warnings.push_back("no force reading yet: layer detection not started");
    return a;
  }
  const double age = m.time - m.base_force->world_time;
  if (age > params_.max_force_age) {
    // a silent sensor: the estimators hold; nothing is detected from old data
    a.valid = true;
    a.stale = true;
    char buf[128];
    std::snprintf(buf, sizeof buf,
                  "force sensor silent for %.0f ms: layer detection suspended", age * 1e3);
    a.warnings.push_back(buf);
    return a;
  }
  a.valid = true;
  // one sample per control period T (the seed's dt), on the sensor's own clock
  const bool new_sample = m.base_force->time > last_force_time_ &&
                          m.time - last_sample_time_ >= params_.period - 1e-9;
  if (new_sample) {
    last_sample_time_ = m.time;
    last_force_time_ = m.base_force->time;
    const double f = axial_force(*m.base_force, m.insertion_direction);
    const Eigen::Vector3d dir = m.insertion_direction.normalized();
    const double f_model =
        model_ ? -model_->state().interaction.base_force.dot(dir) : 0.0;
    int detected = -1;
    kalman_.update(m.insertion);
    const double p = kalman_.position();
    const double v = kalman_.velocity();
    if (!have_prev_) {
      rls_.reset(p);
      detector_.start_phase(f, m.time);
      seg_start_ = p;
      prev_force_ = f;
      have_prev_ = true;
      in_contact_ = false;
    }
    // the Kelvin–Voigt origin: the contact with the next layer, where the force starts to rise
    // above the phase's starting level (seed 002: f = k (p − p0) + d v for p > p0, 0 before)
    if (settle_ < 0 && !in_contact_ &&
        f - detector_.phase_start_force() > params_.contact_force) {
      in_contact_ = true;
      contact_force_ = prev_force_;
      rls_.reset(kalman_.position() - v * params_.period);  // the previous sample's position
    }
    const double y = f - contact_force_;
    const double predicted =
        in_contact_ ? rls_.predict(p, v) + contact_force_ : detector_.phase_start_force();
    double e = in_contact_ ? y - rls_.predict(p, v) : 0.0;
    if (settle_ > 0) {
      --settle_;
      e = 0.0;
      if (settle_ == 0) {
        // the new phase starts once the tissue's transient after the drop has passed
        rls_.reset(p);
        detector_.start_phase(f, m.time);
        seg_start_ = p;
        settle_ = -1;
        in_contact_ = false;
        contact_force_ = f;
      }
    } else if (detector_.update(f, prev_force_, e, m.time)) {
      const int layer = static_cast<int>(events_.size());
      detected = layer;
      // the previous segment (friction of the layer punctured before) ends at this puncture
      close_segment();
      seg_s_.clear();
      seg_f_.clear();
      DetectedEvent ev;
      ev.layer = layer;
      ev.layer_name = layer < static_cast<int>(layers_.size()) ? layers_[layer].name : "unknown";
      ev.time = m.time;
      ev.insertion = p;
      ev.force_drop = prev_force_ - f;
      events_.push_back(ev);
      if (layer < static_cast<int>(estimates_.size())) {
        LayerEstimate& le = estimates_[layer];
        le.punctured = true;
        le.detected_time = m.time;
        le.insertion = p;
        le.peak_force = prev_force_;
        le.stiffness = rls_.stiffness();
        le.damping = rls_.damping();
        le.shaft_friction = shaft_friction(p);
        le.puncture_force = le.peak_force - le.shaft_friction;
        le.cutting_force = f - le.shaft_friction;  // refined by the segment fit later
      }
      settle_ = std::max(1, params_.settle_samples);
      e = 0.0;
    } else if (in_contact_) {
      rls_.update(p, v, y);
    }
    if (settle_ < 0) {
      seg_s_.push_back(p);
      seg_f_.push_back(f);
    }
    trace_.time.push_back(m.time);
    trace_.insertion.push_back(p);
    trace_.velocity.push_back(v);
    trace_.force.push_back(f);
    trace_.predicted.push_back(predicted);
    trace_.error.push_back(e);
    trace_.stiffness.push_back(rls_.stiffness());
    trace_.damping.push_back(rls_.damping());
    trace_.friction.push_back(friction_);
    if (model_) {
      trace_.model_force.push_back(f_model);
      update_model_online(f, f_model, p, m.time, detected, dir);
    }
    prev_force_ = f;
  }
  // report: every detection so far, the newest last
  for (const DetectedEvent& ev : events_) {
    char buf[160];
    if (ev.layer < static_cast<int>(layers_.size())) {
      std::snprintf(buf, sizeof buf,
                    "puncture of %s detected at t = %.2f s, insertion %.1f mm (force drop %.2f N)",
                    ev.layer_name.c_str(), ev.time, ev.insertion * 1e3, ev.force_drop);
    } else {
      std::snprintf(buf, sizeof buf,
                    "unexpected layer change #%d at t = %.2f s (more than the %zu planned layers)",
                    ev.layer + 1, ev.time, layers_.size());
    }
    a.warnings.push_back(buf);
  }
  const size_t n = events_.size();
  a.suggestion.any = false;
  a.suggestion.text = n == 0                ? std::string("tip above the first layer")
                      : n < layers_.size() ? "tip in or above " + layers_[n].name +
                                                  " (after " + layers_[n - 1].name + ")"
                                           : std::string("every planned layer punctured");
  if (model_) {
    // the model's prediction: its force now (from parameters learned on earlier samples only)
    // and the push at which its next intact layer gives way
    const sim::InteractionState& is = model_->state().interaction;
    const Eigen::Vector3d dir = m.insertion_direction.normalized();
    char buf[200];
    std::snprintf(buf, sizeof buf, "; model force %.2f N", -is.base_force.dot(dir));
    a.suggestion.text += buf;
    const auto& ml = model_->model().layers;
    for (size_t j = 0; j < ml.size() && j < is.punctured.size(); ++j) {
      if (is.punctured[j] || ml[j].rigid) continue;
      std::snprintf(buf, sizeof buf, ", %s gives way at %.2f N (model)", ml[j].name.c_str(),
                    ml[j].puncture_force);
      a.suggestion.text += buf;
      break;
    }
    std::snprintf(buf, sizeof buf, ", %zu online updates", online_updates_.size());
    a.suggestion.text += buf;
    if (!model_problem_.empty()) {
      a.warnings.push_back("force-events model simulation stopped: " + model_problem_);
    }
  }
  return a;
}

}  // namespace acus::guidance

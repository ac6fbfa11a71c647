#pragma once
// Force-based event detection during a robotic needle insertion (seed 002_28ad65f3eb86429e,
// "Integration of a force sensor for online estimation of the behaviour of the system and
// parametrization of the real-time simulation during robotic needle insertion"; issue 7 item 5).
//
// The method sees only the base force sensor and the robot's insertion reading, sampled once per
// control period T (10 ms in the seed):
//   1. a Kalman filter with a constant-velocity model estimates the insertion velocity from the
//      insertion position (seed 002, "III - Layer change detection": p_{k+1} = p_k + T v_k +
//      T²/2 γ_k, v_{k+1} = v_k + T γ_k, y_k = C x_k + w_k);
//   2. recursive least squares with a forgetting factor λ fits the Kelvin–Voigt interaction
//      model f = k (p − p0) + d v (seed 002, "II - Tissue elasticity estimation": ŷ_k = Φ_kᵀ
//      Θ_{k−1}, Φ_k = [p_k − p0, v_k], e_k = y_k − ŷ_k, L_k = P Φ / (λ + Φᵀ P Φ));
//   3. a layer change (puncture) is detected when the force drops and the RLS a-priori error
//      e_k is far below the model's prediction (the stiffness phase ends: seed 002's phase 2);
//   4. after each puncture a hinge fit of the force against the insertion over the segment
//      since the previous one separates the friction slope (cutting through the punctured
//      layer: f = f_stiffness + f_friction + f_cutting, seed 002 eq. [1], with f_stiffness = 0)
//      from the next layer's stiffness rise; it gives the online friction estimate;
//   5. the per-layer estimates (puncture force, cutting force, friction per length, contact
//      stiffness) correct the method's own simulation parameters (LayerEstimate →
//      correct_materials), seed 002's "parametrization of the real-time simulation", between
//      insertions; and, with attach_model(), online: the method's own simulation runs along
//      the insertion and its current layer's interaction law is updated between its steps
//      (OnlineModelParams, sim::Simulation::set_layer_interaction).
//
// SI units throughout: m, s, N.

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "guidance/assistant.h"
#include "sim/model.h"
#include "sim/needle_tissue.h"
#include "sim/simulation.h"

namespace acus::guidance {

// ---------------------------------------------------------------------------------------------
// [SECTION] Kalman velocity estimate

/// Settings of the constant-velocity Kalman filter (seed 002).
struct KalmanCvParams {
  double period = 0.01;             // T [s]
  double accel_noise = 0.05;        // σ_γ: standard deviation of the white acceleration [m/s²]
  double measurement_noise = 1e-5;  // σ_w: standard deviation of the position reading [m]
};

/// Kalman filter on x = (p, v)ᵀ with A = [[1, T], [0, 1]], G = (T²/2, T)ᵀ, C = (1 0)
/// (seed 002, "III - Layer change detection").
class KalmanCv {
 public:
  explicit KalmanCv(const KalmanCvParams& params = {});
  /// Starts at position `p` [m] and velocity `v` [m/s] with a wide covariance.
  void reset(double p, double v = 0.0);
  /// One predict + correct with the position reading `y` [m] (the first call initialises).
  void update(double y);
  double position() const { return x_(0); }   // [m]
  double velocity() const { return x_(1); }   // [m/s]
  const Eigen::Matrix2d& covariance() const { return P_; }
  const Eigen::Vector2d& gain() const { return K_; }  // last Kalman gain (position, velocity)
  const KalmanCvParams& params() const { return params_; }

 private:
  KalmanCvParams params_;
  Eigen::Vector2d x_ = Eigen::Vector2d::Zero();
  Eigen::Matrix2d P_ = Eigen::Matrix2d::Identity();
  Eigen::Vector2d K_ = Eigen::Vector2d::Zero();
  bool started_ = false;
};

/// Steady-state Kalman gain (K_p, K_v) of that filter in closed form: the α–β filter of the
/// piecewise-constant white-acceleration model (Kalata 1984), with the tracking index
/// Λ = σ_γ T² / σ_w: α = −(Λ² + 8Λ − (Λ + 4)√(Λ² + 8Λ)) / 8, β = (Λ² + 4Λ − Λ√(Λ² + 8Λ)) / 4,
/// K = (α, β / T). Used by the tests as the independent reference.
Eigen::Vector2d kalman_cv_steady_gain(double period, double accel_noise, double measurement_noise);

// ---------------------------------------------------------------------------------------------
// [SECTION] Kelvin–Voigt recursive least squares

/// Settings of the RLS estimator.
struct KelvinVoigtRlsParams {
  double forgetting = 0.95;            // λ in (0, 1]
  double initial_covariance = 1e8;     // P_0 = p0·I (wide: the first samples set Θ)
  Eigen::Vector2d initial_theta = Eigen::Vector2d::Zero();  // Θ_0 = (k [N/m], d [N s/m])
};

/// Θ = (k, d) of f = k (p − p0) + d v by RLS with forgetting (seed 002, "II - Tissue elasticity
/// estimation").
class KelvinVoigtRls {
 public:
  explicit KelvinVoigtRls(const KelvinVoigtRlsParams& params = {});
  /// Restarts at the rest position `p0` [m] with Θ_0 and P_0 from the params.
  void reset(double p0);
  /// The prediction ŷ = Φᵀ Θ_{k−1} for the regressor at (p, v) [N], without updating.
  double predict(double p, double v) const;
  /// One update with the measured force y [N] at position p [m], velocity v [m/s]; returns the
  /// a-priori error e_k = y_k − Φ_kᵀ Θ_{k−1} [N].
  double update(double p, double v, double y);
  double stiffness() const { return theta_(0); }  // k [N/m]
  double damping() const { return theta_(1); }    // d [N s/m]
  const Eigen::Vector2d& theta() const { return theta_; }
  const Eigen::Matrix2d& covariance() const { return P_; }
  double rest_position() const { return p0_; }

 private:
  KelvinVoigtRlsParams params_;
  Eigen::Vector2d theta_ = Eigen::Vector2d::Zero();
  Eigen::Matrix2d P_ = Eigen::Matrix2d::Identity();
  double p0_ = 0.0;
};

// ---------------------------------------------------------------------------------------------
// [SECTION] Layer-change (puncture) detector

/// Settings of the puncture detector.
struct PunctureDetectorParams {
  double error_sigmas = 6.0;     // fire when e_k < −error_sigmas·σ_e (σ_e: running RMS of e)
  double min_error = 0.03;       // … and e_k < −min_error [N] (floor above the sensor noise)
  double min_drop = 0.03;        // … and f_k − f_{k−1} < −min_drop [N]
  double min_rise = 0.08;        // … after the force rose by this much in the current phase [N]
  double refractory = 0.05;      // no second detection within this time [s]
  double sigma_memory = 0.98;    // forgetting of the running error variance per sample
  double sigma_cap = 0.05;       // errors beyond this [N] (friction jumps, the stiffness rise
                                 // the RLS lags behind) do not enter σ_e: it measures noise
};

/// Decides, sample by sample, whether the stiffness phase just ended in a puncture.
class PunctureDetector {
 public:
  explicit PunctureDetector(const PunctureDetectorParams& params = {});
  /// Starts a new phase at force `f` [N] and time `t` [s] (after a detection, or at the start).
  void start_phase(double f, double t);
  /// Feeds one sample: force f [N], its previous sample f_prev [N], the RLS a-priori error e
  /// [N], time t [s]. True when a puncture is detected at this sample.
  bool update(double f, double f_prev, double e, double t);
  double error_sigma() const;            // running σ_e [N]
  double phase_start_force() const { return phase_force_; }
  double phase_peak_force() const { return phase_peak_; }
  const PunctureDetectorParams& params() const { return params_; }

 private:
  PunctureDetectorParams params_;
  double var_ = 0.0;
  int samples_ = 0;
  double phase_force_ = 0.0, phase_peak_ = 0.0;
  double last_detection_ = -1e9;
};

// ---------------------------------------------------------------------------------------------
// [SECTION] Friction: hinge fit of a post-puncture segment

/// A continuous two-piece line f(s) = a + μ (s − s_0) + (k − μ) max(0, s − s_c) fitted by least
/// squares over the breakpoint s_c: the cutting/friction part (slope μ) and the next layer's
/// stiffness rise (slope k) of the force between two punctures (seed 002 eq. [1]).
struct HingeFit {
  bool ok = false;
  double intercept = 0.0;     // a: force at the segment start s_0 [N]
  double friction_slope = 0.0;  // μ [N/m]
  double stiffness_slope = 0.0; // k [N/m] (equal to μ when no breakpoint helps)
  double breakpoint = 0.0;    // s_c [m]
  double rms = 0.0;           // residual RMS [N]
};

/// Fits the hinge to samples (s_i, f_i) (s = insertion [m], f = force [N]); the breakpoint is
/// searched on `grid` candidates between the first and last s. Needs at least 6 samples.
HingeFit fit_hinge(const std::vector<double>& s, const std::vector<double>& f, int grid = 60);

// ---------------------------------------------------------------------------------------------
// [SECTION] Per-layer estimates and the simulation's parametrisation

/// What the method learned about one layer (index in the expected order: skin, fat, …).
struct LayerEstimate {
  bool punctured = false;       // its puncture was detected
  double detected_time = 0.0;   // [s]
  double insertion = 0.0;       // insertion reading at the detection [m]
  double peak_force = 0.0;      // base force just before the drop [N]
  double after_force = 0.0;     // base force at the start of the next segment (fit) [N]
  double shaft_friction = 0.0;  // estimated friction on the shaft at the puncture [N]
  double puncture_force = 0.0;  // peak − shaft friction [N]
  double cutting_force = 0.0;   // after − shaft friction [N]
  double stiffness = 0.0;       // RLS k at the detection (contact stiffness) [N/m]
  double damping = 0.0;         // RLS d at the detection [N s/m]
  bool friction_known = false;  // the segment after the puncture has been fitted
  double friction = 0.0;        // friction per inserted length in this layer [N/m]
  double exit_insertion = 0.0;  // insertion where the tip met the next layer (hinge) [m]
};

/// One layer change the assistant reported.
struct DetectedEvent {
  int layer = -1;               // expected layer index (the n-th detection is layer n)
  std::string layer_name;
  double time = 0.0;            // [s]
  double insertion = 0.0;       // [m]
  double force_drop = 0.0;      // f_{k−1} − f_k [N]
};

/// Corrects the model's layer materials so that the estimator would see on the model what it
/// saw on the truth: `measured` are the estimates from the measurements, `model` the same
/// estimator's output on the model simulation's own force (its bias is the same on both, so
/// the difference cancels it). Puncture and cutting forces and friction move by (measured −
/// model); Young's modulus is scaled by k_measured / k_model (contact stiffness ∝ E at a fixed
/// geometry). A layer missing from either side, or a friction not estimated on both, is left as
/// it is; forces and friction stay >= 0.
void correct_materials(const std::vector<LayerEstimate>& measured,
                       const std::vector<LayerEstimate>& model,
                       std::vector<sim::Material>& layers);

// ---------------------------------------------------------------------------------------------
// [SECTION] The assistant

/// Settings of the force-event assistant.
struct ForceEventsParams {
  double period = 0.01;               // control period T: one force sample per period [s]
  KalmanCvParams kalman;
  KelvinVoigtRlsParams rls;
  PunctureDetectorParams detector;
  double max_force_age = 0.05;        // a force reading older than this is stale [s]
  int settle_samples = 3;             // samples after a drop before the new phase's origin is
                                      // taken (the tissue's transient)
  double min_friction_span = 4e-3;    // the friction slope is taken only from a segment that
                                      // cuts this far before the next layer's rise [m]; see
                                      // friction_span_for
  double contact_force = 0.03;        // rise above the phase's starting force that marks the
                                      // contact with the next layer: the Kelvin–Voigt origin p0
                                      // (seed 002: f = 0 while p <= p0) [N]
};

/// The shortest segment a friction slope is taken from when the shaft is bound to the tissue
/// every `constraint_distance` [m] (the method's own simulation's setting): the friction then
/// rises in steps, one per new sliding point, so a slope needs two steps (2 × the distance) to
/// mean anything; never below 4 mm.
double friction_span_for(double constraint_distance);

/// Samples of the estimator's time series (for plots and tests). `model_force` is the attached
/// model simulation's axial force at each sample (empty without a model).
struct ForceEventsTrace {
  std::vector<double> time, insertion, velocity, force, predicted, error, stiffness, damping,
      friction, model_force;
};

/// The online update of the method's own simulation (attach_model). The rule, per force sample
/// (r = measured − model axial force, both at the same time and commanded base pose):
///   1. puncture, event-driven (seed 002: "control of the model according to the detected
///      events"): when the detector reports layer j's puncture and the model's layer j is
///      still intact, the model's puncture force of j is lowered to its tip's current push
///      (times 0.999) once its tip presses on j, so the model gives way in its next step;
///   1b. hold: while the detector has not reported the puncture of the layer the model's tip
///      presses on, that layer's puncture force is kept 10% above the tip's push (up to
///      hold_factor × its initial value), so that the model does not give way before the
///      measurement does; with rule 1, the model's punctures follow the detected ones, and the
///      puncture force left in the model is the push its tip needed when the truth gave way;
///   2. cutting force: while both the measurement (the detected layer j, after the drop's
///      transient) and the model (tip inside j, j punctured) cut through layer j, the mean of r over each window of `interval` moves into j's cutting force
///      (× cutting_gain): the tip's axial row sits at the cutting bound, so the model's axial
///      reaction moves one-to-one with it;
///   3. friction: over the same phase, the slope of r against the insertion over a span of
///      at least ForceEventsParams::min_friction_span (r compensated for the cutting updates
///      made meanwhile) moves into j's friction per length (× friction_gain); the cutting
///      force is lowered by the step this adds to the model's force now (friction step ×
///      constraint distance × the model's sliding points in j), so that only the slope changes.
/// Only the layer being cut is changed, with values clamped to >= 0; E is not (a change of E
/// needs a new factor of the tissue and moves the whole phantom's equilibrium: between runs
/// only, correct_materials).
struct OnlineModelParams {
  bool enabled = true;          // false: the model only runs along (the un-updated reference)
  double interval = 0.1;        // window of the cutting update [s]
  double cutting_gain = 1.0;    // fraction of the window's mean residual taken [-]
  double friction_gain = 1.0;   // fraction of the residual's slope taken [-]
  bool event_punctures = true;  // rule 1
  bool hold_punctures = false;  // rule 1b
  double hold_factor = 2.0;     // the hold raises a puncture force to at most this × its
                                // initial value [-]
  bool friction = true;         // rule 3
};

/// One change the online rule made to the model.
struct OnlineUpdate {
  double time = 0.0;   // [s]
  int layer = -1;
  std::string field;   // "puncture_force", "cutting_force", "friction"
  double before = 0.0, after = 0.0;  // [N] or [N/m]
};

/// The force-event assistant: measurements in; out: the detected layer changes (as warnings
/// "puncture of <layer> detected at … mm"), the current layer in the suggestion text, the
/// stale flag when the force sensor stops reporting. It suggests no motion (the seed's method
/// observes the insertion, it does not steer).
class ForceEventsAssistant : public Assistant {
 public:
  /// `layers`: the layers the needle is expected to cross, top first (the plan's model; their
  /// values are the model simulation's initial, possibly mismatched, parameters).
  ForceEventsAssistant(const ForceEventsParams& params, std::vector<sim::Material> layers);

  const char* name() const override { return "force-events"; }
  Assistance update(const Measurements& m) override;
  /// Ends the insertion: fits the friction of the last segment.
  void finish();

  const std::vector<DetectedEvent>& events() const { return events_; }
  const std::vector<LayerEstimate>& estimates() const { return estimates_; }
  const ForceEventsTrace& trace() const { return trace_; }
  /// The model's layers corrected by the estimates against `model` (correct_materials).
  std::vector<sim::Material> corrected_layers(const std::vector<LayerEstimate>& model) const;
  const std::vector<sim::Material>& model_layers() const { return layers_; }
  double friction_estimate() const { return friction_; }  // [N/m], the latest one
  const KalmanCv& kalman() const { return kalman_; }
  const KelvinVoigtRls& rls() const { return rls_; }

  /// Runs `model` (the method's own simulation, built from its possibly mismatched layers,
  /// starting at the insertion's first base pose) along the insertion: every update() steps
  /// it to the measurement's time with the robot's base pose, and its layers' interaction law
  /// is updated online (OnlineModelParams). The assistance then shows the model's force and
  /// the force at which its next layer gives way.
  void attach_model(std::unique_ptr<sim::Simulation> model, const OnlineModelParams& p = {});
  /// The attached model (null without one).
  const sim::Simulation* model() const { return model_.get(); }
  const std::vector<OnlineUpdate>& online_updates() const { return online_updates_; }

 private:
  void close_segment();
  double shaft_friction(double insertion) const;
  void step_model(const Measurements& m);
  void update_model_online(double f, double f_model, double insertion, double time, int detected,
                           const Eigen::Vector3d& dir);
  void set_model_law(int layer, const sim::LayerInteraction& li, double time, const char* field,
                     double before, double after);

  ForceEventsParams params_;
  std::vector<sim::Material> layers_;
  KalmanCv kalman_;
  KelvinVoigtRls rls_;
  PunctureDetector detector_;
  std::vector<DetectedEvent> events_;
  std::vector<LayerEstimate> estimates_;
  ForceEventsTrace trace_;
  std::vector<double> seg_s_, seg_f_;   // current segment (since the last puncture)
  double seg_start_ = 0.0;              // insertion at the segment start [m]
  double last_sample_time_ = -1e9;      // time of the last force sample used [s]
  double last_force_time_ = -1e9;       // sensor time of the last reading used [s]
  double prev_force_ = 0.0;
  bool have_prev_ = false;
  int settle_ = -1;                     // samples left before the new phase starts (-1: none)
  double friction_ = 0.0;
  bool in_contact_ = false;             // the stiffness phase of this segment has begun
  double contact_force_ = 0.0;          // force at its onset [N]
  // the attached model and its online update
  std::unique_ptr<sim::Simulation> model_;
  OnlineModelParams online_;
  std::vector<OnlineUpdate> online_updates_;
  std::vector<int> pending_;            // layers detected as punctured, intact in the model
  std::vector<double> initial_puncture_;  // the model's puncture forces when attached [N]
  int win_layer_ = -1;                  // layer of the current windows (-1: none)
  std::vector<double> win_r_;           // cutting window: residuals [N]
  std::vector<double> fr_s_, fr_r_;     // friction window: insertion [m], compensated r [N]
  double fr_cut0_ = 0.0;                // cutting force at the friction window's start [N]
  std::string model_problem_;
};

/// The axial force opposing the insertion, from a sensor reading: −(R f)·axis [N] (positive
/// while the tissue pushes the needle back).
double axial_force(const devices::FtSample& s, const Eigen::Vector3d& axis);

}  // namespace acus::guidance

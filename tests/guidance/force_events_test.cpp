// Force-based event detection (seed 002): the constant-velocity Kalman filter against its
// closed-form steady state, the Kelvin–Voigt RLS against known parameters, the forgetting
// factor on a step change, the hinge fit, the puncture detector's delay and false-alarm rate,
// the parametrisation of the model's layers, and the stale flag.

#include "guidance/force_events.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "sim/simulation.h"

namespace acus::guidance {
namespace {

TEST(KalmanCv, ClosedFormGainMatchesHandValues) {
  // Λ = σ_γ T² / σ_w = 1: √(Λ² + 8Λ) = 3, α = −(1 + 8 − 5·3)/8 = 0.75, β = (1 + 4 − 3)/4 = 0.5
  const double T = 0.01;
  const Eigen::Vector2d k = kalman_cv_steady_gain(T, 1e-4 / (T * T), 1e-4);
  EXPECT_NEAR(k(0), 0.75, 1e-12);
  EXPECT_NEAR(k(1), 0.5 / T, 1e-9);
}

TEST(KalmanCv, GainConvergesToTheClosedFormSteadyState) {
  for (const double sigma_a : {0.05, 1.0, 20.0}) {
    KalmanCvParams p;
    p.period = 0.01;
    p.accel_noise = sigma_a;
    p.measurement_noise = 1e-5;
    KalmanCv kf(p);
    for (int i = 0; i < 5000; ++i) kf.update(1e-3 * i);
    const Eigen::Vector2d ref = kalman_cv_steady_gain(p.period, p.accel_noise,
                                                      p.measurement_noise);
    EXPECT_NEAR(kf.gain()(0), ref(0), 1e-6 * std::max(1.0, ref(0))) << "σ_γ " << sigma_a;
    EXPECT_NEAR(kf.gain()(1), ref(1), 1e-5 * std::max(1.0, ref(1))) << "σ_γ " << sigma_a;
  }
}

TEST(KalmanCv, EstimatesTheVelocityOfANoisyRamp) {
  KalmanCvParams p;  // T = 10 ms, σ_w = 10 µm
  KalmanCv kf(p);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, p.measurement_noise);
  std::normal_distribution<double> accel(0.0, p.accel_noise);
  // the filter's own model: 5 mm/s with a white acceleration of σ_γ
  const double T = p.period;
  double pos = 0.0, v = 5e-3;
  double sq = 0.0;
  int n = 0;
  for (int i = 0; i < 20000; ++i) {
    kf.update(pos + noise(rng));
    if (i > 300) {
      sq += (kf.velocity() - v) * (kf.velocity() - v);
      ++n;
    }
    const double g = accel(rng);
    pos += T * v + 0.5 * T * T * g;
    v += T * g;
  }
  // the velocity error's RMS is the filter's own steady-state √P_vv (within sampling error)…
  const double rms = std::sqrt(sq / n);
  EXPECT_NEAR(rms, std::sqrt(kf.covariance()(1, 1)), 0.1 * std::sqrt(kf.covariance()(1, 1)));
  // …and well below differentiating the raw readings, σ_w √2 / T = 1.4 mm/s
  EXPECT_LT(rms, 0.5 * std::sqrt(2.0) * p.measurement_noise / p.period);
}

TEST(KelvinVoigtRls, OneStepByHand) {
  // Θ_0 = 0, P_0 = I, λ = 1, Φ = (1, 2), y = 5: L = Φ / (1 + 5) = (1/6, 1/3), Θ_1 = 5 L
  KelvinVoigtRlsParams p;
  p.forgetting = 1.0;
  p.initial_covariance = 1.0;
  KelvinVoigtRls rls(p);
  rls.reset(0.5);
  const double e = rls.update(1.5, 2.0, 5.0);
  EXPECT_DOUBLE_EQ(e, 5.0);
  EXPECT_NEAR(rls.stiffness(), 5.0 / 6.0, 1e-12);
  EXPECT_NEAR(rls.damping(), 5.0 / 3.0, 1e-12);
  // P_1 = I − L Φᵀ = [[5/6, −1/3], [−1/3, 1/3]]
  EXPECT_NEAR(rls.covariance()(0, 0), 5.0 / 6.0, 1e-12);
  EXPECT_NEAR(rls.covariance()(0, 1), -1.0 / 3.0, 1e-12);
  EXPECT_NEAR(rls.covariance()(1, 1), 1.0 / 3.0, 1e-12);
}

// a Kelvin–Voigt force f = k (p − p0) + d v along an oscillating insertion, sensor noise 5 mN
struct KvSignal {
  double p0 = 0.01, k = 300.0, d = 20.0;
  double p(double t) const { return p0 + 5e-3 * t + 2e-3 * std::sin(2.0 * M_PI * 0.7 * t); }
  double v(double t) const { return 5e-3 + 2e-3 * 2.0 * M_PI * 0.7 * std::cos(2.0 * M_PI * 0.7 * t); }
};

TEST(KelvinVoigtRls, RecoversKnownStiffnessAndDampingFromANoisySignal) {
  KvSignal sig;
  KelvinVoigtRlsParams p;
  p.forgetting = 0.995;
  KelvinVoigtRls rls(p);
  rls.reset(sig.p0);
  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0.0, 0.005);
  for (int i = 0; i < 1000; ++i) {
    const double t = 0.01 * i;
    rls.update(sig.p(t), sig.v(t), sig.k * (sig.p(t) - sig.p0) + sig.d * sig.v(t) + noise(rng));
  }
  EXPECT_NEAR(rls.stiffness(), sig.k, 0.02 * sig.k);
  EXPECT_NEAR(rls.damping(), sig.d, 0.05 * sig.d);
}

TEST(KelvinVoigtRls, ForgettingTracksAStepInStiffness) {
  KvSignal sig;
  auto run = [&](double lambda) {
    KelvinVoigtRlsParams p;
    p.forgetting = lambda;
    KelvinVoigtRls rls(p);
    rls.reset(sig.p0);
    std::mt19937_64 rng(5);
    std::normal_distribution<double> noise(0.0, 0.005);
    for (int i = 0; i < 800; ++i) {
      const double t = 0.01 * i;
      const double k = t < 5.0 ? sig.k : 2.0 * sig.k;  // the stiffness doubles at t = 5 s
      rls.update(sig.p(t), sig.v(t), k * (sig.p(t) - sig.p0) + sig.d * sig.v(t) + noise(rng));
    }
    return rls.stiffness();
  };
  // 3 s after the step: with λ = 0.95 (memory ≈ 20 samples) the estimate has followed it…
  EXPECT_NEAR(run(0.95), 2.0 * sig.k, 0.05 * sig.k);
  // …without forgetting it averages both halves and stays far from it
  EXPECT_LT(run(1.0), 1.85 * sig.k);
}

TEST(HingeFit, SeparatesTheFrictionSlopeFromTheStiffnessRise) {
  std::vector<double> s, f;
  std::mt19937_64 rng(2);
  std::normal_distribution<double> noise(0.0, 0.003);
  // 0.5 N after the drop, friction 10 N/m for 6 mm, then a stiffness of 200 N/m
  for (int i = 0; i < 200; ++i) {
    const double x = 0.02 + 5e-5 * i;  // 10 mm of insertion
    const double rel = x - 0.02;
    s.push_back(x);
    f.push_back(0.5 + 10.0 * rel + 190.0 * std::max(0.0, rel - 6e-3) + noise(rng));
  }
  const HingeFit h = fit_hinge(s, f);
  ASSERT_TRUE(h.ok);
  EXPECT_NEAR(h.intercept, 0.5, 0.01);
  EXPECT_NEAR(h.friction_slope, 10.0, 2.0);
  EXPECT_NEAR(h.stiffness_slope, 200.0, 10.0);
  EXPECT_NEAR(h.breakpoint, 0.026, 0.3e-3);
  EXPECT_LT(h.rms, 0.005);
  EXPECT_FALSE(fit_hinge({0, 1, 2}, {0, 1, 2}).ok);  // too few samples
}

TEST(CorrectMaterials, MovesByTheEstimateDifferenceAndScalesTheModulusByTheStiffnessRatio) {
  std::vector<sim::Material> layers(2);
  layers[0].young_modulus = 100e3;
  layers[0].puncture_force = 1.0;
  layers[0].cutting_force = 0.5;
  layers[0].friction = 30.0;
  layers[1].young_modulus = 20e3;
  layers[1].friction = 7.0;
  std::vector<LayerEstimate> meas(2), model(2);
  meas[0].punctured = model[0].punctured = true;
  meas[0].puncture_force = 2.0;
  model[0].puncture_force = 1.2;    // the model's own estimate: 1.0 + (2.0 − 1.2) = 1.8
  meas[0].cutting_force = 0.7;
  model[0].cutting_force = 0.4;     // 0.5 + 0.3 = 0.8
  meas[0].friction_known = model[0].friction_known = true;
  meas[0].friction = 40.0;
  model[0].friction = 45.0;         // 30 − 5 = 25
  meas[0].stiffness = 300.0;
  model[0].stiffness = 200.0;       // E × 1.5
  meas[1].punctured = true;         // not seen on the model: unchanged
  meas[1].stiffness = 50.0;
  correct_materials(meas, model, layers);
  EXPECT_DOUBLE_EQ(layers[0].puncture_force, 1.8);
  EXPECT_DOUBLE_EQ(layers[0].cutting_force, 0.8);
  EXPECT_DOUBLE_EQ(layers[0].friction, 25.0);
  EXPECT_DOUBLE_EQ(layers[0].young_modulus, 150e3);
  EXPECT_DOUBLE_EQ(layers[1].young_modulus, 20e3);
  EXPECT_DOUBLE_EQ(layers[1].friction, 7.0);
}

// A synthetic insertion: the base force of seed 002's phases for a few layers (stiffness rise to
// the puncture force, a drop to cutting + friction, friction growing with the insertion), read
// through a noisy sensor every 10 ms.
struct SyntheticLayer {
  double thickness, stiffness, puncture, cutting, friction;  // [m], [N/m], [N], [N], [N/m]
};

struct Synthetic {
  std::vector<SyntheticLayer> layers{{2e-3, 600.0, 2.0, 0.3, 50.0},
                                     {10e-3, 80.0, 0.4, 0.2, 10.0},
                                     {18e-3, 400.0, 1.2, 0.5, 30.0}};
  double speed = 5e-3;      // [m/s]
  double noise = 0.005;     // [N]
  std::vector<double> puncture_times;  // filled by run()

  // runs the insertion through `a` for `seconds`; returns the detection times
  void run(ForceEventsAssistant& a, double seconds, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> gauss(0.0, noise);
    size_t layer = 0;
    double surface = 0.0;       // insertion where the tip meets the current layer
    double shaft = 0.0;         // friction from layers already crossed [N]
    double entered = -1.0;      // insertion where the tip entered the current layer (-1: not)
    double tip0 = 0.0;          // tip force when it met the current layer (the cutting force of
                                // the one above: the pressed tissue stays loaded) [N]
    puncture_times.clear();
    for (int i = 0; i * 0.01 <= seconds; ++i) {
      const double t = 0.01 * i;
      const double x = speed * t;
      double f = shaft;
      if (layer < layers.size()) {
        const SyntheticLayer& L = layers[layer];
        if (entered < 0.0) {
          const double contact = tip0 + L.stiffness * std::max(0.0, x - surface);
          if (contact >= L.puncture && x > surface) {
            entered = x;
            puncture_times.push_back(t);
            f += L.cutting;
          } else {
            f += contact;
          }
        } else {
          f += L.cutting + L.friction * (x - entered);
          if (x - entered >= L.thickness) {  // the tip meets the next layer
            shaft += L.friction * L.thickness;
            tip0 = L.cutting;
            surface = x;
            entered = -1.0;
            ++layer;
          }
        }
      }
      Measurements m;
      m.time = t;
      m.insertion = x;
      devices::FtSample s;
      s.time = t;
      s.world_time = t;
      s.force = Eigen::Vector3d(0.0, 0.0, f + gauss(rng));  // frame = identity, axis −z
      m.base_force = s;
      m.insertion_direction = -Eigen::Vector3d::UnitZ();
      a.update(m);
    }
  }
};

std::vector<sim::Material> names(const std::vector<std::string>& n) {
  std::vector<sim::Material> out;
  for (const std::string& s : n) {
    sim::Material m;
    m.name = s;
    out.push_back(m);
  }
  return out;
}

TEST(ForceEventsAssistant, DetectsEachSyntheticPunctureWithinTwoSamples) {
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    Synthetic syn;
    ForceEventsAssistant a(ForceEventsParams{}, names({"skin", "fat", "muscle"}));
    syn.run(a, 7.0, seed);  // the tip stays in the muscle
    ASSERT_EQ(syn.puncture_times.size(), 3u);
    ASSERT_EQ(a.events().size(), 3u) << "seed " << seed << ": " << a.events()[0].time << " "
                                     << a.events()[1].time << " " << a.events()[2].time << " "
                                     << a.events()[3].time << " true "
                                     << syn.puncture_times[0] << " " << syn.puncture_times[1]
                                     << " " << syn.puncture_times[2];
    for (size_t i = 0; i < 3; ++i) {
      const double delay = a.events()[i].time - syn.puncture_times[i];
      EXPECT_GE(delay, -1e-9) << "layer " << i;
      EXPECT_LE(delay, 0.02 + 1e-9) << "layer " << i;
      EXPECT_EQ(a.events()[i].layer, static_cast<int>(i));
    }
    // the per-layer estimates: puncture forces and the friction slopes of the crossed layers
    const auto& est = a.estimates();
    EXPECT_NEAR(est[0].puncture_force, 2.0, 0.1);
    EXPECT_NEAR(est[1].peak_force - est[1].shaft_friction, est[1].puncture_force, 1e-12);
    EXPECT_NEAR(est[1].puncture_force, 0.4 + 0.0, 0.12);  // the skin's friction estimated
    ASSERT_TRUE(est[1].friction_known);
    EXPECT_NEAR(est[1].friction, 10.0, 5.0);
    EXPECT_NEAR(est[0].cutting_force, 0.3, 0.1);
  }
}

TEST(ForceEventsAssistant, NoFalseAlarmOnALongNoiseOnlyRecord) {
  // 1000 s of a force that only varies smoothly with sensor noise: no layer change
  ForceEventsAssistant a(ForceEventsParams{}, names({"skin"}));
  std::mt19937_64 rng(17);
  std::normal_distribution<double> gauss(0.0, 0.005);
  for (int i = 0; i < 100000; ++i) {
    const double t = 0.01 * i;
    Measurements m;
    m.time = t;
    m.insertion = 5e-3 * t;
    devices::FtSample s;
    s.time = s.world_time = t;
    // a slow rise and fall (friction, bias drift) under the sensor's white noise
    s.force.z() = 0.3 + 0.1 * std::sin(0.05 * t) + 0.02 * std::sin(1.3 * t) + gauss(rng);
    m.base_force = s;
    m.insertion_direction = -Eigen::Vector3d::UnitZ();
    a.update(m);
  }
  EXPECT_TRUE(a.events().empty()) << a.events().size() << " false alarms, first at "
                                  << (a.events().empty() ? 0.0 : a.events()[0].time) << " s";
}

TEST(ForceEventsAssistant, AStaleForceReadingSuspendsDetection) {
  ForceEventsAssistant a(ForceEventsParams{}, names({"skin"}));
  Measurements m;
  m.time = 1.0;
  Assistance none = a.update(m);
  EXPECT_TRUE(none.stale);
  EXPECT_FALSE(none.valid);
  devices::FtSample s;
  s.time = s.world_time = 1.0;
  s.force.z() = 0.5;
  m.base_force = s;
  EXPECT_FALSE(a.update(m).stale);
  m.time = 1.2;  // the sensor has said nothing for 200 ms
  const Assistance st = a.update(m);
  EXPECT_TRUE(st.stale);
  ASSERT_FALSE(st.warnings.empty());
  EXPECT_NE(st.warnings.back().find("force sensor silent"), std::string::npos);
  EXPECT_EQ(a.trace().time.size(), 1u);  // the stale reading was not used
}


// The online update (OnlineModelParams) on a short FE insertion into one layer: the truth's
// exact base force is the measurement; the method's model has the puncture force × 1.3 (it
// would give way late: rule 1 makes it give way at the detection), the cutting force × 0.5
// (rule 2) and the friction × 1.5 of the truth's. The same model run along without updates
// is the reference: with the updates its force RMS error against the measurement is lower, and
// its cutting force has moved towards the truth's.
struct FeBlock {
  static sim::ModelParams params(double puncture, double cut, double friction) {
    sim::ModelParams p;
    p.phantom.size = {0.03, 0.03, 0.03};
    p.phantom.layer_thickness = {0.03};
    p.phantom.element_size = 0.006;
    p.phantom.refined_size = 0.0015;
    p.phantom.refine_radius = 0.003;
    p.phantom.depth_size = 0.002;
    sim::Material m;
    m.name = "gel";
    m.young_modulus = 25e3;
    m.puncture_force = puncture;
    m.cutting_force = cut;
    m.friction = friction;
    p.layers = {m};
    p.solver.time_step = 0.01;
    p.solver.gravity.setZero();
    p.solver.start_at_equilibrium = false;
    p.solver.tissue.refactor = sim::RefactorPolicy::EveryN;  // deterministic
    p.needle.length = 0.1;
    p.needle.beams = 10;
    p.interaction.constraint_distance = 0.003;
    return p;
  }
  static std::unique_ptr<sim::Simulation> make(double puncture, double cut, double friction,
                                               const Pose& base) {
    sim::ModelBuild b = build_model(params(puncture, cut, friction));
    if (!b.model) return nullptr;
    return std::make_unique<sim::Simulation>(std::move(*b.model), base);
  }
};

TEST(ForceEventsAssistant, OnlineUpdatesLowerTheModelsForceErrorOnAShortInsertion) {
  const double punct = 0.6, cut = 0.3, fric = 20.0;  // the truth's [N, N, N/m]
  sim::ModelBuild probe = build_model(FeBlock::params(punct, cut, fric));
  ASSERT_TRUE(probe.model);
  const double top = probe.model->box_max.z(), speed = 0.01, depth = 0.014, standoff = 0.002;
  const Eigen::Vector3d dir = -Eigen::Vector3d::UnitZ();
  auto base = [&](double t) {
    const double travel = std::min(speed * t, standoff + depth);
    const Eigen::Vector3d tip(0.0002, 0.0001, top + standoff - travel);
    return pose_from_z_axis(tip - dir * 0.1, dir);
  };
  auto truth = FeBlock::make(punct, cut, fric, base(0.0));
  ASSERT_TRUE(truth);
  ForceEventsParams fp;
  fp.min_friction_span = friction_span_for(0.003);
  const std::vector<sim::Material> plan = truth->model().layers;
  ForceEventsAssistant online(fp, plan), fixed(fp, plan);
  online.attach_model(FeBlock::make(1.3 * punct, 0.5 * cut, 1.5 * fric, base(0.0)));
  OnlineModelParams off;
  off.enabled = false;
  fixed.attach_model(FeBlock::make(1.3 * punct, 0.5 * cut, 1.5 * fric, base(0.0)), off);
  ASSERT_TRUE(online.model() && fixed.model());
  const int steps = static_cast<int>((standoff + depth) / (speed * 0.01)) + 10;
  for (int i = 1; i <= steps; ++i) {
    const double t = 0.01 * i;
    truth->step({base(t)});
    ASSERT_FALSE(truth->paused()) << truth->last_report().problem;
    Measurements m;
    m.time = truth->state().time;
    m.base_pose = base(t);
    m.insertion = std::min(speed * t, standoff + depth);
    m.insertion_direction = dir;
    devices::FtSample s;
    s.time = s.world_time = m.time;
    s.frame = m.base_pose;
    s.force = m.base_pose.linear().transpose() * truth->state().interaction.base_force;
    m.base_force = s;
    online.update(m);
    fixed.update(m);
  }
  ASSERT_FALSE(online.model()->paused() || fixed.model()->paused());
  if (std::getenv("ACUS_VERBOSE")) {
    const ForceEventsTrace& tr = online.trace();
    for (size_t i = 0; i < tr.force.size(); ++i) {
      std::printf("t %.2f s %.2f mm f %.3f model %.3f e %.3f\n", tr.time[i], tr.insertion[i] * 1e3,
                  tr.force[i], tr.model_force[i], tr.error[i]);
    }
    for (const auto& u : online.online_updates()) {
      std::printf("update t %.2f %s %.3f -> %.3f\n", u.time, u.field.c_str(), u.before, u.after);
    }
  }
  ASSERT_EQ(online.events().size(), 1u);  // the gel's puncture
  EXPECT_TRUE(fixed.online_updates().empty());
  EXPECT_FALSE(online.online_updates().empty());
  auto rms = [](const ForceEventsTrace& tr) {
    double s = 0.0;
    for (size_t i = 0; i < tr.force.size(); ++i) {
      s += (tr.model_force[i] - tr.force[i]) * (tr.model_force[i] - tr.force[i]);
    }
    return std::sqrt(s / static_cast<double>(tr.force.size()));
  };
  ASSERT_EQ(online.trace().model_force.size(), online.trace().force.size());
  const double e_online = rms(online.trace()), e_fixed = rms(fixed.trace());
  std::printf("force RMS error: online %.4f N, un-updated %.4f N, cutting %.3f N, friction %.1f N/m\n",
              e_online, e_fixed, online.model()->model().layers[0].cutting_force,
              online.model()->model().layers[0].friction);
  EXPECT_LT(e_online, 0.7 * e_fixed);
  // the un-updated model kept its layer; the updated one moved its cutting force towards the truth
  EXPECT_EQ(fixed.model()->model().layers[0].cutting_force, 0.5 * cut);
  EXPECT_LT(std::abs(online.model()->model().layers[0].cutting_force - cut), 0.5 * cut);
}

}  // namespace
}  // namespace acus::guidance

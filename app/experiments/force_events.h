#pragma once
// `acus experiment force-events` (issue 7 item 5, seed 002): puncture detection from the base
// force sensor and the robot's insertion reading during insertions through skin, fat, muscle
// and liver at dt = 10 ms, for constraint distances of 5, 10 and 20 mm; the detection delay
// per layer against the seed's table, false detections, missed layers; and the parametrisation
// of the method's own (mismatched) simulation from the estimates, between runs (offline) and
// during run 0's insertion (online).

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "app/experiment.h"

namespace acus::app::experiments {

/// One case of the protocol: a scenario (one constraint distance) and the seed's delays.
struct ForceEventsCase {
  std::string scenario;                 // shipped scenario file
  std::string label;                    // e.g. "5 mm"
  std::vector<double> paper_delay_ms;   // seed 002's detection delay per layer [ms]
};

/// Model mismatch of the method's own simulation: factors on the truth's layer values.
struct ForceEventsMismatch {
  bool enabled = true;
  double young_modulus = 1.3;
  double puncture_force = 0.8;
  double cutting_force = 0.8;
  double friction = 1.5;
};

/// The whole protocol (defaults: seed 002's three constraint distances, 10 runs).
struct ForceEventsProtocol {
  std::vector<ForceEventsCase> cases;   // empty: the three default cases
  int runs = 10;                        // sensor-noise realisations per case
  uint64_t seed = 2;
  ForceEventsMismatch mismatch;
  int corrections = 3;                  // trials of corrected model simulations (see .cpp)
  double encoder_noise = 1e-5;          // insertion joint reading noise (std) [m]
  std::string out_dir;                  // plots; empty: none
};

/// The default cases (5, 10, 20 mm) with the seed's per-layer delays.
std::vector<ForceEventsCase> force_events_default_cases();

/// Runs `p` and fills `result`; 0, or 1/2 with `error` (a scenario that does not load: 2).
int run_force_events_protocol(const ForceEventsProtocol& p, ExperimentResult& result,
                              std::string* error);

}  // namespace acus::app::experiments

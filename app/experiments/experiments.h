#pragma once
// The experiment entry points (one per steering method, issue 7), each in its own file here and
// listed in registry.cpp. Each runs its paper's protocol and fills `result` (app/experiment.h).

#include <string>

#include "app/experiment.h"

namespace acus::app::experiments {

/// Seed 001's protocol (issue 7.1): app/experiments/dorileo_steering.cpp.
int run_dorileo_steering(const ExperimentOptions& o, ExperimentResult& result,
                         std::string* error);

/// issue 7.3, seed 000: inverse-FE trajectory tracking (inverse_fe_tracking.cpp)
int run_inverse_fe_tracking(const ExperimentOptions& o, ExperimentResult& result,
                            std::string* error);

/// Force-based layer-change detection and the simulation's parametrisation (issue 7.5, seed 002;
/// force_events.cpp).
int run_force_events(const ExperimentOptions& o, ExperimentResult& result, std::string* error);

int run_moreira_curvature(const ExperimentOptions& o, ExperimentResult& result,
                          std::string* error);  // issue 7.2, seed 004

/// issue 7.4, seed 003: CEM planning over a coarse FE model and plan tracking (cem_planning.cpp)
int run_cem_planning(const ExperimentOptions& o, ExperimentResult& result, std::string* error);

/// issue 8 item 4, seed 003: the whole registration, CT, planning, insertion and post-op CT
/// workflow of Table I (chang_workflow.cpp)
int run_chang_workflow(const ExperimentOptions& o, ExperimentResult& result, std::string* error);

}  // namespace acus::app::experiments

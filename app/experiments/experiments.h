#pragma once
// The experiment entry points (one per steering method, issue 7), each in its own file here and
// listed in registry.cpp. Each runs its paper's protocol and fills `result` (app/experiment.h).

#include <string>

#include "app/experiment.h"

namespace acus::app::experiments {

/// Seed 001's protocol (issue 7.1): app/experiments/dorileo_steering.cpp.
int run_dorileo_steering(const ExperimentOptions& o, ExperimentResult& result,
                         std::string* error);

}  // namespace acus::app::experiments

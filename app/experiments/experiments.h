#pragma once
// The experiment entry points (one per steering method, issue 7), each in its own file here and
// listed in registry.cpp. Each runs its paper's protocol and fills `result` (app/experiment.h).

#include <string>

#include "app/experiment.h"

namespace acus::app::experiments {

// int run_dorileo_steering(const ExperimentOptions& o, ExperimentResult& result,
//                          std::string* error);   (issue 7.1, seed 001)

int run_moreira_curvature(const ExperimentOptions& o, ExperimentResult& result,
                          std::string* error);  // issue 7.2, seed 004

}  // namespace acus::app::experiments

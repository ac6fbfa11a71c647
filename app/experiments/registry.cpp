// The list behind `acus experiment --list`, in the order of issue 7.

#include "app/experiments/experiments.h"

namespace acus::app {

const std::vector<ExperimentInfo>& experiment_registry() {
  static const std::vector<ExperimentInfo> list = {
      {"inverse-fe-tracking", "000",
       "curved-trajectory tracking with the FE model's Jacobian in constraint space", 3,
       experiments::run_inverse_fe_tracking},
  };
  return list;
}

}  // namespace acus::app

// The list behind `acus experiment --list`, in the order of issue 7.

#include "app/experiments/experiments.h"

namespace acus::app {

const std::vector<ExperimentInfo>& experiment_registry() {
  static const std::vector<ExperimentInfo> list = {
      {"force-events", "002",
       "puncture detection from the base force (Kalman velocity, Kelvin-Voigt RLS), friction "
       "estimate and the model simulation's parametrisation; constraint distances 5/10/20 mm",
       10, experiments::run_force_events},
      // {"dorileo-steering", "001", "adaptive deflection model ...", 1,
      //  experiments::run_dorileo_steering},
  };
  return list;
}

}  // namespace acus::app

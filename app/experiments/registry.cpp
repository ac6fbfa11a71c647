// The list behind `acus experiment --list`, in the order of issue 7.

#include "app/experiments/experiments.h"

namespace acus::app {

const std::vector<ExperimentInfo>& experiment_registry() {
  static const std::vector<ExperimentInfo> list = {
      // {"dorileo-steering", "001", "adaptive deflection model ...", 1,
      //  experiments::run_dorileo_steering},
      {"moreira-curvature", "004",
       "bevel-tip arc model, offline r(E) + online fit fused by a Kalman filter, golden-section "
       "rotation steering (3 cases)",
       5, experiments::run_moreira_curvature},
  };
  return list;
}

}  // namespace acus::app

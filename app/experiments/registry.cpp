// The list behind `acus experiment --list`, in the order of issue 7.

#include "app/experiments/experiments.h"

namespace acus::app {

const std::vector<ExperimentInfo>& experiment_registry() {
  static const std::vector<ExperimentInfo> list = {
      {"dorileo-steering", "001",
       "adaptive deflection model, entry-point suggestion and lateral steering (Table 1, 2)",
       18, experiments::run_dorileo_steering},
  };
  return list;
}

}  // namespace acus::app

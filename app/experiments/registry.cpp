// The list behind `acus experiment --list`, in the order of issue 7.

#include "app/experiments/experiments.h"

namespace acus::app {

const std::vector<ExperimentInfo>& experiment_registry() {
  static const std::vector<ExperimentInfo> list = {
      {"dorileo-steering", "001",
       "adaptive deflection model, entry-point suggestion and lateral steering (Table 1, 2)",
       18, experiments::run_dorileo_steering},
      {"moreira-curvature", "004",
       "bevel-tip arc model, offline r(E) + online fit fused by a Kalman filter, golden-section "
       "rotation steering (3 cases)",
       5, experiments::run_moreira_curvature},
      {"inverse-fe-tracking", "000",
       "curved-trajectory tracking with the FE model's Jacobian in constraint space", 3,
       experiments::run_inverse_fe_tracking},
      {"force-events", "002",
       "puncture detection from the base force (Kalman velocity, Kelvin-Voigt RLS), friction "
       "estimate and the model simulation's parametrisation; constraint distances 5/10/20 mm",
       10, experiments::run_force_events},
      {"cem-planning", "003",
       "cross-entropy planning over a coarse FE model with obstacle costs, EM-feedback plan "
       "tracking (Table I's 8 targets, obstacle case)",
       1, experiments::run_cem_planning},
      {"chang-workflow", "003",
       "the whole workflow of Table I: EM -> FE three-point and CT -> EM ICP registration, "
       "pre-op CT, CEM planning, EM-tracked insertion, post-op CT needle segmentation",
       1, experiments::run_chang_workflow},
  };
  return list;
}

}  // namespace acus::app

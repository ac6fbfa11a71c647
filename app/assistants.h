#pragma once
// The session's steering assistant, made from a scenario's [assistant] table (issue 7: every
// method selectable in the scenario and in the GUI). The methods themselves live in guidance/;
// this file only knows how to configure each one from a scenario, with the model mismatch of
// the table (model-based methods run their own model, never the truth's parameters).

#include <memory>
#include <string>
#include <vector>

#include "app/scenario.h"
#include "guidance/assistant.h"

namespace acus::app {

/// The methods a session can run, in the GUI's order (names as in scenario files).
const std::vector<std::string>& assistant_methods();

/// Makes `method` for the scenario (its needle, layers, procedure and [assistant] settings).
/// `start_base` is the needle base pose of the first step (a model-based method starts its own
/// model there). nullptr with `error` set when the method is unknown or cannot be configured.
std::unique_ptr<guidance::Assistant> make_assistant(const std::string& method,
                                                    const Scenario& scenario,
                                                    const Pose& start_base, std::string* error);

}  // namespace acus::app

#pragma once
// `acus us SCENARIO --seconds T [--out image.png]`: runs the scenario with the simulated
// ultrasound probe (devices/ultrasound.h) at its frame rate, detects the needle tip in every
// frame (guidance/us_tip_detection.h), prints the detection error against the simulation's
// truth (mean, std, max) and writes the last B-mode frame with the detection drawn (issue 8).

#include <string>

namespace acus::app {

/// Options of `acus us`.
struct UsOptions {
  std::string scenario;
  double seconds = 0.0;  // simulated time [s]
  std::string out;       // PNG of the last frame; empty: none
};

/// Runs it; exit code 0, 1 (cannot write, or the simulation paused) or 2 (bad scenario or
/// argument).
int cmd_us(const UsOptions& o);

}  // namespace acus::app

#pragma once
// `acus ct SCENARIO --out scan.nrrd|DIR/`: runs the scenario for a while, scans the world with
// the simulated CT (devices/ct_scanner.h) and writes a NRRD file or a DICOM series (issue 8).

#include <optional>
#include <string>

namespace acus::app {

/// Options of `acus ct`.
struct CtOptions {
  std::string scenario;
  double seconds = 0.0;              // simulated time before the scan [s]
  std::string out;                   // FILE.nrrd, or a directory (ends in '/', or exists) for DICOM
  std::optional<double> voxel_mm;    // voxel edge [mm]; absent: the scenario's (0.46 by default)
};

/// Runs the scan; exit code 0, 1 (cannot write) or 2 (bad scenario or argument).
int cmd_ct(const CtOptions& o);

}  // namespace acus::app

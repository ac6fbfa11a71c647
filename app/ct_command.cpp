#include "app/ct_command.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "app/commands.h"
#include "app/session.h"
#include "devices/ct_export.h"
#include "devices/ct_scanner.h"
#include "sim/core/units.h"

namespace acus::app {

int cmd_ct(const CtOptions& o) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const bool nrrd = fs::path(o.out).extension() == ".nrrd";
  const bool dicom = !nrrd && (o.out.ends_with('/') || fs::is_directory(o.out, ec));
  if (!nrrd && !dicom) {
    std::cerr << "acus: ct: --out must be a .nrrd file or a directory for a DICOM series (end it "
                 "with '/'), got '" << o.out << "'\n";
    return kExitBadInput;
  }
  if (o.voxel_mm && !(*o.voxel_mm >= 0.05 && *o.voxel_mm <= 10.0)) {
    std::cerr << "acus: ct: --voxel-mm must be in [0.05, 10], got " << *o.voxel_mm << "\n";
    return kExitBadInput;
  }
  const ScenarioLoad load = load_scenario(o.scenario);
  if (!load.ok()) {
    std::cerr << "acus: " << load.error << "\n";
    return kExitBadInput;
  }
  std::string error;
  auto session = Session::create(*load.scenario, &error);
  if (!session) {
    std::cerr << "acus: " << error << "\n";
    return kExitBadInput;
  }
  session->run_until(o.seconds);
  devices::CtScannerParams params = load.scenario->ct;
  if (o.voxel_mm) params.voxel_size = units::mm(*o.voxel_mm);
  const devices::CtScanner scanner(params);
  std::string last_stage;
  const devices::CtScan scan =
      scanner.scan(session->snapshot(), [&](double f, std::string_view stage) {
        if (stage == last_stage) return;
        last_stage = stage;
        std::fprintf(stderr, "acus: ct: %3.0f%% %.*s\n", 100.0 * f, static_cast<int>(stage.size()),
                     stage.data());
      });
  if (!scan.volume) {
    std::cerr << "acus: ct: " << o.scenario << ": [devices.ct]: " << scan.error << "\n";
    return kExitBadInput;
  }
  const devices::CtVolume& v = *scan.volume;
  error = nrrd ? devices::write_nrrd(v, o.out) : devices::write_dicom_series(v, o.out);
  if (!error.empty()) {
    std::cerr << "acus: ct: " << error << "\n";
    return kExitFailure;
  }
  const Eigen::Vector3d lo = v.origin, hi = v.centre(v.dims.x() - 1, v.dims.y() - 1, v.dims.z() - 1);
  std::printf("%s: %s, %d x %d x %d voxels of %.3g mm at t = %.3f s, region [%.1f, %.1f] x "
              "[%.1f, %.1f] x [%.1f, %.1f] mm (CT frame)\n",
              o.out.c_str(), nrrd ? "NRRD" : "DICOM series", v.dims.x(), v.dims.y(), v.dims.z(),
              units::to_mm(v.spacing.x()), session->snapshot().time, units::to_mm(lo.x()),
              units::to_mm(hi.x()), units::to_mm(lo.y()), units::to_mm(hi.y()),
              units::to_mm(lo.z()), units::to_mm(hi.z()));
  std::printf("  tissue %lld voxels, needle %lld, markers %lld (%zu markers in %zu holders); scan "
              "%.2f s\n",
              static_cast<long long>(scan.tissue_voxels), static_cast<long long>(scan.needle_voxels),
              static_cast<long long>(scan.marker_voxels), scanner.truth(session->snapshot()).markers.size(),
              params.holders.size(), scan.seconds);
  return session->simulation().paused() ? kExitFailure : kExitOk;
}

}  // namespace acus::app

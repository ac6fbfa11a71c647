#pragma once
// The `acus` subcommands as functions returning a process exit code:
// 0 success, 1 runtime failure (e.g. no display, GL context failure), 2 bad file or argument.

#include <optional>
#include <string>

namespace acus::app {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitBadInput = 2;

/// Options of `acus run`.
struct RunOptions {
  std::string scenario;
  double seconds = 0.0;             // simulated duration; 0 = the whole procedure
  std::optional<std::string> report;      // JSON report path
  std::optional<std::string> screenshot;  // PNG written at the end
  std::optional<std::string> record;      // session recording (app/recording.h)
  std::optional<std::string> plots;       // directory for PNG plots (app/run_export.h)
  std::optional<std::string> csv;         // directory for CSV files of the report's series
  int width = 1280, height = 800;   // screenshot size [px]
  std::optional<int> igtl_port;     // serve OpenIGTLink on this port (app/igtl_server.h); the
                                    // run is then paced to real time
  std::string igtl_bind = "127.0.0.1";
  bool igtl_ct = false;             // scan the scene with the simulated CT first and serve it
};

/// Options of the OpenIGTLink server of `acus gui`.
struct GuiIgtlOptions {
  std::optional<int> port;          // start it at launch on this port
  std::string bind = "127.0.0.1";
};

/// Options of `acus screenshot`.
struct ScreenshotOptions {
  std::string scenario;
  std::string out;
  int width = 1280, height = 800;   // [px]
  double seconds = 0.0;             // simulated time before the picture [s]
  std::string view;                 // camera preset (front, side, top, needle, oblique);
                                    // empty: the standard framing
  std::string cut;                  // cut plane (off, auto, sagittal, axial, facing); empty: auto
  bool device_thread = false;       // [teleop]: run as the window does (simulation thread paced
                                    // to real time, 1 kHz device thread), print the loop's
                                    // period statistics, show the Devices tab
  bool ct = false;                  // scan the scene with the simulated CT first, register it
                                    // and show the CT slice views and the Imaging tab
};

/// Options of `acus bench`.
struct BenchOptions {
  std::string scenario;
  int steps = 200;
  double warmup = 0.0;              // simulated seconds run untimed first (e.g. to insert)
  bool json = false;
  int frames = 0;                   // also time this many offscreen UI frames
  int width = 1280, height = 720;   // frame size [px]
};

/// Options of `acus mesh`.
struct MeshOptions {
  std::string scenario;
  std::string out;         // .vtu (deformed state: displacement, layer, von Mises) or .msh
  double seconds = 0.0;    // simulated time before writing [s]
};

/// `acus mesh SCENARIO --out FILE.vtu|FILE.msh`: writes the scenario's mesh.
int cmd_mesh(const MeshOptions& o);

/// `acus gui [SCENARIO]`: the window; without a display (no DISPLAY or WAYLAND_DISPLAY) it
/// says so and writes the same UI offscreen to acus-gui.png after 1 s of simulation.
/// With `scan_ct` the window starts a pre-operative CT scan at launch (the Imaging tab).
int cmd_gui(const std::string& scenario, const GuiIgtlOptions& igtl = {}, bool scan_ct = false);
/// `acus run SCENARIO`: headless run, summary on stdout, optional JSON report and screenshot.
int cmd_run(const RunOptions& o);
/// `acus screenshot SCENARIO --out FILE.png`: offscreen picture of the whole UI.
int cmd_screenshot(const ScreenshotOptions& o);
/// `acus bench SCENARIO`: step timings (median, p95) per stage.
int cmd_bench(const BenchOptions& o);

/// Simulated duration of the scripted procedure: standoff + depth at the insertion speed [s].
double procedure_duration(const std::string& scenario_path);

}  // namespace acus::app

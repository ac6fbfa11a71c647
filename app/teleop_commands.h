#pragma once
// `acus master` and `acus slave`: the two ends of the teleoperation link in separate processes
// (or threads), each on its own 1 kHz device loop. The master runs the scripted operator on a
// simulated sigma.7-class master; the slave runs the needle driver. Both print link and loop
// statistics at the end. Exit codes as in commands.h (2 for a bad HOST:PORT).

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <optional>
#include <string>

#include "devices/device_loop.h"
#include "devices/teleop_packet.h"
#include "devices/teleop_safety.h"

namespace acus::app {

/// Impairments and timing shared by both ends.
struct TeleopRunOptions {
  double seconds = 5.0;        // run time [s]
  double latency_ms = 0.0;     // injected one-way latency of what this end sends [ms]
  double jitter_ms = 0.0;      // injected jitter [ms]
  double loss = 0.0;           // injected loss probability
  uint64_t seed = 1;           // impairment and tremor seed
  bool realtime = true;        // ask for SCHED_FIFO
};

/// Options of `acus master`.
struct MasterOptions {
  std::string connect;             // HOST:PORT of the slave
  TeleopRunOptions run;
  std::string mode = "absolute";   // absolute | increment
  double travel_mm = 40.0;         // scripted insertion stroke at the master [mm]
};

/// Options of `acus slave`.
struct SlaveOptions {
  std::string listen = "127.0.0.1:47000";  // HOST:PORT to bind (port 0: any free port)
  TeleopRunOptions run;
  double scale = 0.5;                      // motion scaling master → slave
};

/// What the master end measured.
struct MasterReport {
  devices::LinkStats link;
  devices::TimingStats round_trip;      // [s]
  devices::DeviceLoopStats loop;
  Eigen::Vector3d final_position = Eigen::Vector3d::Zero();  // last master handle position [m]
  devices::SafetyState slave_state = devices::SafetyState::kInit;  // from the last feedback
};

/// What the slave end measured.
struct SlaveReport {
  devices::LinkStats link;
  devices::DeviceLoopStats loop;
  devices::SafetyState state = devices::SafetyState::kInit;
  bool ever_engaged = false;
  double insertion = 0.0;        // final insertion [m]
  double rotation = 0.0;         // final rotation [rad]
  double max_insertion = 0.0;    // largest insertion seen [m]
  Eigen::Vector3d master_position = Eigen::Vector3d::Zero();  // last accepted [m]
  Eigen::Vector3d master_index = Eigen::Vector3d::Zero();     // at the last engagement [m]
  uint64_t commands_applied = 0;
};

/// Runs the master end; nullopt (message on `err`) for a bad address or socket failure, with
/// `*exit_code` set to 2 or 1.
std::optional<MasterReport> run_master(const MasterOptions& o, std::ostream& err, int* exit_code);
/// Runs the slave end; `on_listening(port)` is called once the socket is bound.
std::optional<SlaveReport> run_slave(const SlaveOptions& o, std::ostream& err, int* exit_code,
                                     const std::function<void(uint16_t)>& on_listening = {});

/// Prints a master report.
void print_report(const MasterReport& r, std::ostream& out);
/// Prints a slave report.
void print_report(const SlaveReport& r, std::ostream& out);

/// `acus master --connect HOST:PORT`.
int cmd_master(const MasterOptions& o);
/// `acus slave --listen HOST:PORT`.
int cmd_slave(const SlaveOptions& o);

}  // namespace acus::app

#include "app/teleop_commands.h"

#include <algorithm>
#include <cstdio>
#include <ctime>
#include <iostream>
#include <numbers>

#include "app/commands.h"
#include "devices/datagram_transport.h"
#include "devices/haptic_master.h"
#include "devices/needle_driver.h"
#include "devices/teleop_master.h"
#include "devices/teleop_slave.h"
#include "devices/udp_transport.h"

namespace acus::app {
namespace {

using namespace acus::devices;

LinkImpairment impairment(const TeleopRunOptions& r) {
  LinkImpairment i;
  i.latency = r.latency_ms * 1e-3;
  i.jitter = r.jitter_ms * 1e-3;
  i.loss = r.loss;
  i.seed = r.seed;
  return i;
}

DeviceLoopParams loop_params(const TeleopRunOptions& r) {
  DeviceLoopParams p;
  p.realtime = r.realtime;
  return p;
}

// The scripted operator of `acus master`: pedal up, press, insert `travel` along z while
// rolling 0.5 rad, hold, release the pedal shortly before the end.
ScriptedOperatorParams script(double seconds, double travel, uint64_t seed) {
  auto wp = [](double t, double z, double roll, bool pedal) {
    OperatorWaypoint w;
    w.time = t;
    w.position = Eigen::Vector3d(0.0, 0.0, z);
    w.roll = roll;
    w.buttons.pedal = pedal;
    return w;
  };
  const double move_end = 0.4 + 0.7 * std::max(0.1, seconds - 0.8);
  ScriptedOperatorParams op;
  op.path = {wp(0.0, 0.0, 0.0, false), wp(0.3, 0.0, 0.0, true), wp(0.4, 0.0, 0.0, true),
             wp(move_end, travel, 0.5, true), wp(std::max(move_end, seconds - 0.2), travel, 0.5, false)};
  op.seed = seed;
  return op;
}

std::string ms(double s) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3f ms", s * 1e3);
  return b;
}

void print_link(const LinkStats& s, std::ostream& out) {
  out << "  link: sent " << s.sent << " (failed " << s.send_failed << "), received " << s.received
      << ", accepted " << s.accepted << ", lost " << s.lost << ", dropped " << s.total_dropped();
  bool first = true;
  for (size_t i = 1; i < s.dropped.size(); ++i) {
    if (s.dropped[i] == 0) continue;
    out << (first ? " (" : ", ") << to_string(static_cast<DropReason>(i)) << " " << s.dropped[i];
    first = false;
  }
  out << (first ? "" : ")") << "\n";
}

void print_loop(const DeviceLoopStats& l, std::ostream& out) {
  out << "  loop: " << l.ticks << " ticks, period p50 " << ms(l.period.p50) << ", p99 "
      << ms(l.period.p99) << ", p99.9 " << ms(l.period.p999) << ", max " << ms(l.period.max)
      << ", late (>1 ms) " << l.late << ", skipped " << l.skipped << ", "
      << (l.realtime ? "SCHED_FIFO" : "normal scheduling") << "\n";
}

}  // namespace

std::optional<MasterReport> run_master(const MasterOptions& o, std::ostream& err, int* exit_code) {
  std::string why;
  const auto remote = parse_endpoint(o.connect, false, &why);
  if (!remote) {
    err << "acus master: --connect: " << why << "\n";
    *exit_code = kExitBadInput;
    return std::nullopt;
  }
  if (o.mode != "absolute" && o.mode != "increment") {
    err << "acus master: --mode: expected absolute or increment, got '" << o.mode << "'\n";
    *exit_code = kExitBadInput;
    return std::nullopt;
  }
  auto udp = UdpTransport::connect(*remote, &why);
  if (!udp) {
    err << "acus master: " << why << "\n";
    *exit_code = kExitFailure;
    return std::nullopt;
  }
  ImpairedTransport link(*udp, impairment(o.run));
  ScriptedOperatorParams path = script(o.run.seconds, o.travel_mm * 1e-3, o.run.seed);
  path.start_time = monotonic_now();
  ScriptedOperator op(path);
  TeleopMasterParams mp;
  mp.mode = o.mode == "increment" ? CommandMode::kIncrement : CommandMode::kAbsolute;
  TeleopMaster master(mp, op, link);
  DeviceLoop loop(loop_params(o.run), [&](double now) { master.tick(now); });
  const double start = monotonic_now();
  loop.start();
  while (monotonic_now() - start < o.run.seconds) {
    timespec ts{0, 10'000'000};
    nanosleep(&ts, nullptr);
  }
  loop.stop();
  MasterReport r;
  r.link = master.link_stats();
  r.round_trip = master.round_trip();
  r.loop = loop.stats();
  r.final_position = master.status().last_sample.pose.translation();
  r.slave_state = master.status().slave_state;
  *exit_code = kExitOk;
  return r;
}

std::optional<SlaveReport> run_slave(const SlaveOptions& o, std::ostream& err, int* exit_code,
                                     const std::function<void(uint16_t)>& on_listening) {
  std::string why;
  const auto local = parse_endpoint(o.listen, true, &why);
  if (!local) {
    err << "acus slave: --listen: " << why << "\n";
    *exit_code = kExitBadInput;
    return std::nullopt;
  }
  auto udp = UdpTransport::listen(*local, &why);
  if (!udp) {
    err << "acus slave: " << why << "\n";
    *exit_code = kExitFailure;
    return std::nullopt;
  }
  if (on_listening) on_listening(udp->local_port());
  ImpairedTransport link(*udp, impairment(o.run));
  NeedleDriver driver;
  TeleopSlaveParams sp;
  sp.motion_scale = o.scale;
  TeleopSlave slave(sp, driver, link);
  SlaveReport r;
  DeviceLoop loop(loop_params(o.run), [&](double now) {
    slave.tick(now);
    r.ever_engaged = r.ever_engaged || slave.state() == SafetyState::kEngaged;
    r.max_insertion = std::max(r.max_insertion, driver.joint_positions()[0]);
  });
  const double start = monotonic_now();
  loop.start();
  while (monotonic_now() - start < o.run.seconds) {
    timespec ts{0, 10'000'000};
    nanosleep(&ts, nullptr);
  }
  loop.stop();
  r.link = slave.link_stats();
  r.loop = loop.stats();
  r.state = slave.state();
  r.insertion = driver.joint_positions()[0];
  r.rotation = driver.joint_positions()[1];
  r.master_position = slave.status().master_position;
  r.master_index = slave.status().master_index;
  r.commands_applied = slave.status().commands_applied;
  *exit_code = kExitOk;
  return r;
}

void print_report(const MasterReport& r, std::ostream& out) {
  out << "acus master: slave state " << to_string(r.slave_state) << ", handle at z = "
      << r.final_position.z() * 1e3 << " mm\n";
  print_link(r.link, out);
  out << "  round trip (command sent -> feedback echoing it): " << r.round_trip.count
      << " samples, p50 " << ms(r.round_trip.p50) << ", p99 " << ms(r.round_trip.p99) << ", max "
      << ms(r.round_trip.max) << "\n";
  print_loop(r.loop, out);
}

void print_report(const SlaveReport& r, std::ostream& out) {
  out << "acus slave: state " << to_string(r.state) << (r.ever_engaged ? " (was engaged)" : " (never engaged)")
      << ", insertion " << r.insertion * 1e3 << " mm, rotation "
      << r.rotation * 180.0 / std::numbers::pi << " deg, commands applied " << r.commands_applied
      << "\n";
  print_link(r.link, out);
  print_loop(r.loop, out);
}

int cmd_master(const MasterOptions& o) {
  int code = kExitFailure;
  const auto r = run_master(o, std::cerr, &code);
  if (r) print_report(*r, std::cout);
  return code;
}

int cmd_slave(const SlaveOptions& o) {
  int code = kExitFailure;
  const auto r = run_slave(o, std::cerr, &code, [&](uint16_t port) {
    std::cout << "acus slave: listening on " << o.listen.substr(0, o.listen.rfind(':')) << ":"
              << port << " for " << o.run.seconds << " s\n" << std::flush;
  });
  if (r) print_report(*r, std::cout);
  return code;
}

}  // namespace acus::app

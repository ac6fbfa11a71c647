// Loopback teleoperation latency on real UDP sockets, both ends in this thread:
//  - master read → slave command applied: TeleopMaster::tick (reads the master, sends) then
//    TeleopSlave::tick polled until the command is applied to the robot;
//  - full round trip: ... then TeleopMaster::tick polled until the feedback is received.
// Reported as median and p99 counters (seconds); nothing is asserted.
//   build/tests/bench/acus_teleop_bench

#include <benchmark/benchmark.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <thread>
#include <vector>

#include "app/scenario.h"
#include "app/session.h"
#include "devices/needle_force_source.h"

#include "devices/device_loop.h"
#include "devices/haptic_master.h"
#include "devices/needle_driver.h"
#include "devices/teleop_master.h"
#include "devices/teleop_slave.h"
#include "devices/udp_transport.h"

namespace {

using namespace acus::devices;
using acus::Pose;

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  return v[i];
}

// Makes the next receive() wait (spinning, at most 100 ms) for a datagram, so that one end is
// ticked exactly when the other end's packet has arrived; further receives do not wait.
class ArmedTransport : public DatagramTransport {
 public:
  explicit ArmedTransport(DatagramTransport& inner) : inner_(inner) {}
  bool send(std::span<const uint8_t> b) override { return inner_.send(b); }
  std::optional<size_t> receive(std::span<uint8_t> b) override {
    const double until = monotonic_now() + 0.1;
    do {
      if (auto n = inner_.receive(b)) {
        armed_ = false;
        return n;
      }
    } while (armed_ && monotonic_now() < until);
    armed_ = false;
    return std::nullopt;
  }
  void accept_peer() override { inner_.accept_peer(); }
  void arm() { armed_ = true; }

 private:
  DatagramTransport& inner_;
  bool armed_ = false;
};

void BM_TeleopLoopback(benchmark::State& state) {
  std::string err;
  auto server = UdpTransport::listen(*parse_endpoint("127.0.0.1:0", true, &err), &err);
  auto client = UdpTransport::connect(
      *parse_endpoint("127.0.0.1:" + std::to_string(server->local_port()), false, &err), &err);
  ArmedTransport slave_link(*server), master_link(*client);
  VirtualMaster m;
  NeedleDriver d;
  TeleopMaster master({}, m, master_link);
  TeleopSlave slave({}, d, slave_link);
  // engage: pedal up, then down; every slave tick waits for its command
  for (int i = 0; i < 20; ++i) {
    m.set_buttons({.pedal = i >= 10});
    master.tick(monotonic_now());
    slave_link.arm();
    slave.tick(monotonic_now());
  }
  std::vector<double> one_way, round_trip;
  double z = 0.0, dz = 1e-5;  // a triangle wave of 0..30 mm: no jump
  for (auto _ : state) {
    if (z + dz > 0.03 || z + dz < 0.0) dz = -dz;
    z += dz;
    Pose p = Pose::Identity();
    p.translation().z() = z;
    m.set_pose(p);
    const uint64_t applied = slave.status().commands_applied;
    const uint64_t fb = master.link_stats().accepted;
    const double t = monotonic_now();
    master.tick(t);  // feedback of the last cycle in, master read, command out
    slave_link.arm();
    slave.tick(monotonic_now());  // waits for the command, applies it, sends feedback
    const double applied_at = monotonic_now();
    master_link.arm();
    master.tick(monotonic_now());  // waits for the feedback
    const double back = monotonic_now();
    if (slave.status().commands_applied == applied || master.link_stats().accepted == fb) {
      state.SkipWithError("a packet did not arrive within 100 ms");
      break;
    }
    one_way.push_back(applied_at - t);
    round_trip.push_back(back - t);
  }
  if (slave.state() != SafetyState::kEngaged) state.SkipWithError("slave not engaged");
  if (one_way.empty()) return;
  state.counters["read_to_applied_p50_us"] = percentile(one_way, 0.50) * 1e6;
  state.counters["read_to_applied_p99_us"] = percentile(one_way, 0.99) * 1e6;
  state.counters["round_trip_p50_us"] = percentile(round_trip, 0.50) * 1e6;
  state.counters["round_trip_p99_us"] = percentile(round_trip, 0.99) * 1e6;
}
BENCHMARK(BM_TeleopLoopback)->Iterations(20000)->Unit(benchmark::kMicrosecond);

// The 1 kHz device loop running a master and a slave tick per period over loopback, 5 s.
void BM_DeviceLoopPeriod(benchmark::State& state) {
  std::string err;
  auto server = UdpTransport::listen(*parse_endpoint("127.0.0.1:0", true, &err), &err);
  auto client = UdpTransport::connect(
      *parse_endpoint("127.0.0.1:" + std::to_string(server->local_port()), false, &err), &err);
  VirtualMaster m;
  NeedleDriver d;
  TeleopMaster master({}, m, *client);
  TeleopSlave slave({}, d, *server);
  DeviceLoopStats s;
  for (auto _ : state) {
    DeviceLoopParams p;
    p.realtime = state.range(0) != 0;
    DeviceLoop loop(p, [&](double now) {
      master.tick(now);
      slave.tick(now);
    });
    loop.start();
    const double until = monotonic_now() + 5.0;
    while (monotonic_now() < until) {
      timespec ts{0, 20'000'000};
      nanosleep(&ts, nullptr);
    }
    loop.stop();
    s = loop.stats();
  }
  state.counters["fifo"] = s.realtime;
  state.counters["ticks"] = static_cast<double>(s.ticks);
  state.counters["p50_us"] = s.period.p50 * 1e6;
  state.counters["p99_us"] = s.period.p99 * 1e6;
  state.counters["p999_us"] = s.period.p999 * 1e6;
  state.counters["max_us"] = s.period.max * 1e6;
  state.counters["late"] = static_cast<double>(s.late);
}
BENCHMARK(BM_DeviceLoopPeriod)->Arg(1)->Arg(0)->Iterations(1)->Unit(benchmark::kMillisecond);

// The 1 kHz device loop while the needle simulation steps on the other core (issue 6 item 7):
// master and slave over loopback UDP, the slave's force from NeedleForceSource (the haptic-rate
// re-solve of the step's constraint problem, taken from the mailbox); the simulation thread
// steps bench-needle.toml (needle 32 mm into the tissue after the scenario's warm-up) as fast as
// it can and publishes every step's problem. 10 s of loop.
void BM_DeviceLoopWithSimulation(benchmark::State& state) {
  const acus::app::ScenarioLoad load =
      acus::app::load_scenario(std::string(ACUS_SOURCE_DIR) + "/assets/scenarios/bench-needle.toml");
  if (!load.ok()) {
    state.SkipWithError(load.error.c_str());
    return;
  }
  std::string err;
  auto session = acus::app::Session::create(*load.scenario, &err);
  if (!session) {
    state.SkipWithError(err.c_str());
    return;
  }
  session->run_until(load.scenario->bench_warmup);  // untimed: the needle goes in first
  HapticMailbox mailbox;
  mailbox.publish(session->simulation());
  NeedleForceSourceParams fp;
  fp.world_from_robot = session->snapshot().needle_base;  // the tool's zero pose: the base now
  NeedleForceSource source(mailbox, fp);
  auto server = UdpTransport::listen(*parse_endpoint("127.0.0.1:0", true, &err), &err);
  auto client = UdpTransport::connect(
      *parse_endpoint("127.0.0.1:" + std::to_string(server->local_port()), false, &err), &err);
  VirtualMaster m;
  m.set_buttons({.pedal = true});
  NeedleDriver d;
  TeleopMaster master({}, m, *client);
  TeleopSlave slave({}, d, *server, source.as_force_source());
  DeviceLoopStats s;
  std::atomic<bool> stop{false};
  std::atomic<int64_t> steps{0};
  double step_wall = 0.0;
  for (auto _ : state) {
    std::thread sim([&] {
      const double t0 = monotonic_now();
      while (!stop.load(std::memory_order_relaxed)) {
        session->step();
        mailbox.publish(session->simulation());
        steps.fetch_add(1, std::memory_order_relaxed);
      }
      step_wall = (monotonic_now() - t0) / static_cast<double>(std::max<int64_t>(1, steps.load()));
    });
    DeviceLoopParams p;
    p.realtime = state.range(0) != 0;
    DeviceLoop loop(p, [&](double now) {
      master.tick(now);
      slave.tick(now);
    });
    loop.start();
    const double until = monotonic_now() + 10.0;
    while (monotonic_now() < until) {
      timespec ts{0, 20'000'000};
      nanosleep(&ts, nullptr);
    }
    loop.stop();
    stop = true;
    sim.join();
    s = loop.stats();
  }
  state.counters["fifo"] = s.realtime;
  state.counters["ticks"] = static_cast<double>(s.ticks);
  state.counters["p50_us"] = s.period.p50 * 1e6;
  state.counters["p99_us"] = s.period.p99 * 1e6;
  state.counters["p999_us"] = s.period.p999 * 1e6;
  state.counters["max_us"] = s.period.max * 1e6;
  state.counters["late"] = static_cast<double>(s.late);
  state.counters["skipped"] = static_cast<double>(s.skipped);
  state.counters["sim_steps"] = static_cast<double>(steps.load());
  state.counters["sim_step_ms"] = step_wall * 1e3;
  state.counters["problems_taken"] = static_cast<double>(source.problems_taken());
}
BENCHMARK(BM_DeviceLoopWithSimulation)->Arg(1)->Arg(0)->Iterations(1)->Unit(benchmark::kMillisecond);

}  // namespace

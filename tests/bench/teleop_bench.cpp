// Loopback teleoperation latency on real UDP sockets, both ends in this thread:
//  - master read → slave command applied: TeleopMaster::tick (reads the master, sends) then
//    TeleopSlave::tick polled until the command is applied to the robot;
//  - full round trip: ... then TeleopMaster::tick polled until the feedback is received.
// Reported as median and p99 counters (seconds); nothing is asserted.
//   build/tests/bench/acus_teleop_bench

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <vector>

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

}  // namespace

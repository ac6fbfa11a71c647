#pragma once
// The 1 kHz device thread (DESIGN.md, app/ threads): runs one tick function per period on its
// own thread, with SCHED_FIFO when the system permits it (else the normal scheduler). Each
// cycle sleeps until shortly before the tick (clock_nanosleep on CLOCK_MONOTONIC, absolute)
// and then spins to the tick instant. It measures its own period and lateness without locks.
// The tick function is the only thing it calls: master, link and slave logic stay steppable
// with an explicit clock in tests.

#include <atomic>
#include <cstdint>
#include <functional>
#include <thread>

#include "devices/timing_histogram.h"

namespace acus::devices {

/// Device loop settings.
struct DeviceLoopParams {
  double period = 1e-3;        // [s]
  double spin_margin = 150e-6; // wake this long before the tick, then spin [s]
  bool realtime = true;        // ask for SCHED_FIFO (falls back silently; see stats().realtime)
  int priority = 80;           // SCHED_FIFO priority
  double late_threshold = 1e-3;  // a tick starting this much after its instant is late [s]
};

/// What the loop measured.
struct DeviceLoopStats {
  TimingStats period;          // intervals between consecutive tick starts [s]
  uint64_t ticks = 0;          // ticks run
  uint64_t late = 0;           // ticks that started more than late_threshold after their instant
  uint64_t skipped = 0;        // tick instants dropped after an overrun of a whole period
  bool realtime = false;       // SCHED_FIFO was granted
};

/// Monotonic clock reading [s] (CLOCK_MONOTONIC, the clock the loop and packets use).
double monotonic_now();

/// A periodic thread (see the file comment).
class DeviceLoop {
 public:
  /// `tick(now)` is called once per period with the monotonic time [s] of the tick start.
  DeviceLoop(const DeviceLoopParams& params, std::function<void(double now)> tick);
  ~DeviceLoop();
  DeviceLoop(const DeviceLoop&) = delete;
  DeviceLoop& operator=(const DeviceLoop&) = delete;

  /// Starts the thread (no-op when running).
  void start();
  /// Asks the thread to stop after its current tick and joins it.
  void stop();
  /// True between start() and stop().
  bool running() const { return running_.load(); }
  /// Statistics so far (callable from any thread while running).
  DeviceLoopStats stats() const;

 private:
  void run();
  DeviceLoopParams params_;
  std::function<void(double)> tick_;
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::atomic<bool> realtime_{false};
  std::atomic<uint64_t> ticks_{0}, late_{0}, skipped_{0};
  TimingHistogram periods_;
};

}  // namespace acus::devices

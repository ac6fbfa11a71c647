#include "devices/device_loop.h"

#include <pthread.h>
#include <sched.h>
#include <time.h>

#include <cerrno>
#include <cmath>

namespace acus::devices {
namespace {

timespec to_timespec(double t) {
  timespec ts{};
  const double s = std::floor(t);
  ts.tv_sec = static_cast<time_t>(s);
  ts.tv_nsec = static_cast<long>((t - s) * 1e9);
  if (ts.tv_nsec >= 1000000000L) {
    ts.tv_sec += 1;
    ts.tv_nsec -= 1000000000L;
  }
  return ts;
}

}  // namespace

double monotonic_now() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

DeviceLoop::DeviceLoop(const DeviceLoopParams& params, std::function<void(double)> tick)
    : params_(params), tick_(std::move(tick)) {}

DeviceLoop::~DeviceLoop() { stop(); }

void DeviceLoop::start() {
  if (running_.exchange(true)) return;
  thread_ = std::thread([this] { run(); });
}

void DeviceLoop::stop() {
  running_.store(false);
  if (thread_.joinable()) thread_.join();
}

DeviceLoopStats DeviceLoop::stats() const {
  DeviceLoopStats s;
  s.period = periods_.stats();
  s.ticks = ticks_.load(std::memory_order_relaxed);
  s.late = late_.load(std::memory_order_relaxed);
  s.skipped = skipped_.load(std::memory_order_relaxed);
  s.realtime = realtime_.load();
  return s;
}

void DeviceLoop::run() {
  if (params_.realtime) {
    sched_param sp{};
    sp.sched_priority = params_.priority;
    realtime_.store(pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) == 0);
  }
  const double period = params_.period;
  double next = monotonic_now() + period;
  double last_start = -1.0;
  while (running_.load(std::memory_order_relaxed)) {
    // sleep until shortly before the tick, then spin
    const double wake = next - params_.spin_margin;
    if (monotonic_now() < wake) {
      const timespec ts = to_timespec(wake);
      while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
      }
    }
    double now = monotonic_now();
    while (now < next) now = monotonic_now();
    if (last_start >= 0.0) periods_.record(now - last_start);
    last_start = now;
    if (now - next > params_.late_threshold) late_.fetch_add(1, std::memory_order_relaxed);
    tick_(now);
    ticks_.fetch_add(1, std::memory_order_relaxed);
    next += period;
    // after an overrun of more than a period, drop the missed instants instead of bursting
    const double after = monotonic_now();
    if (after > next + period) {
      const double missed = std::floor((after - next) / period);
      skipped_.fetch_add(static_cast<uint64_t>(missed), std::memory_order_relaxed);
      next += missed * period;
    }
  }
}

}  // namespace acus::devices

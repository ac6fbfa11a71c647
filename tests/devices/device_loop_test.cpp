#include "devices/device_loop.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <random>
#include <vector>

#include "devices/timing_histogram.h"

namespace acus::devices {
namespace {

// nearest-rank percentile of a sorted sample
double nearest_rank(const std::vector<double>& sorted, double q) {
  const size_t rank = static_cast<size_t>(std::ceil(q * static_cast<double>(sorted.size())));
  return sorted[std::max<size_t>(rank, 1) - 1];
}

TEST(TimingHistogram, PercentilesMatchASortedSampleToOneMicrosecond) {
  std::mt19937_64 rng(5);
  std::lognormal_distribution<double> d(std::log(1e-3), 0.2);
  TimingHistogram h;
  std::vector<double> v;
  for (int i = 0; i < 100000; ++i) {
    const double x = std::min(d(rng), 0.019);
    v.push_back(x);
    h.record(x);
  }
  std::sort(v.begin(), v.end());
  const TimingStats s = h.stats();
  EXPECT_EQ(s.count, v.size());
  EXPECT_NEAR(s.p50, nearest_rank(v, 0.50), 1e-6);
  EXPECT_NEAR(s.p99, nearest_rank(v, 0.99), 1e-6);
  EXPECT_NEAR(s.p999, nearest_rank(v, 0.999), 1e-6);
  EXPECT_NEAR(s.max, v.back(), 1e-9);
  double mean = 0;
  for (double x : v) mean += x;
  EXPECT_NEAR(s.mean, mean / static_cast<double>(v.size()), 1e-8);
}

TEST(TimingHistogram, LongValuesGoToTheOverflowAndReportTheMax) {
  TimingHistogram h;
  h.record(1e-3);
  h.record(0.5);  // beyond the 20 ms of bins
  const TimingStats s = h.stats();
  EXPECT_EQ(s.count, 2u);
  EXPECT_NEAR(s.max, 0.5, 1e-9);
  EXPECT_NEAR(s.p99, 0.5, 1e-9);
  EXPECT_NEAR(s.p50, 1e-3, 1e-6);
  h.clear();
  EXPECT_EQ(h.stats().count, 0u);
}

TEST(DeviceLoop, TicksWithIncreasingTimesAndCountsItsPeriods) {
  // only the bookkeeping is checked: timings on a shared machine are reported, not asserted
  std::atomic<int> n{0};
  std::atomic<bool> ordered{true};
  double last = -1.0;
  DeviceLoopParams p;
  p.realtime = false;
  DeviceLoop loop(p, [&](double now) {
    if (now <= last) ordered = false;
    last = now;
    ++n;
  });
  EXPECT_FALSE(loop.running());
  loop.start();
  EXPECT_TRUE(loop.running());
  while (n.load() < 50) {
    const double until = monotonic_now() + 1e-3;
    while (monotonic_now() < until) {
    }
  }
  loop.stop();
  EXPECT_FALSE(loop.running());
  const DeviceLoopStats s = loop.stats();
  EXPECT_TRUE(ordered.load());
  EXPECT_EQ(s.ticks, static_cast<uint64_t>(n.load()));
  EXPECT_EQ(s.period.count, s.ticks - 1);
  EXPECT_FALSE(s.realtime);
  EXPECT_LE(s.period.p50, s.period.p99);
  EXPECT_LE(s.period.p99, s.period.p999);
  EXPECT_LE(s.period.p999, s.period.max + 1e-12);
  // (not p50 >= the period: after a late tick the next one, on time, starts less than a
  // period later, so under load the median period can be shorter than the period)
  EXPECT_GT(s.period.p50, 0.0);
  EXPECT_LE(s.period.p50, s.period.max);
}

}  // namespace
}  // namespace acus::devices

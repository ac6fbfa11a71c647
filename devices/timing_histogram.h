#pragma once
// A fixed-size histogram of durations with 1 µs bins up to 20 ms (and an overflow bin), written
// by one thread and read by any: relaxed atomic counters, no lock, no allocation after
// construction. Used for the device loop's period and the link's round-trip time.

#include <atomic>
#include <cstdint>
#include <vector>

namespace acus::devices {

/// Percentiles of recorded durations [s] (0 when nothing was recorded).
struct TimingStats {
  uint64_t count = 0;
  double p50 = 0.0, p99 = 0.0, p999 = 0.0;  // nearest-rank percentiles, to the bin's upper edge
  double max = 0.0;                         // exact largest value
  double mean = 0.0;
};

/// The histogram (see the file comment).
class TimingHistogram {
 public:
  static constexpr double kBinWidth = 1e-6;  // [s]
  static constexpr int kBins = 20000;        // 0 .. 20 ms; longer values go to the overflow bin

  TimingHistogram();
  /// Records one duration [s] (negative counts as 0).
  void record(double seconds);
  /// Returns the statistics so far (consistent to within the records made while reading).
  TimingStats stats() const;
  /// Forgets everything (not concurrently with record()).
  void clear();

 private:
  std::vector<std::atomic<uint32_t>> bins_;  // kBins + 1 (overflow)
  std::atomic<uint64_t> count_{0};
  std::atomic<uint64_t> max_ns_{0};
  std::atomic<uint64_t> sum_ns_{0};
};

}  // namespace acus::devices

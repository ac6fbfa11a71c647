#include "devices/timing_histogram.h"

#include <algorithm>
#include <cmath>

namespace acus::devices {

TimingHistogram::TimingHistogram() : bins_(kBins + 1) { clear(); }

void TimingHistogram::record(double seconds) {
  const double s = std::isfinite(seconds) ? std::max(0.0, seconds) : 0.0;
  // bin b holds values in ((b-1)·w, b·w]: the reported percentile is an upper edge
  const double b = std::ceil(s / kBinWidth);
  const size_t bin = b >= kBins ? static_cast<size_t>(kBins) : static_cast<size_t>(b);
  bins_[bin].fetch_add(1, std::memory_order_relaxed);
  const uint64_t ns = static_cast<uint64_t>(std::min(s, 1e9) * 1e9);
  sum_ns_.fetch_add(ns, std::memory_order_relaxed);
  uint64_t old = max_ns_.load(std::memory_order_relaxed);
  while (ns > old && !max_ns_.compare_exchange_weak(old, ns, std::memory_order_relaxed)) {
  }
  count_.fetch_add(1, std::memory_order_release);
}

TimingStats TimingHistogram::stats() const {
  TimingStats st;
  std::vector<uint32_t> b(bins_.size());
  uint64_t n = 0;
  for (size_t i = 0; i < bins_.size(); ++i) {
    b[i] = bins_[i].load(std::memory_order_relaxed);
    n += b[i];
  }
  st.count = n;
  if (n == 0) return st;
  st.max = static_cast<double>(max_ns_.load(std::memory_order_relaxed)) * 1e-9;
  st.mean = static_cast<double>(sum_ns_.load(std::memory_order_relaxed)) * 1e-9 / static_cast<double>(n);
  auto percentile = [&](double q) {
    // nearest rank: the smallest value with at least ceil(q·n) values at or below it
    const uint64_t rank = std::max<uint64_t>(1, static_cast<uint64_t>(std::ceil(q * static_cast<double>(n))));
    uint64_t seen = 0;
    for (size_t i = 0; i < b.size(); ++i) {
      seen += b[i];
      if (seen >= rank) return i >= static_cast<size_t>(kBins) ? st.max : static_cast<double>(i) * kBinWidth;
    }
    return st.max;
  };
  st.p50 = std::min(percentile(0.50), st.max);
  st.p99 = std::min(percentile(0.99), st.max);
  st.p999 = std::min(percentile(0.999), st.max);
  return st;
}

void TimingHistogram::clear() {
  for (auto& x : bins_) x.store(0, std::memory_order_relaxed);
  count_.store(0);
  max_ns_.store(0);
  sum_ns_.store(0);
}

}  // namespace acus::devices

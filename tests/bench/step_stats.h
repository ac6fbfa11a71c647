#pragma once
// Summary of a series of step times for the profiling tools (acus_tissue_profile,
// acus_needle_profile); quantiles through app::percentile, the one used by acus bench.

#include <algorithm>
#include <vector>

#include "app/experiment.h"

namespace acus::bench {

struct Stats {
  double min = 0, median = 0, mean = 0, p99 = 0, max = 0;
};

inline Stats stats(const std::vector<double>& v) {
  Stats s;
  if (v.empty()) return s;
  s.min = *std::min_element(v.begin(), v.end());
  s.max = *std::max_element(v.begin(), v.end());
  for (double x : v) s.mean += x / static_cast<double>(v.size());
  s.median = app::percentile(v, 0.5);
  s.p99 = app::percentile(v, 0.99);
  return s;
}

}  // namespace acus::bench

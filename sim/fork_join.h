#pragma once
// sim::ForkJoin: the step's second core. One helper thread that shares the parts of a job with
// the calling thread: run(n, f) calls f(0) .. f(n-1), each exactly once, on whichever of the two
// threads claims it first, and returns when all are done. The caller starts on the parts itself
// while the helper wakes up, so a helper that is slow to wake (a loaded machine) or absent
// (ForkJoin(false)) costs nothing but the parallelism: the caller then runs every part.
//
// Which thread runs which part varies from run to run, so a part must write only what it owns
// (its elements, its own buffer) for the result to be the same bitwise whatever the timing.

#include <atomic>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

namespace acus::sim {

class ForkJoin {
 public:
  /// Starts the helper thread when `helper` (else run() is a plain loop on the caller).
  explicit ForkJoin(bool helper = true);
  ~ForkJoin();
  ForkJoin(const ForkJoin&) = delete;
  ForkJoin& operator=(const ForkJoin&) = delete;

  /// Runs f(0) .. f(parts - 1) on the caller and the helper; returns when every part is done.
  /// Not reentrant: f must not call run() of the same ForkJoin.
  void run(int parts, const std::function<void(int)>& f);

  /// Whether there is a helper thread.
  bool parallel() const { return helper_.joinable(); }

  /// Parts the helper ran since construction (for tests and the benchmarks' counters).
  long helper_parts() const { return helper_parts_.load(std::memory_order_relaxed); }

 private:
  void helper_loop();
  // claims and runs parts of job generation `gen` until none is left; returns how many it ran
  int work(unsigned long long gen);

  std::thread helper_;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false;
  long posted_ = 0;  // job generation, under mutex_ and read by the helper

  // the current job: generation (high 32 bits), part count (next 16) and next part to claim
  // (low 16) in one word, so that a claim is one compare-and-swap that fails for a finished
  // job's generation; job_ is written before the word is published
  const std::function<void(int)>* job_ = nullptr;
  std::atomic<unsigned long long> claim_{0};
  std::atomic<int> done_{0};  // parts of the current job finished
  std::atomic<long> helper_parts_{0};
};

}  // namespace acus::sim

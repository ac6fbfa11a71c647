#include "sim/fork_join.h"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace acus::sim {

namespace {

inline void cpu_relax() {
#if defined(__x86_64__)
  _mm_pause();
#endif
}

constexpr unsigned long long kIndexMask = 0xffffULL;

}  // namespace

ForkJoin::ForkJoin(bool helper) {
  if (helper) helper_ = std::thread([this] { helper_loop(); });
}

ForkJoin::~ForkJoin() {
  if (!helper_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_one();
  helper_.join();
}

int ForkJoin::work(unsigned long long gen) {
  int ran = 0;
  unsigned long long s = claim_.load(std::memory_order_acquire);
  for (;;) {
    if ((s >> 32) != gen) return ran;  // another job's word: this one is over
    const int parts = static_cast<int>((s >> 16) & kIndexMask);
    const int index = static_cast<int>(s & kIndexMask);
    if (index >= parts) return ran;
    if (!claim_.compare_exchange_weak(s, s + 1, std::memory_order_acq_rel,
                                      std::memory_order_acquire)) {
      continue;  // s now holds the word's current value
    }
    (*job_)(index);
    ++ran;
    done_.fetch_add(1, std::memory_order_acq_rel);
    s = claim_.load(std::memory_order_acquire);
  }
}

void ForkJoin::helper_loop() {
  long seen = 0;
  for (;;) {
    unsigned long long gen = 0;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] { return stop_ || posted_ != seen; });
      if (stop_) return;
      seen = posted_;
      gen = static_cast<unsigned long long>(seen) & 0xffffffffULL;
    }
    const int ran = work(gen);
    if (ran > 0) helper_parts_.fetch_add(ran, std::memory_order_relaxed);
  }
}

void ForkJoin::run(int parts, const std::function<void(int)>& f) {
  if (parts <= 0) return;
  if (!helper_.joinable() || parts == 1) {
    for (int i = 0; i < parts; ++i) f(i);
    return;
  }
  unsigned long long gen = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    job_ = &f;
    done_.store(0, std::memory_order_relaxed);
    ++posted_;
    gen = static_cast<unsigned long long>(posted_) & 0xffffffffULL;
    claim_.store((gen << 32) | (static_cast<unsigned long long>(parts) << 16),
                 std::memory_order_release);
  }
  wake_.notify_one();
  work(gen);
  // the helper is finishing a part it claimed: it is running, so spin (briefly) for it
  int spins = 0;
  while (done_.load(std::memory_order_acquire) < parts) {
    if (++spins < 4096) {
      cpu_relax();
    } else {
      std::this_thread::yield();
    }
  }
}

}  // namespace acus::sim

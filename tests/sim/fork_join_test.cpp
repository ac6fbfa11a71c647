// sim::ForkJoin (sim/fork_join.h): every part runs exactly once, on the caller or the helper,
// and without a helper the caller runs them all in order.

#include "sim/fork_join.h"

#include <gtest/gtest.h>

#include <array>
#include <atomic>
#include <chrono>
#include <thread>

namespace acus::sim {
namespace {

TEST(ForkJoin, RunsEveryPartExactlyOnce) {
  ForkJoin fj;
  ASSERT_TRUE(fj.parallel());
  std::array<std::atomic<int>, 7> count{};
  for (int rep = 0; rep < 500; ++rep) {
    fj.run(7, [&](int i) { count[i].fetch_add(1); });
    // every part of this run is done when run() returns
    for (int i = 0; i < 7; ++i) ASSERT_EQ(count[i].load(), rep + 1) << "part " << i;
  }
  fj.run(0, [&](int) { FAIL() << "no parts, no calls"; });
}

TEST(ForkJoin, TheHelperTakesPartsThatLastLongEnoughForItToWake) {
  ForkJoin fj;
  const std::thread::id caller = std::this_thread::get_id();
  std::atomic<int> on_helper{0};
  for (int rep = 0; rep < 50 && on_helper.load() == 0; ++rep) {
    fj.run(2, [&](int) {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
      if (std::this_thread::get_id() != caller) on_helper.fetch_add(1);
    });
  }
  EXPECT_GT(on_helper.load(), 0);
  EXPECT_GT(fj.helper_parts(), 0);
}

TEST(ForkJoin, WithoutAHelperTheCallerRunsThePartsInOrder) {
  ForkJoin fj(false);
  EXPECT_FALSE(fj.parallel());
  const std::thread::id caller = std::this_thread::get_id();
  int next = 0;
  fj.run(5, [&](int i) {
    EXPECT_EQ(i, next);
    EXPECT_EQ(std::this_thread::get_id(), caller);
    ++next;
  });
  EXPECT_EQ(next, 5);
  EXPECT_EQ(fj.helper_parts(), 0);
}

}  // namespace
}  // namespace acus::sim

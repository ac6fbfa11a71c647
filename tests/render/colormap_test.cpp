// The von Mises colour map and its range: viridis' published end points, lightness rising
// monotonically (so the colour bar reads in order, also in grey), the inverse used by the
// screenshot tests, and the automatic range.

#include "render/colormap.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace acus::render {
namespace {

// Rec. 709 luma of a gamma-encoded colour: a proxy for perceived lightness.
float luma(const Eigen::Vector3f& c) { return 0.2126f * c.x() + 0.7152f * c.y() + 0.0722f * c.z(); }

TEST(Colormap, ViridisEndsAtItsPublishedColoursAndClamps) {
  EXPECT_LT((viridis(0.0f) - Eigen::Vector3f(0x44, 0x01, 0x54) / 255.0f).norm(), 1e-6f);
  EXPECT_LT((viridis(1.0f) - Eigen::Vector3f(0xFD, 0xE7, 0x25) / 255.0f).norm(), 1e-6f);
  // the quartiles of the published map, #3B528B, #21908C, #5DC863 (within 8-bit rounding and
  // the piecewise-linear approximation)
  EXPECT_LT((viridis(0.25f) - Eigen::Vector3f(0x3B, 0x52, 0x8B) / 255.0f).cwiseAbs().maxCoeff(),
            0.02f);
  EXPECT_LT((viridis(0.5f) - Eigen::Vector3f(0x21, 0x90, 0x8C) / 255.0f).cwiseAbs().maxCoeff(),
            0.02f);
  EXPECT_LT((viridis(0.75f) - Eigen::Vector3f(0x5D, 0xC8, 0x63) / 255.0f).cwiseAbs().maxCoeff(),
            0.02f);
  EXPECT_EQ(viridis(-1.0f), viridis(0.0f));
  EXPECT_EQ(viridis(2.0f), viridis(1.0f));
  EXPECT_EQ(viridis(std::nanf("")), viridis(0.0f));
}

TEST(Colormap, ViridisLightnessRisesMonotonically) {
  float last = -1.0f;
  for (int i = 0; i <= 200; ++i) {
    const float l = luma(viridis(static_cast<float>(i) / 200.0f));
    EXPECT_GT(l, last) << "at t = " << i / 200.0;
    last = l;
  }
}

TEST(Colormap, InverseRecoversT) {
  for (int i = 0; i <= 50; ++i) {
    const float t = static_cast<float>(i) / 50.0f;
    float d = 1.0f;
    EXPECT_NEAR(viridis_inverse(viridis(t), &d), t, 1e-3f);
    EXPECT_LT(d, 1e-4f);
  }
  // a colour far from the map (the tissue's tan) is far from every point of it
  float d = 0.0f;
  viridis_inverse(Eigen::Vector3f(0.96f, 0.84f, 0.48f), &d);
  EXPECT_GT(d, 0.15f);
}

TEST(Colormap, NiceCeilingAndTicks) {
  EXPECT_DOUBLE_EQ(nice_ceiling(0.7), 0.8);
  EXPECT_DOUBLE_EQ(nice_ceiling(0.9), 1.0);
  EXPECT_DOUBLE_EQ(nice_ceiling(1.0), 1.0);
  EXPECT_DOUBLE_EQ(nice_ceiling(1.3), 1.5);
  EXPECT_DOUBLE_EQ(nice_ceiling(2.2), 2.5);
  EXPECT_DOUBLE_EQ(nice_ceiling(3.0), 3.0);
  EXPECT_DOUBLE_EQ(nice_ceiling(4.5), 5.0);
  EXPECT_DOUBLE_EQ(nice_ceiling(8.5), 10.0);
  EXPECT_DOUBLE_EQ(nice_ceiling(2600.0), 3000.0);
  EXPECT_NEAR(nice_ceiling(0.013), 0.015, 1e-12);
  EXPECT_EQ(colorbar_ticks(2.0), (std::vector<double>{0.0, 0.5, 1.0, 1.5, 2.0}));
  EXPECT_EQ(colorbar_ticks(5.0).size(), 6u);
  const auto six = colorbar_ticks(0.6);
  ASSERT_EQ(six.size(), 4u);
  for (size_t i = 0; i < six.size(); ++i) EXPECT_NEAR(six[i], 0.2 * static_cast<double>(i), 1e-12);
  EXPECT_EQ(colorbar_ticks(3.7), (std::vector<double>{0.0, 3.7}));
  for (double top : {0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 30.0}) {
    const auto t = colorbar_ticks(top);
    EXPECT_GE(t.size(), 4u) << top;
    EXPECT_LE(t.size(), 7u) << top;
    EXPECT_NEAR(t.back(), top, 1e-9 * top) << top;
  }
}

TEST(Colormap, AutoRangeIgnoresAFewSingularNodes) {
  std::vector<float> v(1000, 1000.0f);  // 1 kPa everywhere
  v[3] = 1e6f;                          // one node at a clamp corner
  EXPECT_FLOAT_EQ(auto_stress_range(v), 1000.0f);
  EXPECT_FLOAT_EQ(auto_stress_range({}), 100.0f);
  EXPECT_FLOAT_EQ(auto_stress_range(std::vector<float>(10, 0.0f)), 100.0f);  // the floor
}

}  // namespace
}  // namespace acus::render

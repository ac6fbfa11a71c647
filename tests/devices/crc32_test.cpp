#include "devices/crc32.h"

#include <gtest/gtest.h>
#include <zlib.h>

#include <random>
#include <string_view>
#include <vector>

namespace acus::devices {
namespace {

std::span<const uint8_t> bytes_of(std::string_view s) {
  return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
}

TEST(Crc32, CheckValueOfTheStandard) {
  // the catalogue check value of CRC-32/ISO-HDLC
  EXPECT_EQ(crc32(bytes_of("123456789")), 0xCBF43926u);
  EXPECT_EQ(crc32(bytes_of("")), 0u);
}

TEST(Crc32, MatchesZlibOnRandomBuffers) {
  std::mt19937 rng(7);
  for (int n : {1, 3, 64, 100, 1000}) {
    std::vector<uint8_t> b(static_cast<size_t>(n));
    for (auto& x : b) x = static_cast<uint8_t>(rng());
    const uLong z = ::crc32(::crc32(0L, Z_NULL, 0), b.data(), static_cast<uInt>(b.size()));
    EXPECT_EQ(crc32(b), static_cast<uint32_t>(z)) << n << " bytes";
  }
}

TEST(Crc32, ContinuesAcrossPieces) {
  const auto all = bytes_of("the quick brown fox");
  EXPECT_EQ(crc32(all.subspan(9), crc32(all.first(9))), crc32(all));
}

}  // namespace
}  // namespace acus::devices

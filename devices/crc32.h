#pragma once
// CRC-32 (ISO-HDLC / IEEE 802.3, the one of zlib and Ethernet): reflected polynomial 0xEDB88320,
// initial value 0xFFFFFFFF, final XOR 0xFFFFFFFF. Check value: crc32("123456789") = 0xCBF43926.

#include <cstddef>
#include <cstdint>
#include <span>

namespace acus::devices {

/// Returns the CRC-32 of `bytes`; `crc` continues a previous result (0 to start).
uint32_t crc32(std::span<const uint8_t> bytes, uint32_t crc = 0);

}  // namespace acus::devices

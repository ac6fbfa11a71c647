#!/usr/bin/env python3
"""Writes the seed corpus of the OpenIGTLink fuzzer (tests/fuzz/igtl_corpus): a TRANSFORM
"Target", a STRING and a GET_TRANS, version 1 headers, built from the protocol's layout with
Python's struct and an independent CRC-64 (ECMA-182 polynomial, as OpenIGTLink uses), not with
the library; igtl_fuzz_driver_smoke feeds them and prints how many messages it accepted."""
import os
import struct

POLY = 0x42F0E1EBA9EA3693
MASK = (1 << 64) - 1


def crc64(data):
    crc = 0
    for byte in data:
        crc ^= byte << 56
        for _ in range(8):
            crc = ((crc << 1) ^ POLY) & MASK if crc & (1 << 63) else (crc << 1) & MASK
    return crc


def message(kind, device, body):
    header = struct.pack(">H12s20sQQQ", 1, kind.encode(), device.encode(), 0, len(body), crc64(body))
    return header + body


here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "igtl_corpus")
os.makedirs(here, exist_ok=True)
# rotation columns then translation [mm]: R = (-4, -5, 15)
transform = struct.pack(">12f", 1, 0, 0, 0, 1, 0, 0, 0, 1, -4, -5, 15)
text = b"hello Acus"
files = {
    "transform.bin": message("TRANSFORM", "Target", transform),
    "string.bin": message("STRING", "Note", struct.pack(">HH", 3, len(text)) + text),
    "get_trans.bin": message("GET_TRANS", "", b""),
}
files["stream.bin"] = files["get_trans.bin"] + files["transform.bin"] + files["string.bin"]
for name, data in files.items():
    with open(os.path.join(here, name), "wb") as f:
        f.write(data)

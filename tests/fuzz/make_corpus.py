#!/usr/bin/env python3
"""Writes the seed corpus of the packet fuzzer: one command and one feedback packet, built from
the layout table in devices/README.md with Python's struct and zlib (independently of the C++
encoder; tests/devices/teleop_packet_test.cpp decodes them)."""
import math
import os
import struct
import zlib

here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")
os.makedirs(here, exist_ok=True)


def header(typ, payload, seq, t_ns, echo_ns):
    return b"ACTL" + struct.pack("<BBHIQQ", 1, typ, payload, seq, t_ns, echo_ns)


cmd = header(1, 68, 1, 1000000, 0)
cmd += struct.pack("<BBH", 0, 1, 0)  # absolute, pedal, reserved
cmd += struct.pack("<3d", 0.0, 0.0, 0.01)  # position [m]
cmd += struct.pack("<4d", math.cos(0.1), 0.0, 0.0, math.sin(0.1))  # w x y z: 0.2 rad about z
cmd += struct.pack("<d", 0.005)  # grasp [m]
cmd += struct.pack("<I", zlib.crc32(cmd))

fb = header(2, 52, 1, 2000000, 1000000)
fb += struct.pack("<BBH", 2, 255, 1)  # Engaged, no fault, clamped
fb += struct.pack("<3d", 0.0, 0.0, 1.5)  # force [N]
fb += struct.pack("<3d", 0.0, 0.0, 0.02)  # tool position [m]
fb += struct.pack("<I", zlib.crc32(fb))

assert len(cmd) == 100 and len(fb) == 84
with open(os.path.join(here, "command.bin"), "wb") as f:
    f.write(cmd)
with open(os.path.join(here, "feedback.bin"), "wb") as f:
    f.write(fb)

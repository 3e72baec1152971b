#!/usr/bin/env python3
"""Writes robots-targets.csv: the target b_t of Section 5 as a noisy
camera would report it, for examples/games/robots-targets.toml.

    python3 examples/inputs/gen-robots-targets.py > examples/inputs/robots-targets.csv

The target moves as in the paper, b_t = 10 + 2.5 [cos(t/20); sin(t/10)];
the camera reports it every 0.5 s over 0..300 s with independent Gaussian
noise of standard deviation 0.2 on each coordinate (seeded: the file is the
same every time). Between reports nashtrack interpolates linearly
(docs/inputs.md).
"""
import math
import random

PERIOD = 0.5
HORIZON = 300.0
NOISE = 0.2

rng = random.Random(2026)
print("# b_t = 10 + 2.5 [cos(t/20); sin(t/10)] every 0.5 s, noise sd 0.2 (gen-robots-targets.py)")
print("t,bx,by")
for k in range(int(HORIZON / PERIOD) + 1):
    t = k * PERIOD
    bx = 10 + 2.5 * math.cos(t / 20) + rng.gauss(0, NOISE)
    by = 10 + 2.5 * math.sin(t / 10) + rng.gauss(0, NOISE)
    print(f"{t:g},{bx:.6f},{by:.6f}")

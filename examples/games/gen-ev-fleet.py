#!/usr/bin/env python3
"""Writes ev-fleet.csv: the 100 electric vehicles of ev-charging.toml, one
row per vehicle in player order.

    xmax  the charger's largest rate (kW): 3.7, 7.4 or 11, in proportions
          0.3, 0.5, 0.2 (single-phase 16 A, 32 A, three-phase 16 A);
    r     the rate the owner would charge at with no price (kW), uniform
          in [2, 8] and at most xmax;
    q     how much the owner minds charging at another rate than r
          (the weight of the quadratic discomfort), uniform in [0.1, 0.3].

The draws come from Python's random.Random(SEED), so the file is the
fleet:

    python3 examples/games/gen-ev-fleet.py > examples/games/ev-fleet.csv
"""
import random

SEED = 2013
VEHICLES = 100

rng = random.Random(SEED)
print("xmax,r,q")
for _ in range(VEHICLES):
    xmax = rng.choices([3.7, 7.4, 11.0], weights=[0.3, 0.5, 0.2])[0]
    r = min(round(rng.uniform(2.0, 8.0), 3), xmax)
    q = round(rng.uniform(0.1, 0.3), 4)
    print(f"{xmax},{r},{q}")

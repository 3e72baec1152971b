#!/usr/bin/env python3
"""Publishes a moving target as the live inputs `bx` and `by` of
examples/games/robots-targets.toml (docs/inputs.md), the way a camera
bridge would: plain Zenoh puts of decimal text, nothing of nashtrack's.

    pip install eclipse-zenoh
    nashtrack launch --game examples/games/robots-targets.toml --inputs live \\
        --realtime --ticks 3000 --eps 0.05 --tau 10 --q 20 \\
        --run-id 7 --base-port 7600 --watch 127.0.0.1:8080 &
    python3 examples/inputs/live-target.py --connect tcp/127.0.0.1:7600 --run-id 7

The target circles (12, 12) with radius 4 every 30 s, reported every
0.1 s with noise of sd 0.2, until the run ends or Ctrl-C.
"""
import argparse
import json
import math
import random
import time

import zenoh

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--connect", default="tcp/127.0.0.1:7600", help="an endpoint of the run (launch's --base-port)")
p.add_argument("--run-id", type=int, default=7, help="the run's --run-id")
p.add_argument("--period", type=float, default=0.1, help="seconds between reports")
p.add_argument("--seconds", type=float, default=300.0, help="how long to publish")
a = p.parse_args()

conf = zenoh.Config()
conf.insert_json5("mode", json.dumps("client"))
conf.insert_json5("connect/endpoints", json.dumps([a.connect]))
conf.insert_json5("scouting/multicast/enabled", "false")
rng = random.Random(1)
prefix = f"nashtrack/{a.run_id:016x}/input"
with zenoh.open(conf) as session:
    start = time.monotonic()
    while (now := time.monotonic() - start) < a.seconds:
        angle = 2 * math.pi * now / 30
        bx = 12 + 4 * math.cos(angle) + rng.gauss(0, 0.2)
        by = 12 + 4 * math.sin(angle) + rng.gauss(0, 0.2)
        session.put(f"{prefix}/bx", f"{bx:.4f}")
        session.put(f"{prefix}/by", f"{by:.4f}")
        time.sleep(a.period)

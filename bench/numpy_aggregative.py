"""Aggregative tracking vectorised with numpy: the baseline a researcher
would otherwise write for the game of the schema's example (docs/
aggregative.md), the players' iteration alone (no reference solve, no
errors). Prints ticks per second (median of 5 timed runs).

    J_i = 0.5 c_i x^2 - x (a + sin(0.1 t) - s),   c_i = 1.5 + sin(1.7 i)
    0 <= x_i <= 2 + 0.5 sin(0.05 t + i)

One tick: predict (eq. yuce, depth q) the strategies and shift the
trackers by the same change, then tau = 1 correction step on a ring:
x+ = clip(x - eps F(x, s)), s+ = s + alpha (s_{i-1} + s_{i+1} - 2 s_i)
+ x+ - x.
"""
import argparse
import time

import numpy as np


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--players", type=int, default=100_000)
    p.add_argument("--q", type=int, default=5)
    p.add_argument("--eps", type=float, default=0.1)
    p.add_argument("--alpha", type=float, default=0.3)
    p.add_argument("--h", type=float, default=0.1)
    p.add_argument("--seconds", type=float, default=1.0)
    a = p.parse_args()
    n, q = a.players, a.q
    i = np.arange(n, dtype=float)
    c = 1.5 + np.sin(1.7 * i)
    inv_n = 1.0 / n
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 1.0, n)
    s = x.copy()
    hist = [x.copy() for _ in range(q + 1)]
    k = 0

    def tick(x, s, k):
        t = k * a.h
        hist_k = hist[k % (q + 1)]
        hist_k[:] = x
        if k >= q:
            old = hist[(k - q) % (q + 1)]
            pred = (q + 1) / q * x - old / q
        else:
            pred = x
        s = s + (pred - x)
        x = pred
        f = c * x - (4.0 + np.sin(0.1 * t) - s) + x * inv_n
        hi = 2.0 + 0.5 * np.sin(0.05 * t + i)
        xn = np.clip(x - a.eps * f, 0.0, hi)
        sn = s + a.alpha * (np.roll(s, 1) + np.roll(s, -1) - 2.0 * s) + (xn - x)
        return xn, sn

    for _ in range(q + 10):
        k += 1
        x, s = tick(x, s, k)
    rates = []
    for _ in range(5):
        start = time.perf_counter()
        ticks = 0
        while time.perf_counter() - start < a.seconds:
            k += 1
            x, s = tick(x, s, k)
            ticks += 1
        rates.append(ticks / (time.perf_counter() - start))
    rates.sort()
    print(rates[2])


if __name__ == "__main__":
    main()

"""The same DPCA tick, vectorised with numpy: the baseline a researcher
would otherwise write. Prints ticks per second (median of 5 timed runs).

One tick, as in nashtrack's simulator: predict (eq. yuce) from a ring of
q+1 past iterates, one correction step (consensus on the ring + gradient on
each player's own block), the referee's exact x*(t) from a factored Q, and
the tracking and consensus errors.
"""
import argparse
import time

import numpy as np


def build(scenario, n_players, d):
    n = n_players * d
    if scenario == "robots":
        g1 = g2 = 0.1
        g3 = 0.875
        q_mat = (g1 + g2) * np.eye(n) + g3 / n_players**3 * np.kron(np.ones((n_players, n_players)), np.eye(d))
        centre = np.array([[8 + 6 * i, 8 + 6 * i] for i in range(n_players)], dtype=float).reshape(-1)
        tc = np.tile(centre.reshape(n_players, 2).sum(0) / (2 * n_players), n_players)
        coupling = g3 / n_players**2

        def offset(t):
            o = np.tile([5 * np.cos(t / 20), 5 * np.sin(t / 10)], n_players)
            return -g1 * (centre + o) - (g2 + coupling) * (tc + o / 2)
    else:
        rng = np.random.default_rng(0)
        k = 0.5
        q_mat = rng.uniform(-k / (n - 1), k / (n - 1), (n, n))
        for i in range(n_players):
            q_mat[i * d:(i + 1) * d, i * d:(i + 1) * d] = (1 + k) * np.eye(d)
        m, a = rng.uniform(-5, 5, n), rng.uniform(0, 2, n)
        w, phi = rng.uniform(0.05, 0.2, n), rng.uniform(0, 2 * np.pi, n)

        def offset(t):
            return m + a * np.sin(w * t + phi)
    return q_mat, offset


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="robots")
    ap.add_argument("--players", type=int, default=5)
    ap.add_argument("--dim", type=int, default=2)
    ap.add_argument("--q", type=int, default=400)
    ap.add_argument("--alpha", type=float, default=0.05)
    ap.add_argument("--eps", type=float, default=0.01)
    ap.add_argument("--h", type=float, default=0.1)
    ap.add_argument("--budget", type=float, default=0.4)
    args = ap.parse_args()
    N, d, q = args.players, args.dim, args.q
    n = N * d
    q_mat, offset = build(args.scenario, N, d)
    q_inv = np.linalg.inv(q_mat)
    q_blocks = q_mat.reshape(N, d, n)
    cap = q + 1
    hist = np.zeros((cap, N, n))
    x = np.random.default_rng(1).uniform(0, 10, (N, n))
    hist[0] = x
    ar = np.arange(N)
    ahead, behind = (q + 1) / q, 1 / q
    state = {"k": 0}

    def tick():
        k = state["k"]
        t = (k + 1) * args.h
        if k >= q:
            xp = ahead * hist[k % cap] - behind * hist[(k - q) % cap]
        else:
            xp = hist[k % cap].copy()
        c = offset(t)
        grad = np.einsum("idn,in->id", q_blocks, xp) + c.reshape(N, d)
        lap = 2 * xp - np.roll(xp, 1, axis=0) - np.roll(xp, -1, axis=0)
        xn = xp - args.alpha * lap
        xn.reshape(N, N, d)[ar, ar, :] -= args.eps * grad
        hist[(k + 1) % cap] = xn
        xs = -q_inv @ c
        tracking = np.linalg.norm(xn - xs)
        consensus = np.linalg.norm(xn - xn.mean(0))
        state["k"] = k + 1
        return tracking, consensus

    for _ in range(q + 10):
        tick()
    rates = []
    for _ in range(5):
        start = time.perf_counter()
        count = 0
        while time.perf_counter() - start < args.budget:
            for _ in range(16):
                tick()
            count += 16
        rates.append(count / (time.perf_counter() - start))
    rates.sort()
    print(f"{rates[2]:.3f}")


if __name__ == "__main__":
    main()

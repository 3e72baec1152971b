"""The same lockstep DPCA run written with DISROPT: one MPI rank per player.

The baseline of nashtrack's networked lockstep (docs/benchmarks.md,
"Against DISROPT"). Each tick, as `nashtrack launch` does it in lockstep:

- rank 0 (also player 0) broadcasts the sampling instant t_k (the tick);
- every rank predicts (eq. yuce, from a ring of q+1 past iterates) and runs
  tau correction steps (eq. correctstep), each one a DISROPT
  `Agent.neighbors_exchange` of its whole estimate with its ring
  neighbours, then consensus plus a gradient step on its own block;
- every rank sends its estimate to rank 0 (the report), which computes the
  tracking error against x*(t_k) and the consensus error.

Game and step sizes are the paper's robots (the shapes of bench/numpy_tick.py).
Run it as

    mpirun --oversubscribe -np 5 python bench/disropt_dpca.py --tau 10 --ticks 500

(as root add --allow-run-as-root). Rank 0 prints ticks per second of the
timed ticks (after a warm-up of q + 10 ticks) and the last errors.
Needs `pip install disropt mpi4py numpy` over an MPI (Debian's openmpi-bin
and libopenmpi-dev).
"""
import argparse
import os
import sys
import time

import numpy as np
from mpi4py import MPI
from disropt.agents import Agent
from disropt.utils.graph_constructor import ring_graph

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from numpy_tick import build  # noqa: E402  (the same game as the numpy baseline)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dim", type=int, default=2)
    ap.add_argument("--q", type=int, default=20)
    ap.add_argument("--tau", type=int, default=1)
    ap.add_argument("--alpha", type=float, default=0.05)
    ap.add_argument("--eps", type=float, default=0.01)
    ap.add_argument("--h", type=float, default=0.1)
    ap.add_argument("--ticks", type=int, default=1000)
    args = ap.parse_args()

    comm = MPI.COMM_WORLD
    N, i = comm.Get_size(), comm.Get_rank()
    d, q, tau = args.dim, args.q, args.tau
    n = N * d
    q_mat, offset = build("robots", N, d)
    own = slice(i * d, (i + 1) * d)
    q_own = q_mat[own]
    q_inv = np.linalg.inv(q_mat) if i == 0 else None

    adj = ring_graph(N)
    neighbours = [int(j) for j in np.nonzero(adj[i])[0]]
    agent = Agent(in_neighbors=neighbours, out_neighbors=neighbours)

    cap = q + 1
    hist = np.zeros((cap, n))
    x = np.random.default_rng(1 + i).uniform(0, 10, n)
    hist[0] = x
    ahead, behind = (q + 1) / q, 1 / q

    def tick(k):
        nonlocal x
        t = comm.bcast((k + 1) * args.h if i == 0 else None, root=0)
        if k >= q:
            x = ahead * hist[k % cap] - behind * hist[(k - q) % cap]
        else:
            x = hist[k % cap].copy()
        c = offset(t)
        for _ in range(tau):
            got = agent.neighbors_exchange(x)
            lap = sum(x - got[j] for j in neighbours)
            grad = q_own @ x + c[own]
            x = x - args.alpha * lap
            x[own] -= args.eps * grad
        hist[(k + 1) % cap] = x
        reports = comm.gather(x, root=0)
        if i == 0:
            xs = -q_inv @ c
            stack = np.array(reports)
            tracking = np.linalg.norm(stack - xs)
            consensus = np.linalg.norm(stack - stack.mean(0))
            return tracking, consensus
        return None

    warm = q + 10
    for k in range(warm):
        tick(k)
    comm.Barrier()
    start = time.perf_counter()
    last = None
    for k in range(warm, warm + args.ticks):
        last = tick(k)
    elapsed = time.perf_counter() - start
    if i == 0:
        print(f"ticks per second {args.ticks / elapsed:.3f}")
        print(f"last errors: tracking {last[0]:.4e}, consensus {last[1]:.4e}")


if __name__ == "__main__":
    main()

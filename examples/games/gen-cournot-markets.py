#!/usr/bin/env python3
"""Writes cournot-markets.toml: a time-varying version of the Nash-Cournot
market of Yi & Pavel (Automatica 2019, Section 6): 20 firms sell in 7
markets whose total capacities are shared constraints.

Firm i produces x_i = (x_i_0, x_i_1) for its two markets m(i, 0) and
m(i, 1) (Yi & Pavel let a firm serve one or more markets; here every firm
serves two, so that every strategy has the same dimension). Its cost is

    J_i = pi_i |x_i|^2 + b_i . x_i - sum_c P_{m(i,c)}(S) x_i_c,
    P_m(S) = Pbar_m - chi_m S_m,   S_m = every firm's production for market m,

with capacity boxes 0 <= x_i_c <= Theta_i_c and the markets' capacities
S_m <= r_m (1 + 0.3 sin(w_m t + phi_m)) as shared constraints. The random
draws (the ranges are Yi & Pavel's as this project reads them: pi in
[1, 8], b in [0.1, 0.6], Pbar in [10, 20], chi in [1, 3], r in [1, 2];
Theta in [1, 1.5]) come from Python's random.Random(SEED) and are
written into the file, so the file is the game.

    python3 examples/games/gen-cournot-markets.py > examples/games/cournot-markets.toml
"""
import random

SEED = 2019
FIRMS, MARKETS = 20, 7

rng = random.Random(SEED)
u = lambda lo, hi: round(rng.uniform(lo, hi), 4)
markets = []
for i in range(FIRMS):
    # Firm i serves market i mod 7 and one other market drawn at random.
    first = i % MARKETS
    second = rng.choice([m for m in range(MARKETS) if m != first])
    markets.append((first, second))
pi = [u(1, 8) for _ in range(FIRMS)]
b = [(u(0.1, 0.6), u(0.1, 0.6)) for _ in range(FIRMS)]
theta = [(u(1, 1.5), u(1, 1.5)) for _ in range(FIRMS)]
pbar = [u(10, 20) for _ in range(MARKETS)]
chi = [u(1, 3) for _ in range(MARKETS)]
r = [u(1, 2) for _ in range(MARKETS)]
w = [u(0.02, 0.08) for _ in range(MARKETS)]
phi = [u(0, 6.2832) for _ in range(MARKETS)]

def supply(m):
    return " + ".join(f"x{i}_{c}" for i in range(FIRMS) for c in range(2) if markets[i][c] == m)

print(__doc__.strip().replace("\n", "\n# ").join(["# ", ""]))
print(f"# Generated with SEED = {SEED}.")
print('name = "Nash-Cournot markets (Yi & Pavel 2019, time-varying capacities)"')
print(f"players = {FIRMS}\ndim = 2\n")
print("[init]\nlow = 0.0\nhigh = 1.0\n")
for i in range(FIRMS):
    terms = [f"{pi[i]}*(x{i}_0^2 + x{i}_1^2) + {b[i][0]}*x{i}_0 + {b[i][1]}*x{i}_1"]
    for c in range(2):
        m = markets[i][c]
        terms.append(f"- ({pbar[m]} - {chi[m]}*({supply(m)}))*x{i}_{c}")
    print(f"# firm {i} serves markets {markets[i][0]} and {markets[i][1]}")
    print(f"[[cost]]\nplayer = {i}\nJ = \"{' '.join(terms)}\"")
    print(f"[[local]]\nplayer = {i}\nlow = [\"0\", \"0\"]\nhigh = [\"{theta[i][0]}\", \"{theta[i][1]}\"]\n")
for m in range(MARKETS):
    print(f"# market {m}: S_{m} <= r_{m}(t)")
    print(f"[[shared]]\nb = \"{r[m]}*(1 + 0.3*sin({w[m]}*t + {phi[m]}))\"")
    for i in range(FIRMS):
        for c in range(2):
            if markets[i][c] == m:
                a = ["1", "0"] if c == 0 else ["0", "1"]
                print(f"[[shared.term]]\nplayer = {i}\na = [\"{a[0]}\", \"{a[1]}\"]")
    print()

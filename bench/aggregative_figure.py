"""Draws docs/aggregative/tail-vs-n.png from the table that

    NASHTRACK_BENCH_SWEEP=600 cargo bench -p nashtrack-sim --bench aggregative > sweep.md

prints: the tail (second half) mean tracking error over the initial
error, against N, with and without the budget.

    python3 bench/aggregative_figure.py sweep.md docs/aggregative/tail-vs-n.png
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def main(table, out):
    rows = {"no": [], "yes": []}
    for line in open(table):
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 5 or not cells[0].isdigit():
            continue
        rows[cells[1]].append((int(cells[0]), float(cells[4])))
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, label in [("no", "boxes only"), ("yes", "boxes and a budget")]:
        pts = sorted(rows[key])
        ax.loglog([p[0] for p in pts], [p[1] for p in pts], "o-", label=label)
    ax.axhline(0.01, color="grey", lw=0.8, ls="--", label="1 % of the initial error")
    ax.set_xlabel("players N (ring, d = 1, tau = 1)")
    ax.set_ylabel("tail mean tracking error / initial")
    ax.set_title("Aggregative tracking: tail error against N")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])

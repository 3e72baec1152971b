# %% [markdown]
# # A tour of nashtrack from Python
#
# A script that runs as a notebook: each `# %%` is a cell (Jupyter with
# jupytext, VS Code, or plain `python python/examples/tour.py` from the
# repository's root). It runs a game, plots its errors, checks the theory,
# defines a game in Python and runs a small trials grid.
#
# Needs `pip install ./python matplotlib pandas`.

# %%
import os
import tempfile

import matplotlib

if not os.environ.get("MPLBACKEND"):
    matplotlib.use("Agg")  # headless: the figure goes to a file
import matplotlib.pyplot as plt

import nashtrack

out_dir = os.environ.get("TOUR_OUT", tempfile.mkdtemp(prefix="nashtrack-tour-"))

# %% [markdown]
# ## A run
# The nonlinear game of `examples/games/nonlinear.toml`, with the settings
# of docs/games.md. The arrays are the trace `nashtrack sim` writes, bit for bit.

# %%
run = nashtrack.sim(game="examples/games/nonlinear.toml", eps=0.1, tau=5, q=2, ticks=600)
print(run)
print("tail mean tracking error", run.summary["tail_mean_tracking_error"])

fig, ax = plt.subplots(figsize=(7, 4))
ax.semilogy(run.t, run.tracking_error, label="tracking error")
ax.semilogy(run.t, run.consensus_error, label="consensus error")
ax.set_xlabel("t (s)")
ax.legend()
ax.set_title(run.description.split(":")[0])
figure = os.path.join(out_dir, "errors.png")
fig.savefig(figure, dpi=100)
print("wrote", figure)

# %% [markdown]
# ## What the theory says for these settings

# %%
t = nashtrack.theory(game="examples/games/nonlinear.toml", eps=0.1, tau=5, q=2)
print("mu = {mu:.3f}, theta = {theta:.3f}, nu = {nu:.4f}, rho = {rho}".format(**t))

# %% [markdown]
# ## A game written in Python
# The same formulas as a game file, validated the same way; any mistake
# raises `ValueError` with the game file's message.

# %%
game = nashtrack.Game(
    name="two firms",
    players=2,
    dim=1,
    params={"a": 10.0, "b": 1.0},
    costs=[
        "-(a + 2*sin(t/5) - b*(x0 + x1))*x0 + 0.5*x0^2",
        "-(a + 2*cos(t/5) - b*(x0 + x1))*x1 + 0.5*x1^2",
    ],
)
duopoly = nashtrack.sim(game=game, eps=0.05, tau=5, ticks=400)
print(duopoly)
try:
    nashtrack.Game(players=2, dim=1, costs=["x0^2 + z", "x1^2"])
except ValueError as e:
    print("refused:", e)

# %% [markdown]
# ## A trials grid
# Two predictors times two step sizes times three seeds, on every core;
# `resume=True` skips the rows already in the CSV.

# %%
grid = os.path.join(out_dir, "grid.toml")
with open(grid, "w") as f:
    f.write('scenario = "quadratic"\nticks = 300\neps = [0.01, 0.05]\npredictor = ["dpca", "none"]\nq = 20\nseeds = [1, 2, 3]\n')
df = nashtrack.trials(config=grid, out=os.path.join(out_dir, "trials.csv"))
table = df.groupby(["predictor", "eps"])["tail_mean_tracking"].agg(["mean", "std", "count"])
print(table.to_string())

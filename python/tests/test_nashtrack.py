"""The Python package against the `nashtrack` binary: same settings, same
bits, same messages."""

import csv
import inspect
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import nashtrack
from conftest import ROOT, free_base_port

NONLINEAR = "examples/games/nonlinear.toml"
SETTINGS = {"game": NONLINEAR, "eps": 0.1, "tau": 5, "q": 2, "ticks": 300}
CONSTRAINED = {"game": "examples/games/constrained.toml", "eps": 0.1, "alpha": 0.3, "tau": 5, "q": 1, "ticks": 200}


def flags(settings):
    return ["--{}={}".format(k, v) for k, v in settings.items()]


def read_trace(path):
    """The trace CSV's columns; `float()` reads Rust's shortest round-trip
    output back to the same bits."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return (
        np.array([int(r["k"]) for r in rows], dtype=np.int64),
        np.array([float(r["t"]) for r in rows]),
        np.array([float(r["tracking_error"]) for r in rows]),
        np.array([float(r["consensus_error"]) for r in rows]),
    )


def read_columns(path):
    """Every column of a trace CSV, by name, as float arrays."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {c: np.array([float(r[c]) for r in rows]) for c in rows[0]}


def same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and bool(np.all(a.view(np.uint64) == b.view(np.uint64)))


def cli(binary, *args, check=True):
    r = subprocess.run([str(binary), *args], cwd=ROOT, capture_output=True, text=True, timeout=300)
    if check and r.returncode != 0:
        raise AssertionError("nashtrack {} failed: {}".format(" ".join(args), r.stderr))
    return r


def cli_error(binary, *args):
    """The binary's error message for these arguments (without `error: `)."""
    r = cli(binary, *args, check=False)
    assert r.returncode != 0, r.stdout
    line = [l for l in r.stderr.splitlines() if l.startswith("error: ")]
    assert line, r.stderr
    return r.stderr[r.stderr.index("error: ") + len("error: "):].rstrip("\n")


@pytest.mark.parametrize(
    "settings",
    [
        SETTINGS,
        {"ticks": 200},
        {"scenario": "quadratic", "players": 6, "dim": 3, "graph": "path", "predictor": "newton:2", "tau": 2, "ticks": 150, "seed": 7},
        {"scenario": "cournot", "predictor": "damped:0.5", "alpha": 0.04, "eps": 0.02, "ticks": 150},
    ],
)
def test_sim_equals_the_binary_bit_for_bit(binary, in_root, tmp_path, settings):
    trace, summary = tmp_path / "trace.csv", tmp_path / "summary.json"
    cli(binary, "sim", *flags(settings), "--out={}".format(trace), "--summary-json={}".format(summary))
    run = nashtrack.sim(**settings)
    k, t, te, ce = read_trace(trace)
    assert same_bits(run.k, k)
    assert same_bits(run.t, t)
    assert same_bits(run.tracking_error, te)
    assert same_bits(run.consensus_error, ce)
    assert run.summary == json.loads(summary.read_text())
    assert len(run) == settings["ticks"] + 1
    assert run.tracking_error[-1] < run.tracking_error[0]


def test_a_report_cadence_keeps_the_every_tick_rows_at_its_ticks(binary, in_root, tmp_path):
    trace, summary = tmp_path / "trace.csv", tmp_path / "summary.json"
    cli(binary, "sim", "--ticks=200", "--report-every=7", "--out={}".format(trace), "--summary-json={}".format(summary))
    run = nashtrack.sim(ticks=200, report_every=7)
    k, t, te, ce = read_trace(trace)
    assert same_bits(run.k, k)
    assert same_bits(run.tracking_error, te)
    assert same_bits(run.consensus_error, ce)
    assert run.summary == json.loads(summary.read_text())
    want = [i for i in range(201) if i % 7 == 0 or i == 200]
    assert list(run.k) == want
    every = nashtrack.sim(ticks=200)
    assert same_bits(run.tracking_error, every.tracking_error[want])


def test_a_run_file_and_keywords_over_it_as_on_the_command_line(binary, in_root, tmp_path):
    config = tmp_path / "run.toml"
    config.write_text('game = "{}"\neps = 0.05\ntau = 3\nticks = 120\n'.format(NONLINEAR))
    trace = tmp_path / "trace.csv"
    cli(binary, "sim", "--config={}".format(config), "--tau=4", "--out={}".format(trace))
    run = nashtrack.sim(config=config, tau=4)
    assert same_bits(run.tracking_error, read_trace(trace)[2])
    assert not same_bits(run.tracking_error, nashtrack.sim(config=str(config)).tracking_error)


@pytest.mark.parametrize(
    "settings",
    [
        {"alpha": 0},
        {"eps": -1.0},
        {"scenario": "quadratic", "players": 1},
        {"scenario": "robots", "dim": 3},
        {"predictor": "dpca:1"},
        {"scenario": "chess"},
        {"players": 3, "graph": "edges:0-1"},
        {"game": "no-such-game.toml"},
        {"game": NONLINEAR, "players": 4},
    ],
)
def test_bad_settings_raise_value_error_with_the_command_lines_message(binary, in_root, settings):
    message = cli_error(binary, "sim", *flags(settings), "--out=/dev/null")
    with pytest.raises(ValueError) as e:
        nashtrack.sim(**settings)
    assert str(e.value) == message
    with pytest.raises(ValueError) as e:
        nashtrack.theory(**settings)
    assert str(e.value) == message


def test_unknown_keys_and_wrong_types_are_refused(binary, in_root, tmp_path):
    with pytest.raises(ValueError, match="unknown field `epsilon`, expected one of `scenario`"):
        nashtrack.sim(epsilon=0.1)
    with pytest.raises(ValueError, match="invalid type"):
        nashtrack.sim(eps="large")
    with pytest.raises(ValueError, match="cannot read run file"):
        nashtrack.sim(config=tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("epsilon = 1\n")
    message = cli_error(binary, "sim", "--config={}".format(bad), "--out=/dev/null")
    assert "unknown field `epsilon`" in message
    with pytest.raises(ValueError) as e:
        nashtrack.sim(config=bad)
    assert str(e.value).rstrip("\n") == message


def test_a_failing_run_raises_run_error_with_the_command_lines_message(binary, in_root):
    settings = {"scenario": "quadratic", "eps": 1000.0, "ticks": 400}
    message = cli_error(binary, "sim", *flags(settings), "--out=/dev/null")
    assert "diverged" in message
    with pytest.raises(nashtrack.RunError) as e:
        nashtrack.sim(**settings)
    assert str(e.value) == message
    assert isinstance(e.value, RuntimeError)
    # A traceback names it as docs/python.md shows it: nashtrack.RunError.
    assert (type(e.value).__module__, type(e.value).__name__) == ("nashtrack", "RunError")


def test_to_pandas_and_a_clear_import_error_without_pandas(in_root, monkeypatch):
    run = nashtrack.sim(ticks=20)
    df = run.to_pandas()
    assert list(df.columns) == ["k", "t", "tracking_error", "consensus_error"]
    assert same_bits(df["tracking_error"].to_numpy(), run.tracking_error)
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"Run.to_pandas\(\) needs pandas.*pip install pandas"):
        run.to_pandas()


def test_theory_is_the_commands_report(binary, in_root):
    t = nashtrack.theory(**SETTINGS)
    out = cli(binary, "theory", *flags(SETTINGS)).stdout
    assert out == t["game"] + "\n" + t["text"]
    assert t["eps"] == 0.1 and t["tau"] == 5 and t["players"] == 3
    assert t["mu"] > 0 and not t["constants_exact"]
    assert set(t["bound"] or {}) <= {"gamma", "c1_const", "c2_const"}


def test_predictors_are_the_commands_list(binary):
    out = cli(binary, "predictors").stdout.splitlines()
    listed = nashtrack.predictors()
    assert [n for n, _ in listed] == [l.split()[0] for l in out]
    assert ["{:<12} {}".format(n, w) for n, w in listed] == out
    for name, _ in listed:
        nashtrack.sim(predictor=name, ticks=3)


def nonlinear_game(**kw):
    return nashtrack.Game(
        name="nonlinear ring",
        players=3,
        dim=1,
        params={"w": 0.3},
        init={"low": -1.0, "high": 1.0},
        costs=[
            "0.5*(x0 - 2*sin(w*t))^2 + 0.2*x0*x1 + 0.3*log(1 + exp(x0))",
            "0.5*(x1 - 2*sin(w*t + 2))^2 + 0.2*x1*x2 + 0.3*log(1 + exp(x1))",
            "0.5*(x2 - 2*sin(w*t + 4))^2 + 0.2*x2*x0 + 0.3*log(1 + exp(x2))",
        ],
        **kw
    )


def test_a_python_game_runs_as_its_game_file(in_root):
    g = nonlinear_game()
    assert (g.players, g.dim) == (3, 1)
    settings = dict(SETTINGS)
    from_file = nashtrack.sim(**settings)
    settings["game"] = g
    from_python = nashtrack.sim(**settings)
    assert same_bits(from_python.tracking_error, from_file.tracking_error)
    assert same_bits(from_python.consensus_error, from_file.consensus_error)
    assert nashtrack.theory(**settings)["mu"] == nashtrack.theory(**SETTINGS)["mu"]
    assert same_bits(nashtrack.sim(game=nashtrack.Game.from_file(NONLINEAR), ticks=30).tracking_error,
                     nashtrack.sim(game=NONLINEAR, ticks=30).tracking_error)
    with pytest.raises(ValueError, match="defines players = 3, but players = 4 was given"):
        nashtrack.sim(game=g, players=4)


@pytest.mark.parametrize(
    "costs, why",
    [
        (["x3", "x1^2"], "player 0: J: column 1: `x3` is not a strategy: players are 0..2"),
        (["x0^2 + z", "x1^2"], "player 0: J: column 8: unknown variable `z`"),
        (["x0^2"], "player 1 has no [[cost]] entry"),
        (["foo(x0)", "x1^2"], "unknown function `foo`"),
    ],
)
def test_a_python_game_is_validated_as_a_game_file(binary, in_root, tmp_path, costs, why):
    with pytest.raises(ValueError) as e:
        nashtrack.Game(players=2, dim=1, costs=costs)
    assert why in str(e.value)
    # The same table written as a file: the binary's message, word for word.
    path = tmp_path / "g.toml"
    toml = "players = 2\ndim = 1\n" + "".join(
        '[[cost]]\nplayer = {}\nJ = "{}"\n'.format(i, j) for i, j in enumerate(costs)
    )
    path.write_text(toml)
    message = cli_error(binary, "sim", "--game={}".format(path), "--out=/dev/null")
    with pytest.raises(ValueError) as e:
        nashtrack.Game.from_file(path)
    assert "invalid `game`: " + str(e.value) == message
    with pytest.raises(ValueError) as e:
        nashtrack.Game(players=2, dim=1, costs=["x0^2", "x1^2"], check={"horizon": 1.0, "oops": 1})
    assert "unknown field `oops`" in str(e.value)


def test_trials_equal_the_commands_rows_and_resume(binary, in_root, tmp_path):
    grid = tmp_path / "grid.toml"
    grid.write_text('scenario = "quadratic"\nticks = 60\neps = [0.01, 0.05]\npredictor = ["dpca", "none"]\nseeds = [1, 2]\n')
    ours, theirs = tmp_path / "ours.csv", tmp_path / "theirs.csv"
    df = nashtrack.trials(config=grid, out=ours, threads=2)
    cli(binary, "trials", "--config={}".format(grid), "--out={}".format(theirs))
    import pandas as pd

    expected = pd.read_csv(theirs, keep_default_na=False, na_values=[""])
    assert len(df) == 8 and list(df.columns) == list(expected.columns)
    key = [c for c in expected.columns if c != "wall_s"]
    setting = key[: key.index("exchanges_per_tick")]
    a = df[key].sort_values(setting).reset_index(drop=True)
    b = expected[key].sort_values(setting).reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert (df["status"] == "ok").all()
    # Resumed: nothing is run again, nothing is lost.
    before = ours.read_text()
    again = nashtrack.trials(config=grid, out=ours)
    assert ours.read_text() == before and len(again) == 8
    afresh = nashtrack.trials(config=grid, out=ours, resume=False)
    assert len(afresh) == 8
    bad = tmp_path / "bad.toml"
    bad.write_text("eps = [0.01, -1.0]\n")
    with pytest.raises(ValueError, match=r"invalid grid file: point 1 .*invalid `eps`"):
        nashtrack.trials(config=bad, out=tmp_path / "x.csv")


def test_every_public_function_has_a_docstring():
    for name in nashtrack.__all__:
        obj = getattr(nashtrack, name)
        assert inspect.getdoc(obj), name
        if inspect.isclass(obj):
            for m, f in inspect.getmembers(obj, inspect.isfunction):
                if not m.startswith("_"):
                    assert inspect.getdoc(f), "{}.{}".format(name, m)
    assert inspect.getdoc(nashtrack)


# The start of a child's code whose line 13 is one call that releases the
# GIL: it prints "inside the call" once the main thread's outermost frame
# has been seen on that line three times 50 ms apart, i.e. inside the call (evaluating the
# arguments takes microseconds), so that a signal sent then is received
# while the call runs, however slow the machine is to get there.
INSIDE_THE_CALL = (
    "import signal, sys, threading, time, nashtrack\n"
    "signal.signal(signal.SIGINT, signal.default_int_handler)  # even if the shell ignores it\n"
    "main = threading.main_thread().ident\n"
    "def inside():\n"
    "    seen = 0\n"
    "    while seen < 3:\n"
    "        f = sys._current_frames().get(main)\n"
    "        while f is not None and f.f_back is not None: f = f.f_back\n"
    "        seen = seen + 1 if f is not None and f.f_lineno == 13 else 0\n"
    "        time.sleep(0.05)\n"
    "    print('inside the call', flush=True)\n"
    "threading.Thread(target=inside, daemon=True).start()\n"
)
assert INSIDE_THE_CALL.count("\n") == 12


def test_a_long_sim_stops_on_ctrl_c(in_root):
    """SIGINT reaches Python's handler while the simulator runs without the GIL."""
    code = INSIDE_THE_CALL + "nashtrack.sim(scenario='quadratic', players=20, dim=4, ticks=10**8)\n"
    p = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "inside the call"
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert time.monotonic() - sent < 5.0
    assert p.returncode != 0 and "KeyboardInterrupt" in err, err


# --- a mixed run over Zenoh: Rust coordinator and players, one Python player ---


def gradient_1(t, x):
    """grad_1 J_1 of examples/games/nonlinear.toml, in numpy."""
    w = 0.3
    x1, x2 = x[1], x[2]
    return [(x1 - 2 * math.sin(w * t + 2)) + 0.2 * x2 + 0.3 * math.exp(x1) / (1 + math.exp(x1))]


def start_mixed_run(binary, tmp_path, settings, python_id=1, players=3):
    """The coordinator and every player but `python_id` as `nashtrack`
    processes, as tests/tests.rs starts them in peer mode: the coordinator
    listens on base + 1, player i on base + 2 + i and connects to the
    coordinator and to the players below it. Returns the processes and
    the Python player's network keywords."""
    base = free_base_port(players + 2)
    run_id = base
    ep = lambda i: "tcp/127.0.0.1:{}".format(base + i)
    run = flags(settings) + ["--run-id={}".format(run_id), "--startup-timeout=30"]
    procs = []
    for i in range(players):
        if i == python_id:
            continue
        args = [str(binary), "player", "--id={}".format(i), *run, "--listen={}".format(ep(2 + i)), "--connect={}".format(ep(1))]
        args += ["--connect={}".format(ep(2 + j)) for j in range(i)]
        procs.append(subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
    trace = tmp_path / "net.csv"
    coord = subprocess.Popen(
        [str(binary), "coordinator", *run, "--out={}".format(trace), "--listen={}".format(ep(1))],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    net = {
        "listen": ep(2 + python_id),
        "connect": [ep(1)] + [ep(2 + j) for j in range(python_id)],
        "run_id": run_id,
        "startup_timeout": 30.0,
    }
    return coord, procs, trace, net


def finish(coord, procs):
    out, err = coord.communicate(timeout=120)
    errs = []
    for p in procs:
        try:
            errs.append(p.communicate(timeout=60)[1])
        except subprocess.TimeoutExpired:
            p.kill()
            errs.append(p.communicate()[1])
    return coord.returncode, out, err, [p.returncode for p in procs], errs


def constrained_gradient_1(t, x):
    """grad_1 J_1 of examples/games/constrained.toml (player 1 shares the
    budget: the multipliers are the Rust player's business)."""
    w = 0.1
    p = np.array([3 + 2 * math.cos(0.1 * t + 1), 3 + 2 * math.sin(0.1 * t + 1)])
    return (x[2:4] - p) + w * (x[0:2] + x[4:6] + x[6:8])


@pytest.mark.parametrize(
    "settings, gradient",
    [(dict(SETTINGS, ticks=120), gradient_1), (dict(CONSTRAINED, ticks=120), constrained_gradient_1)],
    ids=["nonlinear", "constrained"],
)
def test_a_python_gradient_player_joins_a_rust_run_and_tracks_as_the_simulator(binary, in_root, tmp_path, settings, gradient):
    players = 4 if "constrained" in settings["game"] else 3
    coord, procs, trace, net = start_mixed_run(binary, tmp_path, settings, players=players)
    try:
        outcome = nashtrack.run_player(id=1, gradient=gradient, **settings, **net)
    finally:
        code, out, err, codes, errs = finish(coord, procs)
    assert code == 0, err
    assert codes == [0] * (players - 1), errs
    assert outcome["last_tick"] == 120
    # The drops by reason, as --summary-json's dropped_players: a dict.
    drops = outcome["drops"]
    assert isinstance(drops, dict), drops
    assert all(isinstance(r, str) and isinstance(n, int) and n >= 0 for r, n in drops.items()), drops
    k, t, te, ce = read_trace(trace)
    run = nashtrack.sim(**settings)
    assert same_bits(k, run.k) and same_bits(t, run.t)
    assert np.max(np.abs(te - run.tracking_error)) <= 1e-9
    assert np.max(np.abs(ce - run.consensus_error)) <= 1e-9
    # Not trivially equal: the errors move over the run.
    assert te[0] > 10 * te[-1]


def test_an_exception_in_the_gradient_ends_the_run_naming_the_player(binary, in_root, tmp_path):
    settings = dict(SETTINGS, ticks=200)

    def broken(t, x):
        if t > 2.0:
            raise ZeroDivisionError("the model broke")
        return gradient_1(t, x)

    coord, procs, trace, net = start_mixed_run(binary, tmp_path, settings)
    try:
        with pytest.raises(nashtrack.RunError) as e:
            nashtrack.run_player(id=1, gradient=broken, **settings, **net)
    finally:
        code, out, err, codes, errs = finish(coord, procs)
    message = str(e.value)
    assert message.startswith("player 1: its Python gradient failed")
    # The exception's type and message, the player and the tick and its t
    # come first, before the traceback (issue 38); the first call past
    # t = 2 is tick 21's.
    first = message.splitlines()[0]
    assert first == "player 1: its Python gradient failed at tick 21 (t = 2.1), so it left the run: ZeroDivisionError: the model broke", first
    assert "Traceback" in message and "in broken" in message and "ZeroDivisionError: the model broke" in message
    assert code != 0 and "player 1" in err, err
    # The coordinator cannot tell a gradient that failed from steps too
    # large: it names both, not the step sizes alone (issue 38).
    assert "its gradient was not finite there" in err, err


def test_a_player_of_another_game_is_refused(binary, in_root, tmp_path):
    settings = dict(SETTINGS, ticks=50)
    coord, procs, trace, net = start_mixed_run(binary, tmp_path, settings)
    try:
        with pytest.raises(nashtrack.RunError) as e:
            nashtrack.run_player(id=1, gradient=gradient_1, **dict(settings, eps=0.2), **net)
    finally:
        for p in [coord, *procs]:
            p.terminate()
        finish(coord, procs)
    assert "eps" in str(e.value)


def test_run_player_checks_its_id_and_its_timeouts(in_root):
    with pytest.raises(ValueError, match=r"invalid `id`: must be in 0..3, got 3"):
        nashtrack.run_player(id=3, gradient=gradient_1, game=NONLINEAR)
    with pytest.raises(ValueError, match="invalid `startup_timeout`"):
        nashtrack.run_player(id=0, gradient=gradient_1, game=NONLINEAR, startup_timeout=-1)


def test_the_tour_example_runs_as_written(in_root, tmp_path):
    """python/examples/tour.py, as docs/python.md says to run it."""
    pytest.importorskip("matplotlib")
    env = dict(os.environ, TOUR_OUT=str(tmp_path), MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, "python/examples/tour.py"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "errors.png").stat().st_size > 1000
    assert "refused: <Game unnamed>: player 0: J: column 8: unknown variable `z`" in r.stdout
    assert "tail_mean_tracking" not in r.stderr


def test_a_waiting_python_player_stops_on_ctrl_c(in_root):
    """SIGINT while the player waits for a run that never starts."""
    base = free_base_port(2)
    code = INSIDE_THE_CALL + (
        "nashtrack.run_player(id=0, gradient=lambda t, x: [0.0], game={!r}, listen='tcp/127.0.0.1:{}', "
        "connect=['tcp/127.0.0.1:{}'], startup_timeout=60)\n"
    ).format(NONLINEAR, base + 1, base + 2)
    p = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "inside the call"
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert time.monotonic() - sent < 5.0
    assert p.returncode != 0 and "KeyboardInterrupt" in err, err


def test_strategies_and_the_equilibrium_per_tick_as_trace_strategies(binary, in_root, tmp_path):
    plain = nashtrack.sim(**SETTINGS)
    run = nashtrack.sim(trace_strategies=True, **SETTINGS)
    assert plain.strategies is None and plain.equilibrium is None and plain.violation is None
    assert same_bits(run.tracking_error, plain.tracking_error)
    assert run.strategies.shape == run.equilibrium.shape == (301, 3, 1)
    trace = tmp_path / "trace.csv"
    cli(binary, "sim", *flags(SETTINGS), "--trace-strategies", "--out={}".format(trace))
    columns = read_columns(trace)
    df = run.to_pandas()
    assert list(df.columns) == list(columns)
    for name, values in columns.items():
        assert same_bits(df[name].to_numpy(dtype=np.float64), values), name
    # x*(t_k) is the game's equilibrium: every player's gradient vanishes there.
    w = 0.3
    for t, x in zip(run.t, run.equilibrium[:, :, 0]):
        for i in range(3):
            j = (i + 1) % 3
            g = (x[i] - 2 * math.sin(w * t + 2 * i)) + 0.2 * x[j] + 0.3 / (1 + math.exp(-x[i]))
            assert abs(g) < 1e-9, (t, i, g)
    # The own blocks are some of the entries the tracking error sums over.
    gap = np.sqrt(((run.strategies - run.equilibrium) ** 2).sum(axis=(1, 2)))
    assert np.all(gap <= run.tracking_error * (1 + 1e-12))
    assert gap[-1] < 0.1 * gap[0]


def test_a_constrained_game_and_its_violation_column(binary, in_root, tmp_path):
    trace, summary = tmp_path / "trace.csv", tmp_path / "summary.json"
    cli(binary, "sim", *flags(CONSTRAINED), "--trace-strategies", "--out={}".format(trace), "--summary-json={}".format(summary))
    run = nashtrack.sim(trace_strategies=True, **CONSTRAINED)
    columns = read_columns(trace)
    assert "violation" in columns
    df = run.to_pandas()
    assert list(df.columns) == list(columns)
    for name, values in columns.items():
        assert same_bits(df[name].to_numpy(dtype=np.float64), values), name
    assert same_bits(run.violation, columns["violation"])
    assert run.summary == json.loads(summary.read_text())

EV = {"game": "examples/games/ev-charging.toml", "eps": 1, "alpha": 0.3, "q": 5, "tau": 3, "sigma": 0.45, "zeta": 0.2, "ticks": 120}


def test_an_aggregative_game_runs_from_python_as_the_binary(binary, in_root, tmp_path):
    # The EV example reads its fleet from a CSV beside the game file and
    # its base load as an input (here its default profile).
    trace, summary = tmp_path / "trace.csv", tmp_path / "summary.json"
    cli(binary, "sim", *flags(EV), "--out={}".format(trace), "--summary-json={}".format(summary))
    run = nashtrack.sim(**EV)
    columns = read_columns(trace)
    assert list(columns) == ["k", "t", "tracking_error", "consensus_error", "violation", "input_base"]
    df = run.to_pandas()
    for name, values in columns.items():
        assert same_bits(df[name].to_numpy(dtype=np.float64), values), name
    assert run.summary == json.loads(summary.read_text())
    assert run.tracking_error[-1] < 0.2 * run.tracking_error[0]


def test_a_blown_up_run_warns_as_the_binary_and_its_summary_is_the_binarys(binary, in_root, tmp_path):
    """The binary's summary warns of a thousand-fold growth of the error;
    `sim` raises the same text as a `RuntimeWarning`, and its summary is
    the binary's `--summary-json` (the same keys, from the same type)."""
    summary = tmp_path / "summary.json"
    out = cli(binary, "sim", "--alpha=1", "--ticks=40", "--summary-json={}".format(summary)).stdout
    warned = [l for l in out.splitlines() if l.startswith("warning ")]
    assert len(warned) == 1, out
    with pytest.warns(RuntimeWarning) as caught:
        run = nashtrack.sim(alpha=1, ticks=40)
    assert [str(w.message) for w in caught] == [warned[0][len("warning"):].strip()]
    assert run.blew_up == str(caught[0].message)
    assert run.summary == json.loads(summary.read_text())
    # One that tracks says nothing.
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert nashtrack.sim(ticks=40).blew_up is None


def test_to_pandas_has_the_traces_input_columns(binary, in_root, tmp_path):
    """A game with inputs: the frame's columns are the trace CSV's header,
    `input_<name>` included, with the trace's values bit for bit."""
    settings = {"game": "examples/games/robots-targets.toml", "ticks": 30}
    trace = tmp_path / "trace.csv"
    cli(binary, "sim", *flags(settings), "--trace-strategies", "--out={}".format(trace))
    run = nashtrack.sim(trace_strategies=True, **settings)
    df = run.to_pandas()
    with open(trace) as f:
        header = f.readline().strip().split(",")
        rows = [[float(v) for v in line.strip().split(",")] for line in f]
    assert list(df.columns) == header == run.columns
    assert run.input_names == ["bx", "by"] and run.inputs.shape == (31, 2)
    for j, name in enumerate(header):
        assert same_bits(df[name].to_numpy(dtype=np.float64), np.array([r[j] for r in rows])), name


def test_a_python_gradient_cannot_play_an_aggregative_game(in_root):
    """An aggregative game's players read its model, never a cost: a
    Python gradient would be ignored, so `run_player` refuses it by name
    before it opens anything."""
    with pytest.raises(ValueError, match=r"an aggregative game's players read its model, not a cost"):
        nashtrack.run_player(id=0, gradient=lambda t, x: [0.0], **EV)

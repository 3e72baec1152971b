"""nashtrack from Python: distributed tracking of time-varying Nash equilibria.

A thin driver of nashtrack's Rust core (the same code as the ``nashtrack``
binary), built with PyO3 and maturin:

- :func:`sim` runs the deterministic simulator and returns a :class:`Run`
  (numpy arrays, the ``--summary-json`` dict, ``to_pandas()``);
- :func:`theory` evaluates Lemma 3 and Theorem 1; :func:`predictors` lists
  the prediction rules; :func:`trials` runs a grid file;
- :class:`Game` is a game of cost formulas written in Python, validated as a
  game file is, and passed as ``game=``;
- :func:`run_player` runs one networked player whose own gradient is a
  Python function, alongside Rust players and a Rust coordinator.

Settings are keyword arguments named as the run file's keys (``scenario``,
``game``, ``graph``, ``players``, ``dim``, ``predictor``, ``q``, ``alpha``,
``eps``, ``h``, ``tau``, ``ticks``, ``seed`` and every other key a run file
accepts), laid over ``config="run.toml"`` if given, over the paper's
settings. They are checked by the same code as the command line: a bad one
raises ``ValueError`` with the command line's message. A run that starts
and fails raises :class:`RunError`. Long calls release the GIL and stop on
Ctrl-C (``KeyboardInterrupt``).
"""

from __future__ import annotations

import os
import sys
import warnings
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._native import RunError

__all__ = [
    "Game",
    "Run",
    "RunError",
    "predictors",
    "run_player",
    "sim",
    "theory",
    "trials",
]

__version__ = "0.1.0"


class Game:
    """A game of cost formulas, defined in Python: a game file without the file.

    ``Game(players=3, dim=1, costs=["0.5*(x0 - sin(t))^2 + 0.2*x0*x1", ...],
    params={"w": 0.3}, init={"low": -1.0, "high": 1.0}, name="my game")``

    ``costs[i]`` is player ``i``'s cost ``J_i^t`` as a formula of ``t``, the
    strategies (``x<i>`` when ``dim = 1``, ``x<i>_<c>`` otherwise) and the
    params; ``init`` and any other table of a game file (``check=...``) are
    given as dicts (docs/games.md). The game is validated at once, exactly
    as a game file is (the same parser and messages, ``ValueError``); pass
    it as ``game=`` to :func:`sim`, :func:`theory` or :func:`run_player`.

    Attributes: ``players``, ``dim``, ``name``, ``text`` (the equivalent
    game file, TOML), ``description`` (as the run's summary names it).
    """

    def __init__(
        self,
        players: int,
        dim: int,
        costs: Sequence[str],
        params: Optional[Dict[str, float]] = None,
        init: Optional[Dict[str, Any]] = None,
        name: Optional[str] = None,
        **tables: Any,
    ) -> None:
        if isinstance(costs, str):
            raise TypeError("costs must be a list of formulas, one per player")
        table: Dict[str, Any] = {}
        if name is not None:
            table["name"] = name
        table["players"] = players
        table["dim"] = dim
        if params:
            table["params"] = dict(params)
        if init:
            table["init"] = dict(init)
        table.update(tables)
        table["cost"] = [{"player": i, "J": j} for i, j in enumerate(costs)]
        self.text: str = _native.game_toml(table)
        #: How error messages and the trials CSV name this game.
        self.label: str = "<Game {}>".format(name if name is not None else "unnamed")
        self.players, self.dim, self.description = _native.validate_game(self.label, self.text)
        self.name = name

    @classmethod
    def from_file(cls, path: Union[str, "os.PathLike[str]"]) -> "Game":
        """A game read from a game file (TOML), validated; the same as ``game=path``."""
        g = cls.__new__(cls)
        with open(path, encoding="utf-8") as f:
            g.text = f.read()
        g.label = os.fspath(path)
        g.players, g.dim, g.description = _native.validate_game(g.label, g.text)
        g.name = None
        return g

    def __repr__(self) -> str:
        return "Game({!r}, players={}, dim={})".format(self.description, self.players, self.dim)


class Run:
    """The outcome of :func:`sim`: one entry per tick, tick 0 included.

    - ``k`` (int64), ``t``, ``tracking_error``, ``consensus_error``
      (float64): numpy arrays, the columns of ``nashtrack sim``'s trace,
      bit for bit;
    - ``summary``: the ``--summary-json`` content, as a dict;
    - ``description``: the game, as the summary's first line names it;
    - ``settings``: the keyword arguments the run was made with;
    - ``violation``: a constrained game's largest constraint violation
      per tick (the trace's ``violation`` column); ``None`` otherwise;
    - ``strategies``, ``equilibrium``: with ``sim(trace_strategies=True)``,
      each player's own strategy and ``x*(t_k)`` per tick, shape ``(rows,
      N, d)`` (the trace's ``x_<i>_<c>`` and ``xstar_<i>_<c>`` columns);
      ``None`` otherwise;
    - ``inputs``: a game with inputs' values per tick, shape ``(rows,
      len(input_names))`` (the trace's ``input_<name>`` columns); ``None``
      otherwise;
    - ``columns``: the trace CSV's column names, in order, as the binary
      writes them (``to_pandas()`` has the same);
    - ``blew_up``: the binary's blow-up warning when the tracking error grew
      a thousand-fold (also raised as a ``RuntimeWarning``), else ``None``.
    """

    def __init__(self, k, t, tracking_error, consensus_error, summary, description, settings):
        self.k: np.ndarray = k
        self.t: np.ndarray = t
        self.tracking_error: np.ndarray = tracking_error
        self.consensus_error: np.ndarray = consensus_error
        self.summary: Dict[str, Any] = summary
        self.description: str = description
        self.settings: Dict[str, Any] = settings
        self.violation: Optional[np.ndarray] = None
        self.strategies: Optional[np.ndarray] = None
        self.equilibrium: Optional[np.ndarray] = None
        self.inputs: Optional[np.ndarray] = None
        self.input_names: List[str] = []
        self.columns: List[str] = ["k", "t", "tracking_error", "consensus_error"]
        self.blew_up: Optional[str] = None

    def __len__(self) -> int:
        return len(self.k)

    def __repr__(self) -> str:
        final = self.tracking_error[-1] if len(self.k) else float("nan")
        return "Run({!r}, {} rows, final tracking error {:.6e})".format(
            self.description, len(self.k), final
        )

    def to_pandas(self):
        """The trace as a ``pandas.DataFrame`` with the trace CSV's columns
        (``Run.columns``, named as the binary names them): ``k, t,
        tracking_error, consensus_error``, then ``violation`` for a
        constrained game, the ``xstar_<i>_<c>``, ``x_<i>_<c>`` columns of a
        run with ``trace_strategies`` and the ``input_<name>`` columns of a
        game with inputs. Needs pandas."""
        pd = _pandas("Run.to_pandas()")
        values = [self.k, self.t, self.tracking_error, self.consensus_error]
        if self.violation is not None:
            values.append(self.violation)
        for a in (self.equilibrium, self.strategies):
            if a is not None:
                values.extend(a[:, i, c] for i in range(a.shape[1]) for c in range(a.shape[2]))
        if self.inputs is not None:
            values.extend(self.inputs[:, j] for j in range(self.inputs.shape[1]))
        if len(values) != len(self.columns):
            raise RuntimeError(
                "the run has {} columns of values for the trace's {} columns".format(
                    len(values), len(self.columns)
                )
            )
        return pd.DataFrame(dict(zip(self.columns, values)), columns=self.columns)


def _pandas(what: str):
    try:
        import pandas
    except ImportError as e:
        raise ImportError(
            "{} needs pandas, which is not installed: pip install pandas".format(what)
        ) from e
    return pandas


def _split(config, settings: Dict[str, Any]):
    """(config path, run-file fields, game text) for the native calls."""
    fields = dict(settings)
    game = fields.get("game")
    text = None
    if isinstance(game, Game):
        fields["game"] = game.label
        text = (game.label, game.text)
    elif game is not None and not isinstance(game, str):
        fields["game"] = os.fspath(game)
    if config is not None:
        config = os.fspath(config)
    return config, fields, text


def sim(
    config: Optional[Union[str, "os.PathLike[str]"]] = None,
    trace_strategies: bool = False,
    **settings: Any,
) -> Run:
    """Runs the deterministic simulator, as ``nashtrack sim``; returns a :class:`Run`.

    ``config`` is a TOML run file; ``settings`` are run-file keys
    (``game="examples/games/nonlinear.toml"`` or ``game=Game(...)``,
    ``eps=0.1``, ``tau=5``, ...), which override it. The arrays equal the
    binary's trace with the same settings, bit for bit. With
    ``trace_strategies=True`` (as ``--trace-strategies``) the run also
    keeps, per tick, the reference equilibrium ``x*(t_k)``
    (``Run.equilibrium``) and each player's own strategy as it reported it
    (``Run.strategies``), both of shape ``(rows, N, d)``. There is a row
    per tick, ``ticks + 1`` in all, or with ``report_every=M`` one every
    ``M`` ticks and at the last (``Run.k`` says which).

    Raises ``ValueError`` for bad settings (the command line's message) and
    :class:`RunError` when the run fails (e.g. diverges). Releases the GIL;
    Ctrl-C stops it with ``KeyboardInterrupt``.
    """
    c, fields, text = _split(config, settings)
    r = _native.sim(c, fields, text, trace_strategies)
    run = Run(
        np.frombuffer(r["k"], dtype=np.int64),
        np.frombuffer(r["t"], dtype=np.float64),
        np.frombuffer(r["tracking_error"], dtype=np.float64),
        np.frombuffer(r["consensus_error"], dtype=np.float64),
        r["summary"],
        r["description"],
        dict(settings, **({"config": config} if config is not None else {})),
    )
    if r["violation"] is not None:
        run.violation = np.frombuffer(r["violation"], dtype=np.float64)
    if trace_strategies:
        shape = (len(run.k), r["players"], r["dim"])
        run.equilibrium = np.frombuffer(r["equilibrium"], dtype=np.float64).reshape(shape)
        run.strategies = np.frombuffer(r["strategies"], dtype=np.float64).reshape(shape)
    run.columns = list(r["columns"])
    run.input_names = list(r["input_names"])
    if run.input_names:
        shape = (len(run.k), len(run.input_names))
        run.inputs = np.frombuffer(r["inputs"], dtype=np.float64).reshape(shape)
    run.blew_up = r["blew_up"]
    if run.blew_up is not None:
        # As the binary's summary warns: the run completed, but did not track.
        warnings.warn(run.blew_up, RuntimeWarning, stacklevel=2)
    return run


def theory(config: Optional[Union[str, "os.PathLike[str]"]] = None, **settings: Any) -> Dict[str, Any]:
    """Lemma 3 and Theorem 1 for these settings, as ``nashtrack theory``, as a dict.

    Keys: ``game`` (its description), ``players``, ``constants_exact``,
    ``mu``, ``theta``, ``lambda_2``, ``lambda_n``, ``alpha_max``, ``alpha``,
    ``eps_terms``, ``eps``, ``a_matrix``, ``nu``, ``rho`` (None when ``nu``
    is not in (0, 1)), ``tau``, ``q``, ``q_threshold``, ``c1``, ``c2``,
    ``h``, ``initial_error``, ``bound`` (None, or ``gamma``, ``c1_const``,
    ``c2_const``) and ``text`` (the command's report). Settings as for
    :func:`sim`.
    """
    c, fields, text = _split(config, settings)
    return _native.theory(c, fields, text)


def predictors() -> List[Tuple[str, str]]:
    """Every prediction rule ``predictor=`` accepts: ``(name, what it does)``,
    as ``nashtrack predictors`` lists them."""
    return _native.predictors()


def _interactive() -> bool:
    if "ipykernel" in sys.modules:
        return True
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def trials(
    config: Union[str, "os.PathLike[str]"],
    out: Union[str, "os.PathLike[str]"] = "trials.csv",
    resume: bool = True,
    threads: Optional[int] = None,
    progress: Optional[bool] = None,
    executor: Optional["concurrent.futures.Executor"] = None,
):
    """Runs a grid file in the simulator, as ``nashtrack trials``; returns a ``pandas.DataFrame``.

    ``config`` is a grid file (run-file keys, any value a list; ``seeds =
    [..]``); one row per (setting, seed) is appended to the CSV ``out`` as
    each trial finishes. With ``resume=True`` rows already in ``out`` are
    kept and not run again; with ``resume=False`` ``out`` is started afresh.
    ``threads`` defaults to every core. A progress line is shown on stderr
    when interactive (a terminal or Jupyter), or as ``progress`` says.

    ``executor`` runs the trials on any ``concurrent.futures.Executor``
    instead of this process's threads: a ``ProcessPoolExecutor``, or a
    Dask cluster's ``client.get_executor()`` (docs/trials.md). One task is
    submitted per run not yet in ``out``; it carries only the run's
    settings and the text of its game file and recording (workers need
    the ``nashtrack`` package, no shared filesystem), and each row is
    appended to ``out`` here as it comes back. The rows equal a local
    run's (``wall_s`` aside). Interrupted (Ctrl-C, a task that failed),
    the rows that came back are kept in ``out``, the tasks not yet run are
    cancelled and the exception is raised; the same call resumes.

    The frame holds every row of ``out`` (the trials CSV's columns). Needs
    pandas. Ctrl-C lets the trials under way finish, keeps them in ``out``
    and raises ``KeyboardInterrupt``; run again to resume.
    """
    pd = _pandas("nashtrack.trials()")
    config, out = os.fspath(config), os.fspath(out)
    if executor is not None and threads is not None:
        raise ValueError("give threads (this process's threads) or executor, not both")
    if not resume and os.path.exists(out):
        os.remove(out)
    show = _interactive() if progress is None else progress
    bar = None
    if show:

        shown = [None]

        def bar(done: int, total: int) -> None:
            if shown[0] != (done, total):
                shown[0] = (done, total)
                sys.stderr.write("\rtrials {}/{}".format(done, total))
                sys.stderr.flush()

    try:
        if executor is None:
            _native.trials(config, out, threads, bar)
        else:
            _trials_on(executor, config, out, bar)
    finally:
        if show:
            sys.stderr.write("\n")
    return pd.read_csv(out, keep_default_na=False, na_values=[""])


def _run_task(task: str) -> str:
    """Runs one trial task on a worker: its row as a CSV line."""
    return _native.trial_task(task)


def _trials_on(executor, config: str, out: str, bar) -> None:
    """:func:`trials` on ``executor``: a task per run ``out`` lacks, each
    row appended as it comes back; on any exception the rows that came
    back are kept and the rest cancelled."""
    import concurrent.futures

    tasks, skipped = _native.trials_plan(config, out)
    total, done = len(tasks) + skipped, skipped
    if bar is not None:
        bar(done, total)
    cells = {}
    try:
        for task, row_cells in tasks:
            cells[executor.submit(_run_task, task)] = row_cells
        for f in concurrent.futures.as_completed(list(cells)):
            _native.trials_append(out, cells.pop(f), f.result())
            done += 1
            if bar is not None:
                bar(done, total)
    except BaseException:
        for f in cells:
            f.cancel()
        # What finished meanwhile is kept, for the run that resumes.
        for f, row_cells in cells.items():
            if f.done() and not f.cancelled() and f.exception() is None:
                _native.trials_append(out, row_cells, f.result())
        raise


def _gradient_wrapper(f: Callable) -> Callable:
    """``f(t, x)`` as the native player calls it: bytes in, bytes out (the
    length is checked there)."""

    def call(t: float, xb: bytes) -> bytes:
        x = np.frombuffer(xb, dtype=np.float64)
        return np.asarray(f(t, x), dtype=np.float64).reshape(-1).tobytes()

    return call


def run_player(
    id: int,
    gradient: Callable[[float, np.ndarray], Any],
    config: Optional[Union[str, "os.PathLike[str]"]] = None,
    mode: Optional[str] = None,
    connect: Union[str, Sequence[str], None] = None,
    listen: Union[str, Sequence[str], None] = None,
    run_id: int = 0,
    startup_timeout: Optional[float] = None,
    step_deadline: Optional[float] = None,
    zenoh_config: Optional[str] = None,
    **settings: Any,
) -> Dict[str, Any]:
    """Runs player ``id`` of a networked run in this process, its own gradient computed by ``gradient``.

    ``gradient(t, x)`` gets the time and the player's whole estimate (a numpy
    array of ``N * d`` floats, read-only) and returns its own block of the
    pseudo-gradient, ``grad_i J_i^t(x)`` (``d`` floats). Everything else is
    nashtrack's Rust player, as ``nashtrack player --id ID``: Zenoh, the
    start-up handshake, the settings fingerprint, the predictor, consensus
    and faults.

    The settings (``config`` and run-file keys) are the run's, as every
    process of it is given them; they must declare the game this player
    plays (``game="file.toml"`` or ``game=Game(...)``, or a scenario): the
    fingerprint covers it, so the Rust processes refuse a player of another
    game. The gradient is the caller's promise to compute that game's
    ``grad_i J_i``. Model-based predictors (``newton``, ``taylor``) read the
    gradient's time derivative and Jacobian rows by central differences of
    ``gradient``.

    Network: ``mode`` (``peer`` default, or ``client`` of a router),
    ``connect`` and ``listen`` (Zenoh endpoints such as
    ``tcp/127.0.0.1:7448``; a string or a list), ``run_id`` (as
    ``--run-id``), ``zenoh_config`` (a json5 file). ``startup_timeout``
    and ``step_deadline`` (seconds; fault tolerance, as
    ``--step-deadline``) are the run policy's where ``config`` does not
    give them, part of the settings like ``on_player_loss`` (a run-file
    key): give the other processes the same, or they refuse this player
    naming the field. Not given (``None``), they are the core's defaults,
    as in every Rust process (a start-up timeout of 60 s).

    Returns ``{"last_tick": K, "drops": {reason: count}}`` when the run
    ends: ``K`` the last tick it handled (``None`` if none), ``drops`` the
    messages it dropped by reason (``{}`` when none; the reasons of
    ``--summary-json``'s ``dropped_players``). If
    ``gradient`` raises, the player leaves the run (its NaN estimate ends
    the run at the coordinator as a divergence of this player) and
    :class:`RunError` is raised naming the player, with the Python
    traceback. Ctrl-C stops it with ``KeyboardInterrupt``.
    """
    c, fields, text = _split(config, settings)
    # Zenoh's thread layout of a player process, as the binary's, unless the
    # user set one: Zenoh reads it from the environment when its first
    # runtime starts (the Rust libraries never change the environment).
    os.environ.setdefault("ZENOH_RUNTIME", _native.ZENOH_RUNTIME)
    if isinstance(connect, str):
        connect = [connect]
    if isinstance(listen, str):
        listen = [listen]
    last, drops = _native.run_player(
        c,
        fields,
        text,
        id,
        _gradient_wrapper(gradient),
        mode,
        list(connect or []),
        list(listen or []),
        run_id,
        startup_timeout,
        step_deadline,
        zenoh_config,
    )
    return {"last_tick": last, "drops": drops}


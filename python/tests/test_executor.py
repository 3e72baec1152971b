"""`nashtrack.trials(executor=...)`: trials on any concurrent.futures
executor (a process pool, a Dask cluster) equal the local run, carry what
they need to workers that cannot read the grid's files, keep what finished
when interrupted and resume; and docs/trials.md's Dask example runs."""

import concurrent.futures
import multiprocessing
import os
import signal
import subprocess
import sys

import pytest

import nashtrack
from conftest import ROOT

# A game file by a relative path: workers started elsewhere cannot read it.
GRID = (
    'game = "examples/games/nonlinear.toml"\nticks = 40\neps = [0.05, 0.1]\n'
    'predictor = ["dpca", "none"]\nseeds = [0, 1, 2]\n'
)


def same_rows(a, b):
    """Two trials frames hold the same rows, bit for bit, wall time aside."""
    import pandas as pd

    assert list(a.columns) == list(b.columns)
    key = [c for c in a.columns if c != "wall_s"]
    setting = key[: key.index("exchanges_per_tick")]
    a = a[key].sort_values(setting).reset_index(drop=True)
    b = b[key].sort_values(setting).reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b, check_exact=True)


@pytest.fixture
def grid(in_root, tmp_path):
    p = tmp_path / "grid.toml"
    p.write_text(GRID)
    return p


@pytest.fixture
def local(grid, tmp_path):
    """The grid run here, on one thread."""
    return nashtrack.trials(config=grid, out=tmp_path / "local.csv", threads=1, progress=False)


def elsewhere(tmp_path):
    """An empty folder for workers to run in, away from the grid's files."""
    d = tmp_path / "elsewhere"
    d.mkdir(exist_ok=True)
    return str(d)


def test_trials_on_a_process_pool_equal_the_local_run(grid, local, tmp_path):
    spawn = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=spawn, initializer=os.chdir, initargs=(elsewhere(tmp_path),)) as pool:
        df = nashtrack.trials(config=grid, out=tmp_path / "pool.csv", executor=pool, progress=False)
    assert len(df) == 12 and (df["status"] == "ok").all()
    same_rows(df, local)
    with pytest.raises(ValueError, match="threads .* or executor, not both"):
        nashtrack.trials(config=grid, out=tmp_path / "x.csv", threads=2, executor=pool)


class Flaky(concurrent.futures.Executor):
    """Runs the first `good` tasks at once, then fails every other as a
    lost worker would; counts what it is given."""

    def __init__(self, good):
        self.good, self.submitted = good, 0

    def submit(self, fn, *args, **kwargs):
        self.submitted += 1
        f = concurrent.futures.Future()
        if self.submitted <= self.good:
            f.set_result(fn(*args, **kwargs))
        else:
            f.set_exception(ConnectionError("worker lost"))
        return f


def test_an_interrupted_executor_run_keeps_what_finished_and_resumes(grid, local, tmp_path):
    out = tmp_path / "flaky.csv"
    with pytest.raises(ConnectionError, match="worker lost"):
        nashtrack.trials(config=grid, out=out, executor=Flaky(good=5), progress=False)
    rows = out.read_text().splitlines()
    assert len(rows) == 1 + 5, rows
    again = Flaky(good=100)
    df = nashtrack.trials(config=grid, out=out, executor=again, progress=False)
    assert again.submitted == 12 - 5
    same_rows(df, local)
    # Complete: nothing is submitted, nothing rewritten.
    before, done = out.read_text(), Flaky(good=0)
    nashtrack.trials(config=grid, out=out, executor=done, progress=False)
    assert done.submitted == 0 and out.read_text() == before


def dask_distributed():
    """`distributed`, which CI installs (NASHTRACK_REQUIRE_DASK=1 there:
    missing, the test fails instead of skipping)."""
    if os.environ.get("NASHTRACK_REQUIRE_DASK") == "1":
        import distributed

        return distributed
    return pytest.importorskip("distributed")


def test_trials_on_a_dask_cluster_equal_the_local_run(grid, local, tmp_path):
    distributed = dask_distributed()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            # The workers run away from the grid's files: the tasks carry them.
            client.run(os.chdir, elsewhere(tmp_path))
            df = nashtrack.trials(config=grid, out=tmp_path / "dask.csv", executor=client.get_executor(), progress=False)
    assert len(df) == 12
    same_rows(df, local)


def block(page, name):
    """The fenced block after `<!-- file: NAME -->` in `page`."""
    marker = "<!-- file: {} -->".format(name)
    rest = page[page.index(marker) + len(marker):]
    body = rest[rest.index("```"):]
    body = body[body.index("\n") + 1:]
    return body[: body.index("\n```") + 1]


def test_the_docs_dask_example_runs_as_written(tmp_path):
    dask_distributed()
    page = (ROOT / "docs" / "trials.md").read_text()
    for name in ["grid.toml", "sweep_dask.py"]:
        (tmp_path / name).write_text(block(page, name))
    r = subprocess.run([sys.executable, "sweep_dask.py"], cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    assert "tail_mean_tracking" in r.stdout, r.stdout
    import pandas as pd

    df = pd.read_csv(tmp_path / "all.csv", keep_default_na=False, na_values=[""])
    assert len(df) == 64
    here = nashtrack.trials(config=tmp_path / "grid.toml", out=tmp_path / "here.csv", threads=1, progress=False)
    same_rows(df, here)


INTERRUPTED = """
import concurrent.futures, multiprocessing, signal, sys
import nashtrack

if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)  # even if the shell ignores it
    spawn = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=spawn) as pool:
        try:
            nashtrack.trials(config=sys.argv[1], out=sys.argv[2], executor=pool, progress=False)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            pool.shutdown(cancel_futures=True)
            sys.exit(3)
"""


def test_ctrl_c_keeps_the_rows_that_came_back_and_the_call_resumes(in_root, tmp_path):
    """SIGINT while the executor's tasks run: the rows that came back stay
    in `out`, whole, and the same call submits only the others."""
    import time

    grid, out = tmp_path / "long.toml", tmp_path / "long.csv"
    # About 2 s a run: far from done when the first rows are in.
    grid.write_text('scenario = "quadratic"\nticks = 100000\nseeds = [{}]\n'.format(", ".join(str(s) for s in range(40))))
    script = tmp_path / "interrupted.py"
    script.write_text(INTERRUPTED)
    p = subprocess.Popen([sys.executable, str(script), str(grid), str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out.exists() and len(out.read_text().splitlines()) >= 3):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline, "no row came back in 120 s"
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 3 and "interrupted" in stdout, stderr
    import pandas as pd

    kept = pd.read_csv(out, keep_default_na=False, na_values=[""])
    assert 2 <= len(kept) < 40 and (kept["status"] == "ok").all()
    # The same call resumes: only the runs not kept are submitted.
    count = Flaky(good=0)
    with pytest.raises(ConnectionError):
        nashtrack.trials(config=grid, out=out, executor=count, progress=False)
    assert count.submitted == 40 - len(kept)

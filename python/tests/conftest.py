"""Shared fixtures: the repository's root and the `nashtrack` binary the
Python results are compared against."""

import os
import pathlib
import shutil
import socket
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _binary() -> pathlib.Path:
    """`NASHTRACK_BIN`, or the debug binary of the workspace, built if missing."""
    if os.environ.get("NASHTRACK_BIN"):
        return pathlib.Path(os.environ["NASHTRACK_BIN"])
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    if not target.is_absolute():
        target = ROOT / target
    binary = target / "debug" / "nashtrack"
    # Always through cargo: a stale binary would compare against old code.
    cargo = shutil.which("cargo")
    if cargo is None and not binary.exists():
        raise RuntimeError("neither cargo nor a built nashtrack binary: cannot compare")
    if cargo is not None:
        subprocess.run([cargo, "build", "-q", "-p", "nashtrack"], cwd=ROOT, check=True)
    return binary


@pytest.fixture(scope="session")
def binary() -> pathlib.Path:
    return _binary()


@pytest.fixture
def in_root(monkeypatch):
    """Runs the test from the repository root, where `examples/` is."""
    monkeypatch.chdir(ROOT)
    return ROOT


_next_port = [35000 + (os.getpid() % 40) * 300]


def free_base_port(n: int) -> int:
    """A base port such that base..=base+n are free on 127.0.0.1 now (as
    tests/tests.rs picks them, in another range)."""
    for _ in range(200):
        base = _next_port[0]
        _next_port[0] += n + 1
        if _next_port[0] > 64000:
            _next_port[0] = 35000
        socks = []
        try:
            for i in range(n + 1):
                s = socket.socket()
                s.bind(("127.0.0.1", base + i))
                socks.append(s)
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free port range")

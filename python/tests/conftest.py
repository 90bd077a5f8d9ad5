"""Shared by the tests: the comcal CLI the Python results are checked
against (``COMCAL_BIN``, else the workspace's release or debug build)."""

import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _cli():
    env = os.environ.get("COMCAL_BIN")
    if env:
        return env
    for p in (ROOT / "target/release/comcal", ROOT / "target/debug/comcal"):
        if p.is_file():
            return str(p)
    return None


@pytest.fixture(scope="session")
def cli():
    """Run the comcal CLI; returns its stdout (parsed when ``as_json``)."""
    path = _cli()
    if path is None:
        pytest.fail("no comcal CLI: build it (cargo build -p sim-host) or set COMCAL_BIN")

    def call(*args, as_json=True, ok=True):
        p = subprocess.run([path, *map(str, args)], capture_output=True, text=True)
        if ok and p.returncode != 0:
            raise AssertionError(f"comcal {' '.join(map(str, args))}: exit {p.returncode}\n{p.stderr}")
        return json.loads(p.stdout) if as_json else p

    return call


# Timings differ between two runs of the same seed; everything else must not.
WALL = ("wall_s", "sim_wall_ratio")


def without_wall(d):
    return {k: v for k, v in d.items() if k not in WALL}

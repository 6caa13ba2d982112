"""Shared fixtures: the `dexco` binary the Python results are checked against, and small settings."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]

#: MPPI small enough for episodes of a second or two on two cores.
SMALL = {"mppi.samples": 8, "mppi.horizon": 10}


@pytest.fixture(scope="session")
def dexco_bin() -> str:
    """The CLI built with the tests (`cargo test` passes it as DEXCO_BIN), else the checkout's release build."""
    path = os.environ.get("DEXCO_BIN") or str(ROOT / "target" / "release" / "dexco")
    if not os.path.isfile(path):
        pytest.fail(f"no dexco binary at {path}: run through `cargo test --release --test python` or build it")
    return path


def run_cli(dexco_bin: str, *args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([dexco_bin, *args], capture_output=True, text=True, cwd=cwd)


def cli_error(dexco_bin: str, *args: str) -> str:
    """The one-line message of a CLI call that must fail as bad input (exit code 2)."""
    out = run_cli(dexco_bin, *args)
    assert out.returncode == 2, (out.returncode, out.stdout, out.stderr)
    line = out.stderr.strip()
    assert line.startswith("dexco: error: ") and "\n" not in line, line
    return line[len("dexco: error: "):]


def rows(table):
    """A table as a list of dicts, whether pandas made it a DataFrame or not."""
    if hasattr(table, "to_dict"):
        return table.to_dict("records")
    return list(table)

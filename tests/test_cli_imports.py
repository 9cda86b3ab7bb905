"""Issue 20: ``cwstab --help``, ``cwstab <cmd> --help`` and ``cwstab --version`` import no heavy library.

Run in a fresh interpreter (a test process has imported everything already); the modules left in
``sys.modules`` after the help are the ones it imported. Timing is ``bench/bench_cli.py``'s job.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("cvxpy", "dask", "distributed", "pyulog", "scipy", "pandas", "matplotlib", "numpy", "optuna", "pydantic")
"""Never imported for a help: the first four are the issue's list, the rest cost 0.1-1 s each."""
RICH = "rich"
"""Not imported either: the help is click's plain text (rich_markup_mode=None)."""

SCRIPT = """
import json, sys
from cwstab.cli import main
codes = []
for argv in json.loads(sys.argv[1]):
    try:
        main(argv)
    except SystemExit as exc:
        codes.append(exc.code or 0)
print(json.dumps([codes, sorted({m.split(".")[0] for m in sys.modules})]), file=sys.stderr)
"""


def _imported(*argvs: list[str], code: int = 0) -> set[str]:
    """The top-level modules imported by running ``cwstab argv`` for each of ``argvs`` (each exits ``code``)."""
    res = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(list(argvs))], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr
    codes, mods = json.loads(res.stderr.strip().splitlines()[-1])
    assert codes == [code] * len(argvs), res.stderr
    return set(mods)


def _check(mods: set[str]) -> None:
    heavy = sorted(mods & {*HEAVY, RICH})
    assert not heavy, f"imported for a help: {heavy}"


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["compare", "--help"]], ids=" ".join)
def test_help_and_version_import_no_heavy_library(argv: list[str]) -> None:
    mods = _imported(argv)
    assert "typer" in mods  # the probe sees the imports
    _check(mods)


def test_no_command_help_imports_a_heavy_library() -> None:
    cmds = ("identify", "simulate-log", "convert", "design", "config", "compare", "report", "sweep", "limit", "tune")
    _check(_imported(*([c, "--help"] for c in cmds)))


def test_the_guard_fails_on_a_command_that_runs() -> None:
    """A command that runs imports its libraries (here the limit's numpy before --tau-max is refused)."""
    mods = _imported(["limit", "--tau-max", "-1"], code=2)
    with pytest.raises(AssertionError, match="numpy"):
        _check(mods)


def test_design_and_compare_import_no_pandas() -> None:
    """pandas (≈ 0.5 s of CPU per start beside matplotlib) only where a table is read: `cwstab design` and
    `cwstab compare` write theirs with the csv text writers, so their steps (all a start of either imports)
    leave it out."""
    code = "import json, sys, cwstab.steps.compare, cwstab.steps.design; print(json.dumps(sorted(sys.modules)))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    mods = {m.split(".")[0] for m in json.loads(res.stdout)}
    assert {"numpy", "matplotlib", "cwstab"} <= mods  # the probe sees the imports
    assert "pandas" not in mods

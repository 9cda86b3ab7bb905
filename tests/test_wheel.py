"""The wheel installs anywhere: built from a clean copy, installed (not editable) into a fresh venv outside the
checkout with the lock's versions, and run there — so a package-data file missing from the sdist or the wheel
(templates, target files) fails here, not on a user's machine."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

import cwstab

sys.path.insert(0, str(Path(__file__).parent))
from wheel_smoke import WheelError, build, check_wheel, copy_tracked

ROOT = Path(__file__).resolve().parents[1]
UV = Path(sys.executable).parent / "uv"

pytestmark = [pytest.mark.slow, pytest.mark.c]


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 300) -> str:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))}: exit {proc.returncode}\n{proc.stderr[-3000:]}"
    return proc.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(the fresh venv's bin directory, a work directory outside the checkout)."""
    base = tmp_path_factory.mktemp("wheel")
    src = copy_tracked(ROOT, base / "src")
    sdist, wheel = build(src, base / "dist")
    names = check_wheel(wheel)
    with tarfile.open(sdist) as tar:
        in_sdist = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    assert {"uv.lock", "cwstab/export/templates/cwstab_controller.c", "cwstab/export/target/mps2_an386.ld"} <= in_sdist
    for needed in (
        "cwstab/export/templates/cwstab_controller.c",
        "cwstab/export/target/pil_main.c",
        "cwstab/py.typed",
        f"cwstab-{cwstab.__version__}.dist-info/licenses/LICENSE",
    ):
        assert needed in names
    constraints = base / "constraints.txt"
    _run(
        [
            str(UV),
            "export",
            "--frozen",
            "--no-hashes",
            "--no-emit-project",
            "--format",
            "requirements-txt",
            "--project",
            str(src),
            "-o",
            str(constraints),
        ],
        cwd=base,
    )
    venv = base / "venv"
    env = {**os.environ, "UV_PYTHON_DOWNLOADS": "never"}
    env.pop("VIRTUAL_ENV", None)
    _run([str(UV), "venv", "--quiet", "--python", sys._base_executable, str(venv)], cwd=base, env=env)
    _run(
        [
            str(UV),
            "pip",
            "install",
            "--quiet",
            "--python",
            str(venv / "bin" / "python"),
            str(wheel),
            "-c",
            str(constraints),
        ],
        cwd=base,
        env=env,
    )
    work = base / "work"
    work.mkdir()
    return venv / "bin", work


def test_installed_version_and_location(installed: tuple[Path, Path]) -> None:
    bindir, work = installed
    assert _run([str(bindir / "cwstab"), "--version"], work).split() == ["cwstab", cwstab.__version__]
    where = _run([str(bindir / "python"), "-c", "import cwstab; print(cwstab.__file__)"], work).strip()
    assert not Path(where).resolve().is_relative_to(ROOT)
    assert "site-packages" in where


def test_installed_compare_identify_design(installed: tuple[Path, Path], daqp_src: Path) -> None:
    bindir, work = installed
    cw = str(bindir / "cwstab")
    # the constrained MPC through cvxpy and its solver as installed, on step_15lb cut to 12 s (the step at 2 s):
    # a missing dependency or file fails as on the whole 60 s run, 0.75 s of CPU sooner (2.5 -> 1.7 s alone)
    (work / "short.toml").write_text(
        '[scenarios.step_15lb]\nkind = "weight_steps"\nduration_s = 12.0\ntimes_s = [2.0]\nweights_lb = [15.0]\n'
    )
    argv = ["compare", "--config", "short.toml", "--scenario", "step_15lb", "--controller", "mpc_constrained"]
    out = _run([cw, *argv], work)
    assert "step_15lb" in out
    assert "mpc_constrained" in out
    shutil.copy(ROOT / "data" / "weight_test.csv", work / "weight_test.csv")
    _run([cw, "identify", "weight_test.csv", str(ROOT / "data" / "motor_steps.csv"), "--out", "model.toml"], work)
    assert "[model]" in (work / "model.toml").read_text()
    _run([cw, "design", "--out", "D"], work)
    assert {"design.json", "cwstab_gains.h", "cwstab_controller.c"} <= {p.name for p in (work / "D").iterdir()}
    # the exported C, built by the installed package's own build helper and stepped through ctypes
    script = (
        "import math, sys; from pathlib import Path\n"
        "from cwstab.export.c_build import CController, compile_shared\n"
        "lib = compile_shared(Path('D'), Path(sys.argv[1]), double=False, constrained=True)\n"
        "c = CController(lib); c.reset(); tau = [c.step(0.01 * k) for k in range(20)]\n"
        "assert all(math.isfinite(t) for t in tau) and any(t != 0 for t in tau), tau\n"
        "print(len(tau))\n"
    )
    assert _run([str(bindir / "python"), "-c", script, str(daqp_src)], work).strip() == "20"


def test_corrupt_wheel_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "cwstab-0-py3-none-any.whl"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).parent / "wheel_smoke.py"), "check", str(bad)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1
    assert proc.stderr.startswith(f"wheel_smoke: error: {bad}: not a readable wheel")
    with pytest.raises(WheelError, match="not a readable wheel"):
        check_wheel(bad)

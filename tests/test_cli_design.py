"""`cwstab design` from the command line: outputs, properties of what it writes, one-line errors."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_helpers import run_cli as _run

from cwstab.artifacts.design_json import read_design_json
from cwstab.config import MPCSettings
from cwstab.design.mpc import blocking_matrix


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _value(doc: dict[str, Any], section: str, key: str) -> np.ndarray:
    return np.asarray(doc[section][key]["value"], dtype=float)


POLES_CFG = """
[observer]
poles = [0.5, [0.6, 0.1], [0.6, -0.1]]
"""


def test_design_writes_consistent_outputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _write(tmp_path / "design.toml", POLES_CFG)
    model = _write(tmp_path / "model.toml", "[model]\nJ = 6000.0\nK = 24000.0\nB = 2800.0\nTd = 0.95\n")
    out = tmp_path / "out"
    code, stdout, stderr = _run(["design", str(model), "--config", str(cfg), "--out", str(out)], capsys)
    assert code == 0, stderr
    for name in ("design.json", "design.md", "cwstab_gains.h"):
        assert (out / name).is_file()
    assert not list(out.glob(".cwstab-stage-*"))
    doc = read_design_json(out / "design.json")  # checks the content hash too
    assert "spectral radius" in stdout
    assert doc["content_hash"][:16] in stdout
    # the warnings printed are the ones stored
    printed = [ln.removeprefix("cwstab: warning: ") for ln in stderr.splitlines() if ln.startswith("cwstab: warning")]
    assert printed == doc["review"]["warnings"]
    assert doc["model"]["J"]["value"] == 6000.0
    assert doc["model"]["Td"]["value"] == 0.95
    assert str(model) in doc["model"]["source"]
    assert doc["discrete"]["kd"] == 9
    assert doc["discrete"]["n_buffer"] == 10
    # placed observer eigenvalues are the requested ones
    eig = np.array([complex(re, im) for re, im in doc["observer"]["error_eigenvalues"]])
    np.testing.assert_allclose(
        np.sort_complex(eig), np.sort_complex(np.array([0.5, 0.6 + 0.1j, 0.6 - 0.1j])), atol=1e-9
    )
    A_a, L, C_a = _value(doc, "augmented", "A_a"), _value(doc, "observer", "L"), _value(doc, "augmented", "C_a")
    np.testing.assert_allclose(
        np.poly(A_a - np.outer(L, C_a[0])), np.real(np.poly([0.5, 0.6 + 0.1j, 0.6 - 0.1j])), atol=1e-9
    )
    # the explicit gain is the first row of −H⁻¹GᵀQcΦ (state-feedback form) and of −H⁻¹GᵀQc
    # (with the default move blocking U = T w: H is TᵀGᵀQcGT + TᵀRcT and K_full = −T H⁻¹ TᵀGᵀQc)
    H, G, Qc, Phi = (_value(doc, "mpc", k) for k in ("H", "G", "Qc", "Phi"))
    T = blocking_matrix(int(doc["mpc"]["Np"]), MPCSettings(Np=int(doc["mpc"]["Np"])).horizon_blocks)
    GtQ = T.T @ (G.T * Qc)
    np.testing.assert_allclose(_value(doc, "mpc", "gain_z"), (-T @ np.linalg.solve(H, GtQ @ Phi))[0], rtol=1e-9)
    np.testing.assert_allclose(_value(doc, "mpc", "k_first"), (-T @ np.linalg.solve(H, GtQ))[0], rtol=1e-9)
    K_ref = -T @ np.linalg.solve(H, GtQ)
    np.testing.assert_allclose(_value(doc, "mpc", "K_full"), K_ref, rtol=0, atol=1e-11 * np.abs(K_ref).max())
    # the loop eigenvalues stored have the stored spectral radius, which is below 1
    loop = np.array([complex(re, im) for re, im in doc["review"]["loop_eigenvalues"]])
    assert np.abs(loop).max() == pytest.approx(doc["review"]["spectral_radius"], rel=1e-12)
    assert doc["review"]["spectral_radius"] < 1.0
    assert len(loop) == 2 + 10 + 3 + 1
    md = (out / "design.md").read_text(encoding="utf-8")
    assert "## Robustness grid" in md
    assert f"{doc['review']['grid']['worst_radius']:.4f}" in md


def test_design_is_byte_for_byte_reproducible(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        code, _, err = _run(["design", "--out", str(out), "--double"], capsys)
        assert code == 0, err
        runs.append({p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()})
    assert runs[0] == runs[1]
    assert b"typedef double cwstab_real_t;" in runs[0]["cwstab_gains.h"]
    doc = json.loads(runs[0]["design.json"])
    assert doc["model"]["source"] == "nominal wing"
    assert doc["content_hash"].encode() in runs[0]["cwstab_gains.h"]


def test_model_without_delay_needs_and_takes_delay(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = _write(tmp_path / "model.toml", "[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\n")
    out = tmp_path / "out"
    code, _, err = _run(["design", str(model), "--out", str(out)], capsys)
    assert code == 2
    assert "--delay" in err
    assert not out.exists()
    code, _, err = _run(["design", str(model), "--delay", "0.8", "--out", str(out)], capsys)
    assert code == 0, err
    doc = read_design_json(out / "design.json")
    assert doc["model"]["Td"]["value"] == 0.8
    assert "--delay" in doc["model"]["source"]


UNOBSERVABLE_MODEL = f"[model]\nJ = 1.0\nK = {math.pi**2!r}\nB = 0.0\nTd = 2.0\n"  # ω = π rad/s sampled at Ts = 1 s


@pytest.mark.parametrize(
    ("config", "model", "extra", "message"),
    [
        ("[mpc]\nTs = 1.0\n", UNOBSERVABLE_MODEL, [], "not observable"),
        ("[observer]\npoles = [0.5, 0.6, 1.2]\n", None, [], "inside the unit disc"),
        ("[observer]\npoles = [0.5, 0.6]\n", None, [], "expected 3 poles"),
        ("[observer]\npoles = [0.5, [0.6, 0.1], [0.6, 0.2]]\n", None, [], "has no conjugate"),
        ('[observer]\nmethod = "kalman"\nQ = [1e-4, -0.15, 3e8]\n', None, [], "positive semidefinite"),
        ('[observer]\nmethod = "kalman"\nR = 0.0\n', None, [], "observer.R: expected >= 1e-20"),
        ("[mpc]\nNp = 0\n", None, [], "mpc.Np: expected >= 1"),
        ("[mpc]\nTs = 0.0\n", None, [], "mpc.Ts: expected >= 0.0001"),
        ("[mpc]\nTs = -0.1\n", None, [], "mpc.Ts: expected >= 0.0001"),
        ("[mpc\nNp = 3\n", None, [], "not a valid TOML file"),
        ("[mpc]\nhorizon = 3\n", None, [], "mpc.horizon: unknown setting"),
        (
            "[mpc]\nNp = 1\nterminal_weight = 1.0\nq_theta = 100.0\nr_torque = 1e-6\n",
            None,
            ["--delay", "1.09"],
            "unstable",
        ),
        ("", None, ["--delay", "-1"], "--delay: expected >= 0"),
        ("", None, ["--target", "avr"], "--target: expected one of"),
        ("", "[model]\nJ = -1.0\nK = 1.0\nB = 1.0\nTd = 1.0\n", [], "[model].J: expected >= 1e-12"),
        ("", "[model]\nJ = 1.0\nK = 1.0\nB = 1.0\nTd = 1.0\nfoo = 2\n", [], "unknown key [model].foo"),
        # the ramp wind model: 4 observer states, so 4 poles (or 4 Kalman Q values)
        ('[observer]\ndisturbance = "ramp"\n', None, [], "expected 4 poles (one per observer state: the ramp"),
        ('[observer]\ndisturbance = "ramp"\nmethod = "kalman"\n', None, [], "observer.Q: expected 4 values"),
        ('[observer]\ndisturbance = "quadratic"\n', None, [], "observer.disturbance: expected one of"),
        ('[observer]\ndisturbance = "ramp"\nrate_tau_s = 0.0\n', None, [], "observer.rate_tau_s: expected >="),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    config: str,
    model: str | None,
    extra: list[str],
    message: str,
) -> None:
    cfg = _write(tmp_path / "design.toml", config)
    argv = ["design", "--config", str(cfg), "--out", str(tmp_path / "out"), *extra]
    if model is not None:
        argv.insert(1, str(_write(tmp_path / "model.toml", model)))
    code, stdout, stderr = _run(argv, capsys)
    assert code == 2, stdout + stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("cwstab: error: ")
    assert message in lines[0]
    assert "Traceback" not in stderr
    assert not (tmp_path / "out").exists()


def test_unwritable_output_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = _write(tmp_path / "file.txt", "not a directory\n")
    code, _, stderr = _run(["design", "--out", str(blocker / "sub")], capsys)
    assert code == 2
    assert stderr.startswith("cwstab: error: ")
    assert len(stderr.strip().splitlines()) == 1
    assert str(blocker / "sub") in stderr
    assert blocker.read_text(encoding="utf-8") == "not a directory\n"


def test_failure_while_exporting_leaves_previous_outputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A limit float32 cannot hold is refused (wing.tau_max_Nm <= 1e38, docs/ranges.md): nothing of it lands.

    (It used to fail in the float32 header after design.json was staged; a failure after staging is
    tested on the stage itself in tests/test_outputs.py.)
    """
    out = tmp_path / "out"
    out.mkdir()
    old = _write(out / "design.json", '{"old": true}\n')
    cfg = _write(tmp_path / "design.toml", "[wing]\ntau_max_Nm = 1e39\n")
    code, _, stderr = _run(["design", "--config", str(cfg), "--out", str(out)], capsys)
    assert code == 2
    assert "wing.tau_max_Nm: expected <= 1e+38" in stderr
    assert old.read_text(encoding="utf-8") == '{"old": true}\n'
    assert sorted(p.name for p in out.iterdir()) == ["design.json"]


RAMP_CFG = """
[observer]
disturbance = "ramp"
poles = [0.7, 0.75, 0.8, 0.85]
rate_tau_s = 3.0
"""


def test_design_with_the_ramp_wind_model_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``cwstab design`` on a ramp config: design.json, design.md and a 4-state C that compiles and runs."""
    from cwstab.artifacts.design_json import load_design
    from cwstab.controllers.mpc import EstimationMPC
    from cwstab.verify.ctypes_controller import compiled_controllers

    cfg = _write(tmp_path / "ramp.toml", RAMP_CFG)
    out = tmp_path / "out"
    code, stdout, stderr = _run(["design", "--config", str(cfg), "--out", str(out)], capsys)
    assert code == 0, stderr
    assert "observer (place, ramp wind model, 4 states, rate persistence 3 s)" in stdout
    doc = read_design_json(out / "design.json")
    assert doc["observer"]["disturbance"] == "ramp"
    assert doc["observer"]["rate_beta"]["value"] == pytest.approx(math.exp(-0.1 / 3.0), rel=1e-15)
    assert doc["observer"]["rate_tau_s"]["value"] == 3.0
    assert len(doc["mpc"]["gamma_rate"]["value"]) == doc["mpc"]["Np"]
    assert doc["review"]["observer_disturbance"] == "ramp"
    eig = np.array([complex(re, im) for re, im in doc["review"]["observer_eigenvalues"]])
    np.testing.assert_allclose(np.sort(eig.real), [0.7, 0.75, 0.8, 0.85], atol=1e-9)
    assert len(doc["review"]["loop_eigenvalues"]) == 2 + 10 + 4 + 1
    md = (out / "design.md").read_text(encoding="utf-8")
    assert "ramp wind model, 4 states" in md
    table = md.split("| eigenvalue of A_a − L C_a | modulus |")[1].split("\n\n")[0]
    assert table.count("\n| ") == 4  # one row per observer eigenvalue
    header = (out / "cwstab_gains.h").read_text(encoding="utf-8")
    assert "#define CWSTAB_NX_AUG 4 " in header
    assert "cwstab_A_a[4][4]" in header
    assert "#define CWSTAB_NZ 14 " in header  # (theta, theta', 10 buffered commands, tau_f, rate)
    # the exported C (float32, explicit law) compiles and runs the design.json gains
    design = load_design(out / "design.json").design
    (c,) = compiled_controllers(design, out, ["mpc_unconstrained"]).values()
    py = EstimationMPC(design)
    y = 0.01 * np.sin(0.05 * np.arange(400)) + 0.002 * np.sin(0.7 * np.arange(400))
    try:
        tau_c = np.array([c.step(float(v)) for v in y])
    finally:
        c.close()
    tau_py = np.array([py.step(float(v)) for v in y])
    assert np.max(np.abs(tau_py)) > 50.0
    assert np.max(np.abs(tau_c - tau_py)) < 1e-3 * design.tau_max

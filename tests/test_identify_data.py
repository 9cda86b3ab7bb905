"""Identification that starts from the data (issue 22): any scale, switch-on steps, crops, the offset, honest
intervals under model error, the same refusals on every method path, one-line errors for bad spans."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_cli

from cwstab.identify import IdentSettings, identify
from cwstab.identify.truth import CoverageCase, Truth, coverage, make_log, simulate, step_input
from cwstab.logs import RollLog, load_log

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data"
# `cwstab identify data/motor_steps.csv data/weight_test.csv --validate data/validation.csv` before issue 22
WING = {"J": 6379.411837558634, "K": 25503.41096737224, "B": 3020.3492358574676, "Td": 1.0011007353829602}
RIG = Truth()  # J 0.02, K 0.09, B 0.006, Td 46 ms


def _rig(Fc: float = 0.0, seconds: float = 30.0, rate: float = 1000.0) -> RollLog:
    """The tabletop rig: a switch-on step log (torque on at the first sample), 0.018 N·m, 3 mrad encoder."""
    Ts = 1.0 / rate
    u = step_input(round(seconds * rate) + 1, Ts, 0.018, 8.0, seed=1)
    return make_log(simulate(dataclasses.replace(RIG, Fc=Fc), u, Ts), u, Ts, name="rig.csv", quant=3e-3)


def _csv(log: RollLog, path: Path) -> Path:
    rows = [f"{t:.6f},{y:.9g},{u:.9g}" for t, y, u in zip(log.t, log.theta, log.tau_m, strict=True)]
    path.write_text("time_s,roll_rad,motor_torque_Nm\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return path


def _scaled(log: RollLog, ft: float, fu: float) -> RollLog:
    return dataclasses.replace(log, t=log.t * ft, Ts=log.Ts * ft, tau_m=log.tau_m * fu, tau_d=log.tau_d * fu)


def test_switch_on_step_rig_is_fitted_from_rest_under_auto() -> None:
    res = identify([_rig()])
    assert res.usable
    assert "switch-on step" in res.identifiability["initial:rig.csv"]
    for k in ("J", "K", "B"):
        assert getattr(res.model, k) == pytest.approx(getattr(RIG, k), rel=0.02), k
    assert res.model.Td == pytest.approx(RIG.Td, abs=0.005)


def test_inverse_dynamics_on_the_rig_is_refused_not_silently_identified() -> None:
    """Issue 22: J 68x too small and "identified" before; now an interval or the roll check refuses it."""
    res = identify([_rig(Fc=0.002)], IdentSettings(method="inverse-dynamics"))
    off = abs(res.model.J / RIG.J - 1) > 0.5
    assert not (off and res.usable), res.identifiability


@pytest.mark.slow
def test_bundled_wing_unchanged_and_scale_invariant() -> None:
    est = [load_log(DATA / "motor_steps.csv"), load_log(DATA / "weight_test.csv")]
    val = [load_log(DATA / "validation.csv")]
    m = identify(est, validation=val).model
    for k, v in WING.items():
        assert getattr(m, k) == pytest.approx(v, rel=1e-6), k
    # time x0.01 and torque x1e-6 (the rescaling), then x10 / x1e3
    for ft, fu in ((0.01, 1e-6), (10.0, 1e3)):
        r = identify([_scaled(lg, ft, fu) for lg in est], validation=[_scaled(lg, ft, fu) for lg in val]).model
        assert pytest.approx(m.J * fu * ft**2, rel=1e-4) == r.J
        assert pytest.approx(m.K * fu, rel=1e-4) == r.K
        assert pytest.approx(m.B * fu * ft, rel=1e-4) == r.B
        assert r.Td is not None
        assert m.Td is not None
        assert r.Td == pytest.approx(m.Td * ft, rel=1e-4)


def test_crop_offset_and_allow_short_from_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = _csv(_rig(seconds=20.0, rate=200.0), tmp_path / "rig.csv")
    out = tmp_path / "model.toml"
    argv = ["identify", str(log), "--initial", "rest", "--offset", "zero", "--from", "0", "--to", "12"]
    code, _, err = run_cli([*argv, "--out", str(out)], capsys)
    assert code == 2
    assert "too short for the dynamics" in err, err
    assert "--allow-short" in err
    assert not out.exists()
    code, _, err = run_cli([*argv, "--allow-short", "--out", str(out)], capsys)
    assert code == 0, err
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    assert doc["fit"]["logs"]["rig.csv"]["samples"] == 12 * 200 + 1  # the crop is applied to a CSV log
    assert doc["identifiability"]["offset:rig.csv"].startswith("zero")
    assert any("accepted with --allow-short" in n for n in doc["identifiability"]["notes"])
    assert doc["uncertainty"]["method"] in ("iid", "coloured-ar")


@pytest.mark.parametrize(
    ("extra", "pattern"),
    [
        (["--from", "50"], r"--from 50 s: past the end of the log"),
        (["--from", "5", "--to", "5.05"], r"keeps \d+ rows \(expected at least 20\)"),
        (["--from", "0", "--to", "0.5"], r"log too short: .*needs at least 120 samples"),
        (["--offset", "zero", "--initial", "free"], r"--offset zero conflicts with --initial free"),
    ],
)
def test_bad_spans_and_options_are_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], pattern: str
) -> None:
    import re

    log = _csv(make_log(np.zeros(2001), np.ones(2001), 0.01), tmp_path / "flat.csv")
    out = tmp_path / "model.toml"
    code, _, err = run_cli(["identify", str(log), *extra, "--out", str(out)], capsys)
    assert code == 2
    assert err.startswith("cwstab: error: "), err
    assert err.count("\n") == 1, err
    assert re.search(pattern, err), err
    assert not out.exists()
    assert not list(tmp_path.glob(".model.toml*"))


@pytest.mark.slow
def test_intervals_cover_the_best_linear_fit_under_model_error() -> None:
    """A few seeds of bench/bench_identify_coverage.py: each model error at its middle strength."""
    hits = total = 0
    for kind in ("coulomb", "third_pole", "sin", "coloured"):
        case = CoverageCase(kind, {"coulomb": 0.1, "third_pole": 0.03, "sin": 1.0, "coloured": 0.97}[kind])
        r = coverage(case, range(3))
        hits += sum(r["hits"].values())  # type: ignore[attr-defined]
        total += 2 * int(r["n"])  # type: ignore[call-overload]
    assert hits >= 0.85 * total, (hits, total)


def test_single_switch_on_step_is_excitation_for_every_method() -> None:
    """One step from switch-on, the torque constant after it: auto decides rest, and inverse dynamics does not
    repeat the "pass --initial rest" hint (it used to, even after the option was given)."""
    Ts = 0.005
    u = np.full(4001, 0.018)
    log = make_log(simulate(RIG, u, Ts), u, Ts, name="step.csv", quant=3e-3)
    res = identify([log])
    assert "switch-on step" in res.identifiability["initial:step.csv"]
    assert pytest.approx(RIG.K, rel=0.02) == res.model.K
    for initial in ("auto", "rest"):
        try:
            identify([log], IdentSettings(method="inverse-dynamics", initial=initial))
        except Exception as exc:  # a refusal may be right for this log; the wrong hint is not
            assert "--initial rest" not in str(exc), str(exc)  # noqa: PT017

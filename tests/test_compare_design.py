"""``cwstab compare --design DIR`` simulates exactly the gains of a ``cwstab design`` output."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_helpers import run_cli

from cwstab.artifacts.design_json import content_hash, load_design
from cwstab.cli import main
from cwstab.config import load_settings
from cwstab.controllers.registry import CONTROLLER_NAMES
from cwstab.design.bundle import design_estimation_mpc
from cwstab.model import RollModel

CFG = """
[mpc]
qp_backend = "daqp"

[scenarios.tiny]
kind = "weight_steps"
duration_s = 8.0
times_s = [1.0]
weights_lb = [30.0]
"""
RAMP_CFG = CFG.replace(
    "[scenarios.tiny]",
    '[observer]\ndisturbance = "ramp"\npoles = [0.7, 0.75, 0.8, 0.85]\nrate_tau_s = 3.0\n\n[scenarios.tiny]',
)
"""The same with the ramp wind model (4 observer states, mpc.gamma_rate in design.json)."""
TIMING = ("step_ms_median", "step_ms_p99")


def _metrics(path: Path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8") as fh:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(fh)]


def _design_dir(factory: pytest.TempPathFactory, text: str) -> tuple[Path, Path]:
    root = factory.mktemp("design_dir")
    cfg = root / "cfg.toml"
    cfg.write_text(text, encoding="utf-8")
    with pytest.raises(SystemExit) as exc:
        main(["design", "--config", str(cfg), "--out", str(root / "design")])
    assert exc.value.code in (0, None)
    return cfg, root / "design"


@pytest.fixture(scope="module")
def design_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    return _design_dir(tmp_path_factory, CFG)


@pytest.fixture(scope="module")
def ramp_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    return _design_dir(tmp_path_factory, RAMP_CFG)


@pytest.fixture(params=["constant", "ramp"])
def any_dir(request: pytest.FixtureRequest) -> tuple[Path, Path]:
    """The design directory of the constant and of the ramp wind model."""
    return request.getfixturevalue("ramp_dir" if request.param == "ramp" else "design_dir")  # type: ignore[no-any-return]


def test_design_json_reads_back_the_designed_arrays_bit_for_bit(any_dir: tuple[Path, Path]) -> None:
    cfg, d = any_dir
    loaded = load_design(d / "design.json")
    settings = load_settings(cfg)
    assert loaded.settings.digest() == settings.digest()
    fresh = design_estimation_mpc(RollModel.nominal(), settings)
    for got, want in (
        (loaded.design.observer.L, fresh.observer.L),
        (loaded.design.mpc.k_first, fresh.mpc.k_first),
        (loaded.design.mpc.Phi, fresh.mpc.Phi),
        (loaded.design.qp.Hn, fresh.qp.Hn),
        (loaded.design.aug.A, fresh.aug.A),
        (loaded.design.aug.B1, fresh.aug.B1),
    ):
        np.testing.assert_array_equal(got, want)
    assert loaded.design.gate == fresh.gate
    assert loaded.design.aug.n == fresh.aug.n == (4 if settings.observer.disturbance == "ramp" else 3)
    if fresh.mpc.gamma_rate is None:
        assert loaded.design.mpc.gamma_rate is None
    else:
        assert loaded.design.mpc.gamma_rate is not None
        np.testing.assert_array_equal(loaded.design.mpc.gamma_rate, fresh.mpc.gamma_rate)
        assert loaded.doc["observer"]["disturbance"] == "ramp"
        assert loaded.doc["observer"]["rate_beta"]["value"] == fresh.aug.rate_beta
    assert loaded.design.fingerprint() == fresh.fingerprint()


def test_compare_design_reproduces_compare_exactly(
    any_dir: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every metric except the wall-clock step times is identical, for every registered controller."""
    cfg, d = any_dir
    a, b = tmp_path / "a", tmp_path / "b"
    code, _, err = run_cli(["compare", "--config", str(cfg), "--scenario", "tiny", "--out", str(a)], capsys)
    assert code == 0, err
    code, _, err = run_cli(["compare", "--design", str(d), "--scenario", "tiny", "--out", str(b)], capsys)
    assert code == 0, err
    ma, mb = _metrics(a / "metrics.csv"), _metrics(b / "metrics.csv")
    assert [r["controller"] for r in ma] == list(CONTROLLER_NAMES)
    assert ma == mb
    assert (a / "trajectories.csv").read_bytes() == (b / "trajectories.csv").read_bytes()


def test_compare_design_simulates_the_file_not_a_redesign(
    design_dir: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Edit a gain in design.json (and re-seal its hash): the comparison changes, so it ran the file."""
    _, d = design_dir
    edited = tmp_path / "edited"
    edited.mkdir()
    doc = json.loads((d / "design.json").read_text(encoding="utf-8"))
    doc["mpc"]["k_first"]["value"] = [0.5 * v for v in doc["mpc"]["k_first"]["value"]]
    doc["content_hash"] = content_hash(doc)
    (edited / "design.json").write_text(json.dumps(doc), encoding="utf-8")
    out = tmp_path / "out"
    args = ["compare", "--scenario", "tiny", "--controller", "mpc_unconstrained", "--out"]
    assert run_cli([*args, str(out), "--design", str(edited)], capsys)[0] == 0
    assert run_cli([*args, str(tmp_path / "ref"), "--design", str(d)], capsys)[0] == 0
    assert _metrics(out / "metrics.csv") != _metrics(tmp_path / "ref" / "metrics.csv")


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--model", "x.toml"], "--design: the design directory fixes the model"),
        (["--config", "OTHER"], "settings differ from those"),
    ],
)
def test_compare_design_refuses_conflicting_options(
    design_dir: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    _, d = design_dir
    other = tmp_path / "other.toml"
    other.write_text("[mpc]\nr_torque = 0.5\n", encoding="utf-8")
    extra = [str(other) if e == "OTHER" else e for e in extra]
    code, _, err = run_cli(["compare", "--design", str(d), *extra], capsys)
    assert code == 2
    assert err.count("\n") == 1
    assert message in err


def test_compare_design_tampered_file_is_one_line_error(
    design_dir: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, d = design_dir
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "design.json").write_text((d / "design.json").read_text().replace('"kd": 10', '"kd": 9'))
    code, _, err = run_cli(["compare", "--design", str(bad)], capsys)
    assert code == 2
    assert "content_hash does not match" in err
    assert err.count("\n") == 1


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda doc: doc["mpc"].pop("gamma_rate"), "mpc.gamma_rate: missing"),
        (lambda doc: doc["observer"]["rate_beta"].update(value=0.5), "observer.rate_beta: 0.5, but augmented.A_a"),
        (lambda doc: doc["observer"].update(disturbance="constant"), "observer.disturbance: 'constant', but"),
        (lambda doc: doc["observer"]["L"].update(shape=[3], value=doc["observer"]["L"]["value"][:3]), "observer.L"),
    ],
)
def test_a_ramp_design_json_is_checked_when_read(
    ramp_dir: tuple[Path, Path], tmp_path: Path, edit: Any, message: str
) -> None:
    """A ramp design.json whose wind-model entries disagree (hash re-sealed) is refused with the entry named."""
    from cwstab.artifacts.design_json import design_from_json
    from cwstab.errors import ExportError

    doc = json.loads((ramp_dir[1] / "design.json").read_text(encoding="utf-8"))
    edit(doc)
    with pytest.raises(ExportError, match=re.escape(message)):
        design_from_json(doc)


def test_a_constant_design_json_without_the_disturbance_key_still_reads(design_dir: tuple[Path, Path]) -> None:
    """Files written before the ramp model existed have no observer.disturbance: they are constant designs."""
    from cwstab.artifacts.design_json import design_from_json

    doc = json.loads((design_dir[1] / "design.json").read_text(encoding="utf-8"))
    del doc["observer"]["disturbance"]
    assert design_from_json(doc).design.mpc.gamma_rate is None

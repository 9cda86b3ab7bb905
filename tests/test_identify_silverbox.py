"""The Silverbox benchmark (a real 71 Hz electronic oscillator at 610 Hz) through `cwstab identify`, no options."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest
from cli_helpers import run_cli

SB = Path(__file__).resolve().parent / "data" / "silverbox"
# an independent linear output-error fit of the same files (../shared/realdata/README.md, issue 22)
FN_HZ, ZETA, GAIN, VAL_FIT = 70.9, 0.050, 0.984, 71.5


@pytest.mark.slow
def test_silverbox_identified_with_published_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "model.toml"
    argv = ["identify", str(SB / "silverbox_multisine.csv"), "--validate", str(SB / "silverbox_arrow_low.csv")]
    code, text, err = run_cli([*argv, "--out", str(out)], capsys)
    assert code == 0, err
    assert "too little excitation" not in err + text
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    m, ident = doc["model"], doc["identifiability"]
    for k in ("J", "K", "B"):
        assert ident[k] == "identified", ident[k]
    fn = math.sqrt(m["K"] / m["J"]) / (2 * math.pi)
    zeta = m["B"] / (2 * math.sqrt(m["K"] * m["J"]))
    assert abs(fn / FN_HZ - 1) < 0.03, fn
    assert abs(zeta / ZETA - 1) < 0.10, zeta
    assert abs((1 / m["K"]) / GAIN - 1) < 0.03, 1 / m["K"]
    logs = doc["fit"]["logs"]
    assert abs(logs["silverbox_arrow_low.csv"]["fit_pct"] - VAL_FIT) < 2.0
    assert logs["silverbox_multisine.csv"]["fit_pct"] > 70.0
    # the residual structure is named as a nonlinearity, and the intervals say they account for it
    assert "nonlinearity" in ident["residuals"]
    assert "widened" in ident["residuals"]
    assert doc["uncertainty"]["method"] != "iid"
    assert "NOT white" in doc["uncertainty"]["reason"]
    assert "residuals: structured" in text
    # the widened intervals are wider than the i.i.d. ones (--covariance iid) for every parameter
    code, _, err = run_cli([*argv, "--covariance", "iid", "--out", str(tmp_path / "iid.toml")], capsys)
    assert code == 0, err
    iid = tomllib.loads((tmp_path / "iid.toml").read_text(encoding="utf-8"))
    assert iid["uncertainty"]["method"] == "iid"
    for k in ("J", "K", "B"):
        assert doc["stderr"][k] > 1.2 * iid["stderr"][k], k


def test_silverbox_data_copied_with_provenance_and_licence() -> None:
    assert (SB / "LICENSE.md").read_text(encoding="utf-8").startswith("MIT")
    prov = (SB / "PROVENANCE.md").read_text(encoding="utf-8")
    assert "f00d79ff8c6cb96d094d9ea1c079d4dcbf9a67e0" in prov
    size = sum(p.stat().st_size for p in SB.iterdir())
    assert size < 2_000_000

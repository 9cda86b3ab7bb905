"""Real data: the EMPS benchmark (a DC-motor prismatic axis, K = 0, closed loop, 1 kHz).

The logs are in the project, ``tests/data/emps`` (provenance and Apache-2.0 licence in its PROVENANCE.md),
so these tests run in a clone by itself and in CI.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from cwstab.identify import IdentSettings, identify
from cwstab.logs import load_log

EMPS = Path(__file__).resolve().parent / "data" / "emps"
M_REF, FV_REF, FC_REF, OFFSET_REF = 95.1, 203.5, 20.39, -3.16
"""Published reference values (the benchmark's IDIM-LS identification), see tests/data/emps/PROVENANCE.md."""


def test_emps_inverse_dynamics_with_coulomb_matches_the_reference() -> None:
    main, pulses = load_log(EMPS / "emps_main.csv"), load_log(EMPS / "emps_pulses.csv")
    s = IdentSettings(method="inverse-dynamics", coulomb=True, stiffness=False)
    res = identify([main], s, validation=[pulses])
    assert abs(res.model.J / M_REF - 1) < 0.02
    assert abs(res.model.B / FV_REF - 1) < 0.03
    assert res.model.K == 0.0
    assert res.param("Fc").value == pytest.approx(FC_REF, rel=0.05)
    assert res.param("offset").value == pytest.approx(OFFSET_REF, abs=0.2)
    est, val = res.fits
    assert est.quantity == "torque"
    assert val.role == "validation"
    assert val.fit_pct > 90.0
    assert res.model.Td is None
    assert "--delay" in res.identifiability["Td"]


def test_emps_without_coulomb_friction_misattributes_it_to_viscous_damping() -> None:
    main = load_log(EMPS / "emps_main.csv")
    res = identify([main], IdentSettings(method="inverse-dynamics", stiffness=False))
    assert res.model.B > 1.5 * FV_REF  # Coulomb friction absorbed into Fv: why --coulomb exists
    assert res.fits[0].fit_pct < 90.0


@pytest.mark.slow
def test_emps_from_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from cwstab.artifacts.model_toml import read_model_toml
    from cwstab.cli import main

    out = tmp_path / "emps.toml"
    with pytest.raises(SystemExit) as info:
        main(["identify", str(EMPS / "emps_main.csv"), "--out", str(out)])
    assert not info.value.code
    # output error on a closed-loop integrating axis: detected, and pointed to inverse dynamics
    err = capsys.readouterr().err
    assert "cwstab: warning: K: identified as indistinguishable from 0" in err
    assert "--method inverse-dynamics" in err
    assert "integrating" in tomllib.loads(out.read_text(encoding="utf-8"))["identifiability"]["K"]
    argv = ["identify", str(EMPS / "emps_main.csv"), "--validate", str(EMPS / "emps_pulses.csv")]
    argv += ["--method", "inverse-dynamics", "--coulomb", "--no-stiffness", "--out", str(out)]
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert not info.value.code
    m = read_model_toml(out)
    assert abs(m.J / M_REF - 1) < 0.02
    assert m.Td is None
    assert "Fc" in out.read_text(encoding="utf-8")

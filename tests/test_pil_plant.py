"""The PIL suite on a plant that is not the paper's wing runs that plant's scenarios (issue 22 item 5)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from cwstab.config import load_settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.defaults import apply_defaults
from cwstab.export.c_build import find_daqp_sources
from cwstab.model import RollModel
from cwstab.simulate.plant_scenarios import PIL_SET
from cwstab.verify.pil import QEMU, run_pil_suite

RIG_CONFIG = Path(__file__).parent / "data" / "rig" / "rig_config.toml"


@pytest.mark.pil
@pytest.mark.c
@pytest.mark.slow
def test_pil_suite_on_the_rig_runs_the_rigs_steps(tmp_path: Path) -> None:
    if shutil.which(QEMU) is None or shutil.which("arm-none-eabi-gcc") is None:
        pytest.fail(f"{QEMU} / arm-none-eabi-gcc missing: run `make pil-tools`")
    csrc = find_daqp_sources()
    if csrc is None:
        pytest.fail("DAQP C sources missing: run `make daqp` (or set CWSTAB_DAQP_SRC)")
    rig = RollModel(J=0.02, K=0.09, B=0.006, Td=0.046)
    # the design defaults scaled to the rig, at Ts = T/10 as in tests/test_project.py: the suite's plant and
    # scenarios are tested, not the design (at the very quiet rule's T/40, docs/design.md, each run has four
    # times the steps in QEMU and in Python; the rule itself: tests/test_design_defaults.py)
    (tmp_path / "cfg").mkdir()
    config = tmp_path / "cfg" / "rig_config.toml"
    config.write_text(RIG_CONFIG.read_text() + "\n[mpc]\nTs = 0.05\n")
    settings = apply_defaults(rig, load_settings(config))
    assert settings.mpc.Ts == 0.05
    design = design_estimation_mpc(rig, settings)
    runs = run_pil_suite(design, settings, tmp_path / "pil", daqp_src=csrc)
    assert [r.scenario for r in runs] == [*PIL_SET, *PIL_SET]  # both builds, the rig's steps, no lb weight
    tau_max = settings.wing.tau_max_Nm
    for r in runs:
        assert r.max_err <= 1e-4 * tau_max, (r.scenario, r.variant, r.max_err)  # float32 target vs Python (2e-6 here)
    assert any(r.faults for r in runs)
    doc = json.loads((tmp_path / "pil" / "pil.json").read_text())
    assert {run["scenario"] for run in doc["runs"]} == set(PIL_SET)

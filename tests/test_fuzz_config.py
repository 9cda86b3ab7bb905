"""Property: model and config files load, design and simulate, or fail with cwstab's own error.

Config and model TOML documents are drawn from the real section and key names (plus unknown
ones) with extreme values (1e308, 1e-300, ±inf, NaN, wrong types); scenario tables with sensor
faults too. Whatever the document, loading, the design (observer, MPC, QP) and a short closed
loop either succeed with finite, bounded results or raise a :class:`CwstabError`.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from fuzz_support import assert_one_line, budget, finite, record, toml_literal, toml_value
from hypothesis import given
from hypothesis import strategies as st

from cwstab.artifacts.model_toml import read_model_toml
from cwstab.config import Settings, load_settings
from cwstab.controllers.factory import build_controllers
from cwstab.design.bundle import design_estimation_mpc
from cwstab.errors import CwstabError
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.faults import FAULT_KINDS
from cwstab.simulate.scenarios import KINDS, scenario_from_mapping

SECTIONS = {
    f.name: [
        g.name for g in dataclasses.fields(f.type if isinstance(f.type, type) else type(getattr(Settings(), f.name)))
    ]
    for f in dataclasses.fields(Settings)
    if f.name not in ("scenarios", "scaled")
}
DEFAULTS = Settings()


@st.composite
def config_doc(draw: st.DrawFn) -> str:
    lines: list[str] = []
    for section in draw(st.lists(st.sampled_from([*SECTIONS, "bogus"]), max_size=3, unique=True)):
        lines.append(f"[{section}]")
        keys = SECTIONS.get(section, ["x"])
        for key in draw(st.lists(st.sampled_from([*keys, "nope"]), min_size=1, max_size=3, unique=True)):
            default = getattr(getattr(DEFAULTS, section), key, None) if section in SECTIONS else None
            value: Any = draw(st.one_of(toml_value, finite)) if draw(st.booleans()) else _near(draw, default)
            lines.append(f"{key} = {toml_literal(value)}")
    return "\n".join(lines) + "\n"


def _near(draw: st.DrawFn, default: Any) -> Any:
    """A value of the default's type, scaled by an extreme factor."""
    if isinstance(default, bool) or default is None or isinstance(default, str):
        return draw(toml_value)
    if isinstance(default, tuple):
        return [_near(draw, v) for v in default]
    if isinstance(default, complex):
        return [default.real * draw(st.sampled_from([1.0, 1.5, -1.0])), default.imag]
    factor = draw(st.sampled_from([0.0, -1.0, 1e-300, 1e-6, 0.5, 2.0, 1e6, 1e300]))
    v = default * factor
    return int(v) if isinstance(default, int) and math.isfinite(v) and abs(v) < 2**63 else float(v)


model_doc = st.fixed_dictionaries(
    {},
    optional={
        "J": st.one_of(finite, st.just(6374.5)),
        "K": st.one_of(finite, st.just(25489.0)),
        "B": st.one_of(finite, st.just(3000.0)),
        "Td": st.one_of(finite, st.sampled_from([0.0, 0.05, 1.0, 4.99, 5.01, 30.0, 1e6])),
        "X": toml_value,
    },
)


@budget(30, 6000)
@given(cfg=config_doc(), model=model_doc)
def test_model_and_config_load_and_design_or_fail_cleanly(cfg: str, model: dict[str, Any]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        cpath, mpath = Path(tmp) / "c.toml", Path(tmp) / "m.toml"
        cpath.write_text(cfg, encoding="utf-8")
        mpath.write_text("[model]\n" + "".join(f"{k} = {toml_literal(v)}\n" for k, v in model.items()))
        try:
            try:
                settings = load_settings(cpath)
                roll = read_model_toml(mpath)
                if roll.Td is None:
                    roll = roll.with_delay(1.0)
                design = design_estimation_mpc(roll, settings)
            except CwstabError as exc:
                assert_one_line(exc)
                record("config_design")
                return
            assert np.all(np.isfinite(design.mpc.k_first))
            assert np.all(np.isfinite(design.observer.L))
            record("config_design")
        except BaseException as exc:
            record("config_design", exc)
            raise


fault_table = st.dictionaries(
    st.sampled_from([*FAULT_KINDS, "gremlin"]),
    st.fixed_dictionaries(
        {"times_s": st.lists(st.floats(0.0, 3.0), min_size=1, max_size=2)},
        optional={
            "durations_s": st.lists(st.floats(0.0, 2.0), min_size=1, max_size=2),
            "values_rad": st.lists(st.one_of(finite, st.just(math.nan)), min_size=1, max_size=2),
        },
    ),
    max_size=3,
)
scenario_table = st.fixed_dictionaries(
    {"kind": st.sampled_from([*KINDS, "tornado"]), "duration_s": st.one_of(st.floats(0.1, 3.0), finite)},
    optional={
        "times_s": st.lists(st.one_of(st.floats(0.0, 3.0), finite), min_size=1, max_size=3),
        "weights_lb": st.lists(st.one_of(st.floats(-40, 40), finite), min_size=1, max_size=3),
        "torques_Nm": st.lists(st.one_of(st.floats(-1e4, 1e4), finite), min_size=1, max_size=3),
        "speeds_kmh": st.lists(st.one_of(st.floats(-20, 20), finite), min_size=1, max_size=3),
        "start_s": st.one_of(st.floats(0.0, 3.0), finite),
        "length_s": st.one_of(st.floats(0.1, 3.0), finite),
        "peak_kmh": finite,
        "sensor": fault_table,
    },
)
_CTRL: dict[str, Any] = {}


@budget(20, 2500)
@given(table=scenario_table)
def test_scenarios_with_faults_simulate_or_fail_cleanly(table: dict[str, Any]) -> None:
    s = Settings()
    if not _CTRL:
        _CTRL.update(build_controllers(RollModel(), s, ["pid", "mpc_unconstrained"]))
    try:
        try:
            sc = scenario_from_mapping("fuzz", table)
            sc = dataclasses.replace(sc, duration_s=min(sc.duration_s, 3.0))
            for ctrl in _CTRL.values():
                r = simulate(ctrl, make_plant(RollModel(), s, ctrl.Ts), sc, s)
                assert np.all(np.isfinite(r.tau_cmd))
                assert np.all(np.abs(r.tau_cmd) <= s.wing.tau_max_Nm)
                assert np.all(np.isfinite(r.theta))
        except CwstabError as exc:
            assert_one_line(exc)
        record("scenario_sim")
    except BaseException as exc:
        record("scenario_sim", exc)
        raise

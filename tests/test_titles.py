"""User text in figure titles (file names, scenario descriptions) is drawn as it is, never as mathtext."""

from __future__ import annotations

import io

import numpy as np

from cwstab.config import Settings
from cwstab.controllers.factory import build_controllers
from cwstab.identify.report import trace_figure
from cwstab.identify.result import Trace
from cwstab.model import RollModel
from cwstab.plotting import compare_figure
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import scenario_from_mapping

NAME = "we$ig$ht_$x^2$.csv"  # two pairs of "$": mathtext would typeset "ig" and "x^2" and drop the signs


def test_identify_figure_title_keeps_dollar_signs() -> None:
    t = np.linspace(0.0, 1.0, 50)
    fig = trace_figure(Trace(NAME, "estimation", "roll", t, np.sin(t), np.sin(t) + 1e-3))
    title = fig.axes[0].title
    assert title.get_text() == f"{NAME} (estimation)"
    assert title.get_parse_math() is False
    fig.savefig(io.BytesIO(), format="png")  # renders


def test_compare_figure_title_keeps_dollar_signs() -> None:
    s = Settings()
    sc = scenario_from_mapping(
        "s", {"kind": "torque_steps", "duration_s": 2.0, "times_s": [0.5], "torques_Nm": [100.0]}
    )
    ctrl = build_controllers(RollModel.nominal(), s, ["pid"])["pid"]
    run = simulate(ctrl, make_plant(RollModel.nominal(), s, s.mpc.Ts), sc, s)
    fig = compare_figure({"pid": run}, title=f"{NAME}: costs $5")
    assert fig.get_suptitle() == f"{NAME}: costs $5"
    assert fig._suptitle is not None
    assert fig._suptitle.get_parse_math() is False
    fig.savefig(io.BytesIO(), format="png")

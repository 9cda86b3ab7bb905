"""Which default scenarios a plant gets: the paper's lb scenarios on the paper's wing, τmax-relative ones elsewhere.

**The rule (one place, used by compare, limit, sweep, the PIL suite and the report).** A model is *the
paper's wing* (:func:`is_paper_wing`) when its J, K, B and effective delay Td + Tm are each within
±:data:`PAPER_WING_TOLERANCE` (30 %, the design review's grid) of the paper's nominal wing (J = 6374.5 kg·m²,
K = 25489 N·m/rad, B = 3000 N·m·s/rad, Td = 1 s; :mod:`cwstab.model`). No model (the bare commands) is the
nominal wing. On the wing the defaults are the built-in lb scenarios of :mod:`cwstab.simulate.scenarios`,
unchanged; on any other plant they are :func:`plant_tables`: the same shapes, with torques as fractions of
τmax and times in units of the plant's own time scale :func:`time_scale`. Both sets are always known by
name (``--scenario step_50pct`` on the wing, ``--scenario step_15lb`` on a rig); only the default list
changes.

**The plant set** (``T`` = :func:`time_scale`, τmax = ``[wing] tau_max_Nm``), all ``torque_steps`` or a
``cosine_gust`` in N·m, i.e. plain ``[scenarios.NAME]`` tables:

=====================  =================================================================  ==========
name                   disturbance torque                                                 duration
=====================  =================================================================  ==========
``step_50pct``         0.5 τmax from t = T                                                6 T
``square_gust_50pct``  0.5 τmax on / off every 2.5 T from 1.5 T                           11.5 T
``wind_profile_pct``   0.25 → 0.7 → 0.1 → 0.45 → 0 τmax at 0.5, 2.5, 4.5, 6, 7.5 T        9.5 T
``cosine_gust_50pct``  1 − cos bump to 0.5 τmax over 0.6 T from T                         5 T
``step_90pct``         0.9 τmax from t = T (the limit binds)                              6 T
``step_50pct_faults``  ``step_50pct`` with a NaN burst of 0.1 T at 1.2 T, a 1e30 spike    6 T
                       at 2 T on the roll reading
=====================  =================================================================  ==========

With ``T = 10 s`` and τmax = 800 N·m this is the wing's layout (a step at 10 s in 60 s, the square gust
every 25 s from 15 s, the profile's change times, a 6 s gust from 10 s): the lb set is the plant set of
the wing with the paper's weights in place of the fractions.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from cwstab.model import NOMINAL_B, NOMINAL_J, NOMINAL_K, NOMINAL_TD

if TYPE_CHECKING:
    from cwstab.model import RollModel

PAPER_WING_TOLERANCE = 0.30
"""Largest relative difference of J, K, B and Td + Tm from the paper's wing for a model to be the wing."""
DELAY_PERIODS = 10.0
"""The time scale is at least this many effective delays (no controller settles faster than a few delays)."""
PLANT_SET = (
    "step_50pct",
    "square_gust_50pct",
    "wind_profile_pct",
    "cosine_gust_50pct",
    "step_90pct",
    "step_50pct_faults",
)
"""The names of :func:`plant_tables`, in report order (they do not depend on the model)."""
SWEEP_SET = ("step_50pct", "step_90pct", "cosine_gust_50pct")
"""The sweep's default scenarios on a plant that is not the wing (the wing's: step_15lb, step_30lb, turbulence)."""
WING_SWEEP_SET = ("step_15lb", "step_30lb", "turbulence")
"""The sweep's default scenarios on the paper's wing."""
LIMIT_SET = ("step_50pct", "step_90pct")
"""``cwstab limit``'s default scenarios on a plant that is not the wing."""
WING_LIMIT_SET = ("step_15lb", "step_25lb", "step_30lb")
"""``cwstab limit``'s default scenarios on the paper's wing."""
PIL_SET = ("step_50pct", "step_90pct", "step_50pct_faults")
"""The PIL suite on a plant that is not the wing (the wing's: step_15lb, step_30lb, step_15lb_faults)."""
WING_PIL_SET = ("step_15lb", "step_30lb", "step_15lb_faults")
"""The PIL suite on the paper's wing."""
STEP = "step_50pct"
"""The plant set's reference step (the report's verdict line; the wing's is step_15lb)."""
WING_STEP = "step_15lb"


def is_paper_wing(model: RollModel | None) -> bool:
    """Whether ``model`` is the paper's wing (see the module docstring); ``None`` is the nominal wing."""
    if model is None:
        return True
    Td = model.Td if model.Td is not None else NOMINAL_TD
    pairs = ((model.J, NOMINAL_J), (model.K, NOMINAL_K), (model.B, NOMINAL_B), (Td + model.Tm, NOMINAL_TD))
    return all(abs(v / ref - 1.0) <= PAPER_WING_TOLERANCE + 1e-12 for v, ref in pairs)  # ±30 % inclusive


def time_scale(model: RollModel) -> float:
    """The plant's time scale T, s (2 significant digits): the larger of its period and 10 effective delays.

    The period is 2π√(J/K) for a stiff plant (K > 0), 2π·J/B for an integrating one with damping, and
    only the delay term counts otherwise (1 s when that is 0 too). The wing: max(3.1 s, 10 s) = 10 s; the
    tabletop rig of tests/data/rig (J 0.02, K 0.09, Td 46 ms): max(2.96 s, 0.46 s) → 3.0 s.
    """
    Td = (model.Td if model.Td is not None else 0.0) + model.Tm
    cands = [DELAY_PERIODS * Td]
    if model.K > 0:
        cands.append(2.0 * math.pi * math.sqrt(model.J / model.K))
    elif model.B > 0:
        cands.append(2.0 * math.pi * model.J / model.B)
    T = max(cands)
    return float(f"{T:.2g}") if T > 0 else 1.0


def _r(x: float) -> float:
    """Times and torques written with 6 significant digits (readable tables, exact in the file)."""
    return float(f"{x:.6g}")


def plant_tables(model: RollModel, tau_max: float) -> dict[str, dict[str, Any]]:
    """The τmax-relative default scenarios of ``model`` as ``[scenarios.NAME]`` tables, in report order.

    Parameters
    ----------
    model : RollModel
        The design model (its time scale sets the times).
    tau_max : float
        Motor torque limit τmax, N·m (the torques are fractions of it).
    """
    T = time_scale(model)

    def t(*k: float) -> list[float]:
        return [_r(x * T) for x in k]

    def tq(*f: float) -> list[float]:
        return [_r(x * tau_max) for x in f]

    T_txt, tm = f"T = {T:g} s", f"{tau_max:g} N·m"
    step = {"kind": "torque_steps", "duration_s": _r(6 * T), "times_s": t(1.0), "torques_Nm": tq(0.5)}
    return {
        "step_50pct": {**step, "description": f"0.5 τmax = {tq(0.5)[0]:g} N·m from t = {T:g} s ({T_txt})"},
        "square_gust_50pct": {
            "kind": "torque_steps",
            "duration_s": _r(11.5 * T),
            "times_s": t(1.5, 4.0, 6.5, 9.0),
            "torques_Nm": tq(0.5, 0.0, 0.5, 0.0),
            "description": f"0.5 τmax on/off every {_r(2.5 * T):g} s from t = {_r(1.5 * T):g} s ({T_txt})",
        },
        "wind_profile_pct": {
            "kind": "torque_steps",
            "duration_s": _r(9.5 * T),
            "times_s": t(0.5, 2.5, 4.5, 6.0, 7.5),
            "torques_Nm": tq(0.25, 0.7, 0.1, 0.45, 0.0),
            "description": f"wind-like torque 25 → 70 → 10 → 45 → 0 % of τmax = {tm}, sudden changes ({T_txt})",
        },
        "cosine_gust_50pct": {
            "kind": "cosine_gust",
            "duration_s": _r(5 * T),
            "start_s": _r(T),
            "length_s": _r(0.6 * T),
            "peak_Nm": tq(0.5)[0],
            "description": f"1 − cos torque gust to 0.5 τmax over {_r(0.6 * T):g} s from t = {T:g} s ({T_txt})",
        },
        "step_90pct": {
            **step,
            "torques_Nm": tq(0.9),
            "description": f"0.9 τmax = {tq(0.9)[0]:g} N·m from t = {T:g} s: the torque limit binds ({T_txt})",
        },
        "step_50pct_faults": {
            **step,
            "sensor": {
                "nan_bursts": {"times_s": t(1.2), "durations_s": t(0.1)},
                "spikes": {"times_s": t(2.0), "values_rad": [1e30]},
            },
            "description": (
                f"step_50pct with a faulty sensor: NaN for {_r(0.1 * T):g} s from t = {_r(1.2 * T):g} s and a "
                f"1e30 rad spike at t = {_r(2 * T):g} s"
            ),
        },
    }


def sweep_names(names: tuple[str, ...], model: RollModel | None) -> tuple[str, ...]:
    """The sweep's scenario names: the unchanged default list (the wing's) becomes :data:`SWEEP_SET` on a model
    that is not the paper's wing; any other list is kept."""
    return SWEEP_SET if names == WING_SWEEP_SET and not is_paper_wing(model) else names


def default_set(model: RollModel | None, wing: tuple[str, ...], plant: tuple[str, ...]) -> tuple[str, ...]:
    """``wing`` on the paper's wing (or no model), ``plant`` on any other plant."""
    return wing if is_paper_wing(model) else plant

"""The search space of ``cwstab tune``: which design settings are searched, over which ranges.

A parameter is one optuna distribution plus where its value goes in :class:`cwstab.config.Settings`.
:func:`search_space` builds them from ``[tune]``; :func:`apply_params` turns a trial's parameters into
the settings of a design (and is what the chosen design's config TOML is written from).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from cwstab.config import Settings, TuneSettings
from cwstab.errors import ConfigError
from cwstab.estimators.registry import STRUCTURE_NAMES, rate_structure, structure


@dataclass(frozen=True)
class Param:
    """One searched parameter.

    Attributes
    ----------
    name : str
        Parameter name in the study (and the column of pareto.csv).
    low, high : float
        Range (``low == high``: fixed, not searched).
    log : bool
        Searched on a log scale.
    integer : bool
        Integer-valued.
    observer : str or None
        Only searched when the trial's observer is this one (``"place"``/``"kalman"``), else always.
    disturbance : str or None
        Only searched when the trial's wind model is this one (``"ramp"``), else always.
    """

    name: str
    low: float
    high: float
    log: bool = False
    integer: bool = False
    observer: str | None = None
    disturbance: str | None = None

    @property
    def fixed(self) -> bool:
        """True when the range is a single value."""
        return self.low == self.high


def _range(name: str, values: tuple[float, ...], *, log: bool, positive: bool) -> tuple[float, float] | None:
    if len(values) == 0:
        return None
    if len(values) > 2:
        raise ConfigError(f"tune.{name}: expected [low, high], one value, or [] (got {len(values)} values)")
    low, high = float(values[0]), float(values[-1])
    if low > high:
        raise ConfigError(f"tune.{name}: expected low <= high, got [{low:g}, {high:g}]")
    if (log or positive) and low <= 0.0:
        raise ConfigError(f"tune.{name}: expected values > 0, got {low:g}")
    if low < 0.0:
        raise ConfigError(f"tune.{name}: expected values >= 0, got {low:g}")
    return low, high


def search_space(tune: TuneSettings) -> tuple[Param, ...]:
    """The parameters ``[tune]`` asks to search, fixed ones included.

    Raises
    ------
    ConfigError
        A malformed range, or nothing to search at all (every range empty or a single value).
    """
    out: list[Param] = []
    spec: list[tuple[str, tuple[float, ...], bool, bool, bool, str | None]] = [
        ("Np", tune.Np, False, True, True, None),
        ("q_theta", tune.q_theta, True, False, True, None),
        ("r_torque", tune.r_torque, True, False, True, None),
        ("terminal_weight", tune.terminal_weight, True, False, True, None),
        ("wind_filter_tau_s", tune.wind_filter_tau_s, False, False, False, None),
    ]
    if tune.observer in ("place", "both"):
        spec += [(f"pole_{i}", tune.poles, False, False, False, "place") for i in (1, 2, 3)]
    if tune.observer in ("kalman", "both"):
        spec += [
            ("kalman_q_tau", tune.kalman_q_tau, True, False, True, "kalman"),
            ("kalman_r", tune.kalman_r, True, False, True, "kalman"),
        ]
    rate = rate_structure().name  # the structure whose torque rate (rate_tau_s, 4th pole, Q_rate) is tuned
    ramp = tune.disturbance in (rate, "both")
    ramp_names = {"pole_4", "rate_tau_s", "kalman_q_rate"}
    if ramp:
        spec.append(("rate_tau_s", tune.rate_tau_s, True, False, True, None))
        if tune.observer in ("place", "both"):
            spec.append(("pole_4", tune.poles, False, False, False, "place"))
        if tune.observer in ("kalman", "both"):
            spec.append(("kalman_q_rate", tune.kalman_q_rate, True, False, True, "kalman"))
    for name, values, log, integer, positive, obs in spec:
        src = "poles" if name.startswith("pole_") else name
        rng = _range(src, values, log=log, positive=positive)
        if rng is None:
            continue
        if src == "poles" and rng[1] >= 1.0:
            raise ConfigError(f"tune.poles: every pole must lie inside the unit disc, got {rng[1]:g}")
        if integer and (rng[0] < 1 or rng[0] != int(rng[0]) or rng[1] != int(rng[1])):
            raise ConfigError(f"tune.{name}: expected whole numbers >= 1, got [{rng[0]:g}, {rng[1]:g}]")
        dist = rate if name in ramp_names else None
        out.append(Param(name, rng[0], rng[1], log=log, integer=integer, observer=obs, disturbance=dist))
    searched = [p for p in out if not p.fixed]
    if not searched and tune.observer != "both" and tune.disturbance != "both":
        raise ConfigError("tune: the search space is empty (every [tune] range is [] or a single value)")
    return tuple(out)


def suggest(trial: Any, space: tuple[Param, ...], tune: TuneSettings) -> dict[str, float | str]:
    """Ask an optuna trial for every searched parameter; the fixed ones are returned as they are."""
    params: dict[str, float | str] = {}
    if tune.observer == "both":
        params["observer"] = trial.suggest_categorical("observer", ["place", "kalman"])
    else:
        params["observer"] = tune.observer
    if tune.disturbance == "both":
        # the structures this space has a search for: the paper's and the ramp (its 4th pole, rate_tau_s, Q_rate);
        # another registered structure is tuned by naming it (its poles and settings as configured)
        tuned = [STRUCTURE_NAMES[0], rate_structure().name]
        params["disturbance"] = trial.suggest_categorical("disturbance", tuned)
    else:
        params["disturbance"] = tune.disturbance
    for p in space:
        if p.observer is not None and p.observer != params["observer"]:
            continue
        if p.disturbance is not None and p.disturbance != params["disturbance"]:
            continue
        if p.fixed:
            params[p.name] = int(p.low) if p.integer else p.low
        elif p.integer:
            params[p.name] = trial.suggest_int(p.name, int(p.low), int(p.high), log=p.log)
        else:
            params[p.name] = trial.suggest_float(p.name, p.low, p.high, log=p.log)
    return params


def apply_params(base: Settings, params: Mapping[str, float | str]) -> Settings:
    """``base`` with a trial's parameters in ``[mpc]`` and ``[observer]``."""
    mpc = dataclasses.replace(
        base.mpc,
        Np=int(params.get("Np", base.mpc.Np)),
        q_theta=float(params.get("q_theta", base.mpc.q_theta)),
        r_torque=float(params.get("r_torque", base.mpc.r_torque)),
        terminal_weight=float(params.get("terminal_weight", base.mpc.terminal_weight)),
    )
    obs = base.observer
    method = str(params.get("observer", obs.method))
    disturbance = str(params.get("disturbance", obs.disturbance))
    n = structure(disturbance).n_states
    poles = obs.poles
    if method == "place" and all(f"pole_{i}" in params for i in range(1, n + 1)):
        poles = tuple(complex(float(params[f"pole_{i}"])) for i in range(1, n + 1))
    Q = obs.Q
    if "kalman_q_tau" in params:
        Q = (*obs.Q[:2], float(params["kalman_q_tau"]), *obs.Q[3:])
    if n == 4 and "kalman_q_rate" in params:
        Q = (*Q[:3], float(params["kalman_q_rate"]))
    observer = dataclasses.replace(
        obs,
        method=method,
        poles=poles,
        Q=Q,
        R=float(params.get("kalman_r", obs.R)),
        wind_filter_tau_s=float(params.get("wind_filter_tau_s", obs.wind_filter_tau_s)),
        disturbance=disturbance,
        rate_tau_s=float(params.get("rate_tau_s", obs.rate_tau_s)),
    )
    return dataclasses.replace(base, mpc=mpc, observer=observer)


def default_params(base: Settings, space: tuple[Param, ...], tune: TuneSettings) -> dict[str, float | str]:
    """The parameters of ``base`` itself (enqueued as the first trial: the design to beat), clipped to the ranges."""
    obs, mpc = base.observer, base.mpc
    values: dict[str, float] = {
        "Np": mpc.Np,
        "q_theta": mpc.q_theta,
        "r_torque": mpc.r_torque,
        "terminal_weight": mpc.terminal_weight,
        "wind_filter_tau_s": obs.wind_filter_tau_s,
        "kalman_q_tau": obs.Q[2],
        "kalman_r": obs.R,
        "rate_tau_s": obs.rate_tau_s,
    }
    if len(obs.Q) > 3:
        values["kalman_q_rate"] = obs.Q[3]
    if obs.method == "place" and len(obs.poles) in (3, 4) and all(abs(complex(z).imag) == 0 for z in obs.poles):
        for i, z in enumerate(sorted(complex(z).real for z in obs.poles), start=1):
            values[f"pole_{i}"] = z
    method = obs.method if tune.observer == "both" else tune.observer
    dist = obs.disturbance if tune.disturbance == "both" else tune.disturbance
    out: dict[str, float | str] = {"observer": method} if tune.observer == "both" else {}
    if tune.disturbance == "both":
        out["disturbance"] = dist
    for p in space:
        if p.fixed or p.name not in values or (p.observer is not None and p.observer != method):
            continue
        if p.disturbance is not None and p.disturbance != dist:
            continue
        v = min(max(float(values[p.name]), p.low), p.high)
        out[p.name] = round(v) if p.integer else v
    return out

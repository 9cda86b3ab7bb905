"""The search space of ``cwstab tune``: which design settings are searched, over which ranges.

A parameter is one optuna distribution plus where its value goes in :class:`cwstab.config.Settings`.
:func:`search_space` builds them from ``[tune]``; :func:`apply_params` turns a trial's parameters into
the settings of a design (and is what the chosen design's config TOML is written from).

The wind-torque structures are asked, never named (issue 18; docs/tune.md, "What is searched per structure"):
for each structure a trial may use (:func:`tuned_structures`), its spec
(:class:`cwstab.estimators.spec.DisturbanceStructure`) gives its extra poles ``pole_4 … pole_n``, one Kalman Q
entry per wind state after the torque (``kalman_q_<state name>``) and its own ``[observer]`` settings (their
registry :class:`cwstab.registry.Param` gives the range, :func:`param_range`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from cwstab.config import ObserverSettings, Settings, TuneSettings
from cwstab.errors import ConfigError
from cwstab.estimators import registry as structures
from cwstab.estimators.spec import DisturbanceStructure
from cwstab.registry import Param as Declared
from cwstab.registry import structure_params

PARAM_SPAN = 3.0
"""A structure setting without a ``[tune]`` range of its own is searched over [value/3, value×3] (log)."""
Q_RANGES = {"N*m": "kalman_q_tau", "N*m/s": "kalman_q_rate"}
"""The ``[tune]`` range a wind state's Kalman Q entry is searched over, by the state's unit (its Q is the square)."""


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
    structures : tuple of str
        Only searched when the trial's wind model is one of these (``("ramp", "gust")`` for ``pole_4``); empty:
        always.
    """

    name: str
    low: float
    high: float
    log: bool = False
    integer: bool = False
    observer: str | None = None
    structures: tuple[str, ...] = ()

    @property
    def fixed(self) -> bool:
        """True when the range is a single value."""
        return self.low == self.high

    @property
    def disturbance(self) -> str | None:
        """The one wind model it is searched with (None: always, or with more than one: :attr:`structures`)."""
        return self.structures[0] if len(self.structures) == 1 else None

    def searched_with(self, observer: str, disturbance: str) -> bool:
        """Whether a trial of this observer and wind model has it."""
        return (self.observer is None or self.observer == observer) and (
            not self.structures or disturbance in self.structures
        )


def tuned_structures(tune: TuneSettings) -> tuple[DisturbanceStructure, ...]:
    """The wind-torque structures a trial may use: the one ``[tune] disturbance`` names, ``"any"``: every
    registered one, ``"both"``: the paper's (the first) and the one reading ``rate_tau_s`` (the ramp)."""
    if tune.disturbance == "any":
        return structures.STRUCTURES
    if tune.disturbance == "both":
        return (structures.STRUCTURES[0], structures.rate_structure())
    return (structures.structure(tune.disturbance),)


def param_range(p: Declared, tune: TuneSettings, obs: ObserverSettings | None = None) -> tuple[float, ...]:
    """The range a structure's own setting ``p`` is searched over (log).

    Its ``[tune]`` range when ``[tune]`` has a key of its name (``rate_tau_s``, plant-scaled by
    :mod:`cwstab.tune.scale`); else [v/3, v×3] clipped to the declared [low, high], ``v`` the design's value
    (``obs``, whose default is plant-scaled by ``per_T``) or, without ``obs``, the declared default (the wing's).
    """
    own = {f.name for f in dataclasses.fields(TuneSettings)}
    if p.name in own:
        rng: tuple[float, ...] = getattr(tune, p.name)
        return rng
    v = obs.param(p.name) if obs is not None else p.default
    return (min(max(v / PARAM_SPAN, p.low), p.high), min(max(v * PARAM_SPAN, p.low), p.high))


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


_Entry = tuple[str, str, tuple[float, ...], bool, bool, bool, "str | None"]
"""(name, [tune] key of its range, range, log, integer, positive, observer)."""


def _structure_entries(
    tune: TuneSettings, obs: ObserverSettings | None
) -> tuple[list[_Entry], dict[str, tuple[str, ...]]]:
    """Each tuned structure's own parameters, extra poles and Kalman Q entries (each name once, in the order of
    the structures), and the structures each name belongs to."""
    place, kalman = tune.observer in ("place", "both"), tune.observer in ("kalman", "both")
    declared = {p.name: p for p in structure_params()}
    entries: list[_Entry] = []
    owners: dict[str, tuple[str, ...]] = {}

    def add(entry: _Entry, owner: str) -> None:
        if entry[0] not in owners:
            entries.append(entry)
        owners[entry[0]] = (*owners.get(entry[0], ()), owner)

    for s in tuned_structures(tune):
        for name in s.params:
            src = name if name in {f.name for f in dataclasses.fields(TuneSettings)} else f"observer.{name}"
            add((name, src, param_range(declared[name], tune, obs), True, False, True, None), s.name)
        if place:
            for i in range(4, s.n_states + 1):
                add((f"pole_{i}", "poles", tune.poles, False, False, False, "place"), s.name)
        if kalman:
            for w in s.states:
                key = Q_RANGES.get(w.unit)
                if key is None:
                    raise ConfigError(
                        f"tune.observer: the {s.name} wind model's state {w.name} ({w.unit}) has no Kalman Q range "
                        f'(one for the units {", ".join(Q_RANGES)}); tune it with observer = "place"'
                    )
                add((f"kalman_q_{w.name}", key, getattr(tune, key), True, False, True, "kalman"), s.name)
    return entries, owners


def search_space(tune: TuneSettings, obs: ObserverSettings | None = None) -> tuple[Param, ...]:
    """The parameters ``[tune]`` asks to search, fixed ones included.

    ``obs``: the design's observer settings (the value a structure setting without a ``[tune]`` range of its own
    is searched around, :func:`param_range`; None: its declared default).

    Raises
    ------
    ConfigError
        A malformed range, or nothing to search at all (every range empty or a single value).
    """
    out: list[Param] = []
    spec: list[_Entry] = [
        ("Np", "Np", tune.Np, False, True, True, None),
        ("q_theta", "q_theta", tune.q_theta, True, False, True, None),
        ("r_torque", "r_torque", tune.r_torque, True, False, True, None),
        ("terminal_weight", "terminal_weight", tune.terminal_weight, True, False, True, None),
        ("wind_filter_tau_s", "wind_filter_tau_s", tune.wind_filter_tau_s, False, False, False, None),
    ]
    if tune.observer in ("place", "both"):
        spec += [(f"pole_{i}", "poles", tune.poles, False, False, False, "place") for i in (1, 2, 3)]
    if tune.observer in ("kalman", "both"):
        spec += [
            ("kalman_q_tau", "kalman_q_tau", tune.kalman_q_tau, True, False, True, "kalman"),
            ("kalman_r", "kalman_r", tune.kalman_r, True, False, True, "kalman"),
        ]
    extra, owners = _structure_entries(tune, obs)
    choice = len(tuned_structures(tune)) > 1
    for name, src, values, log, integer, positive, observer in (*spec, *extra):
        rng = _range(src, values, log=log, positive=positive)
        if rng is None:
            continue
        if src == "poles" and rng[1] >= 1.0:
            raise ConfigError(f"tune.poles: every pole must lie inside the unit disc, got {rng[1]:g}")
        if integer and (rng[0] < 1 or rng[0] != int(rng[0]) or rng[1] != int(rng[1])):
            raise ConfigError(f"tune.{name}: expected whole numbers >= 1, got [{rng[0]:g}, {rng[1]:g}]")
        out.append(Param(name, rng[0], rng[1], log=log, integer=integer, observer=observer,
                         structures=owners.get(name, ())))  # fmt: skip
    searched = [p for p in out if not p.fixed]
    if not searched and tune.observer != "both" and not choice:
        raise ConfigError("tune: the search space is empty (every [tune] range is [] or a single value)")
    return tuple(out)


def suggest(trial: Any, space: tuple[Param, ...], tune: TuneSettings) -> dict[str, float | str]:
    """Ask an optuna trial for every searched parameter; the fixed ones are returned as they are."""
    params: dict[str, float | str] = {}
    if tune.observer == "both":
        params["observer"] = trial.suggest_categorical("observer", ["place", "kalman"])
    else:
        params["observer"] = tune.observer
    tuned = [s.name for s in tuned_structures(tune)]
    if len(tuned) > 1:
        params["disturbance"] = trial.suggest_categorical("disturbance", tuned)
    else:
        params["disturbance"] = tune.disturbance
    for p in space:
        if not p.searched_with(str(params["observer"]), str(params["disturbance"])):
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
    spec = structures.structure(disturbance)
    n = spec.n_states
    poles = obs.poles
    if method == "place" and all(f"pole_{i}" in params for i in range(1, n + 1)):
        poles = tuple(complex(float(params[f"pole_{i}"])) for i in range(1, n + 1))
    Q = obs.Q
    if "kalman_q_tau" in params:
        Q = (*obs.Q[:2], float(params["kalman_q_tau"]), *obs.Q[3:])
    wind = [f"kalman_q_{w.name}" for w in spec.states]
    if wind and all(k in params for k in wind):
        Q = (*Q[:3], *(float(params[k]) for k in wind))
    own = {k: float(params[k]) for k in spec.params if k in params}
    observer = obs.updated(
        method=method,
        poles=poles,
        Q=Q,
        R=float(params.get("kalman_r", obs.R)),
        wind_filter_tau_s=float(params.get("wind_filter_tau_s", obs.wind_filter_tau_s)),
        disturbance=disturbance,
        **own,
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
    }
    for d in structure_params():
        values[d.name] = obs.param(d.name)
    for s in structures.STRUCTURES:  # a wind state's Q: the base's entry at its place, whichever structure it has
        for i, w in enumerate(s.states):
            if len(obs.Q) > 3 + i:
                values.setdefault(f"kalman_q_{w.name}", obs.Q[3 + i])
    if obs.method == "place" and len(obs.poles) >= 3 and all(abs(complex(z).imag) == 0 for z in obs.poles):
        for i, z in enumerate(sorted(complex(z).real for z in obs.poles), start=1):
            values[f"pole_{i}"] = z
    tuned = [s.name for s in tuned_structures(tune)]
    method = obs.method if tune.observer == "both" else tune.observer
    dist = (obs.disturbance if obs.disturbance in tuned else tuned[0]) if len(tuned) > 1 else tune.disturbance
    out: dict[str, float | str] = {"observer": method} if tune.observer == "both" else {}
    if len(tuned) > 1:
        out["disturbance"] = dist
    for p in space:
        if p.fixed or p.name not in values or not p.searched_with(method, dist):
            continue
        v = min(max(float(values[p.name]), p.low), p.high)
        out[p.name] = round(v) if p.integer else v
    return out

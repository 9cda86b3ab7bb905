"""Design defaults that scale with the plant: every scaled setting as a rule of the model, τmax and the noise σ.

A setting of :data:`cwstab.config.scale.SCALED_KEYS` that a config file does not set is *scaled*:
:func:`cwstab.config.load_settings` lists it in :attr:`Settings.scaled`, and :func:`apply_defaults` (the
design step calls it with the model) replaces it by its rule's value. An explicit value always wins;
``Settings()`` built in code is the paper's wing, explicit. Every rule is the wing's value times a power of
a ratio of plant scales (:class:`PlantScales`) that are exactly 1 near the wing, so on the paper's wing and
on a model near it (the identified wing: ±41 % in the time scale, ±12 % in θs and J) each rule gives the
wing's value bit for bit: Ts 0.1 s, poles 0.65/0.7/0.75, r_torque 1, PID 3200/1200/700, and so on
(docs/design.md, "Defaults that scale with the plant").

The scales:

* the time scale ``T``: the plant's fastest own time constant, ``min(1/ωn, J/B)``, ``2·Td`` for a pure inertia;
  snapped to the 1-2-5 series times the wing's 0.5 s, so the sample time ``Ts = T/5`` is a round rate (a delay
  beyond :data:`cwstab.ranges.MAX_DELAY_SAMPLES` samples of it, 10 T, is refused there, naming ``mpc.Ts``);
  ``T/10`` with a faster observer on a plant with a short delay and a quiet sensor, a slower observer at T/5
  on one with a short delay and a noisy sensor (:func:`loop_speed`, from the dimensionless ``Td/T`` and
  ``σ/(τmax·T²/J)``: 1 and T/5 on the wing); ``T/40`` with its own observer poles, weight and horizon on a
  short-delay plant with a very quiet sensor (:func:`very_quiet`: the rig);
* the angle scale ``θs``: the static deflection ``τmax/K``, or ``τmax·T²/J`` for an integrating plant
  (``K·T² < 0.1·J``: the angle the full torque moves the inertia in one time scale); taken as the wing's
  800/25489 rad within ±12 % of it (:func:`snap_near`);
* the inertia ``J``, taken as the wing's 6374.5 kg·m² within ±12 % of it (the PID rule);
* τmax (N·m) and the IMU σ (rad, ``[noise] imu_sigma_deg``) as given (not snapped: they are settings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from cwstab.config import ObserverSettings, Settings
from cwstab.design.review_grid import GRID_FACTORS_WING as GRID_FACTORS_WING  # re-exported: the review grid
from cwstab.design.review_grid import GRID_MIN_HALF as GRID_MIN_HALF
from cwstab.design.review_grid import GRID_STEPS as GRID_STEPS
from cwstab.design.review_grid import GRID_TD_FRAC as GRID_TD_FRAC
from cwstab.design.review_grid import GridSpec as GridSpec
from cwstab.design.review_grid import review_grid as review_grid
from cwstab.errors import ConfigError, CwstabError
from cwstab.model import NOMINAL_J, NOMINAL_K, RollModel
from cwstab.registry import DISTURBANCE_MODELS, structure_params

T_REF = 0.5
"""The wing's time scale, s (1/ωn = 0.50009 s, snapped)."""
TS_REF = 0.1
"""The wing's sample time, s (the paper's 10 Hz)."""
TAU_REF = 800.0
"""The wing's τmax, N·m."""
THETA_REF = TAU_REF / NOMINAL_K
"""The wing's angle scale, rad (its static deflection τmax/K = 0.0314 rad)."""
ARM_REF = 5.5
"""The wing's arm (half span), m: the settling band's floor is a tip displacement, 1 mm on the wing."""
SIGMA_REF = math.radians(0.1)
"""The wing's IMU σ, rad (0.1°)."""
INTEGRATING = 0.1
"""A plant with ``K·T² < INTEGRATING·J`` is integrating on its time scale (the angle scale is τmax·T²/J)."""
NOISE_FREE_SIGMA = 1e-3
"""A noise-free sensor (σ = 0) is designed as one with σ = this fraction of the angle scale (the Kalman R)."""
S_MIN, S_MAX = 1e-3, 100.0
"""The time ratio T/T_REF is kept within these (T in [0.5 ms, 50 s], Ts = T/5 in mpc.Ts's range [1e-4, 10] s):
a plant faster or slower than that is then refused by :mod:`cwstab.ranges` with the reason."""
DELAY_SHORT = 0.5
"""A plant whose delay ratio ``Td/T`` is below this is *short-delay* (the wing's is 2): sampled at ``Ts = T/10``
instead of T/5, so that its loop, no longer waiting for a long delay, gets twice the samples per time scale."""
SPEED_MAX = 1.4
"""The observer poles' and the wind filter's speed-up on a short-delay plant (``Td/T <= DELAY_FULL``): the
continuous-time poles ×1.4, the filter's time constant /1.4. The rig's upper gain margin is then 2.05 (×1.5:
2.02, 0.1 s faster; ×2: 1.91, below the review's 2): faster costs the margin (docs/design.md)."""
DELAY_FULL, DELAY_NONE = 0.25, 1.0
"""The speed-up is ``SPEED_MAX`` for ``Td/T <= DELAY_FULL``, 1 for ``Td/T >= DELAY_NONE`` (the wing and every
plant within its 1-2-5 bin: exactly the wing's values), linear in ``Td/T`` between."""


NOISE_FULL, NOISE_NONE = 0.005, 0.01
"""The speed-up also needs a quiet sensor: full for a noise ratio ``σ/(τmax·T²/J) <= NOISE_FULL``, none from
``NOISE_NONE``, linear between. The ratio is the IMU σ against the angle the full torque moves the inertia in
one time scale."""
SPEED_MIN = 0.7
"""The observer's and the wind filter's slow-down on a short-delay plant with a noisy sensor (noise ratio
``>= NOISE_SLOW``): the continuous-time poles ×0.7, the filter's time constant /0.7. On the Silverbox (noise
ratio 0.014) the wing's speed turns the IMU noise into true-angle jitter at the edge of the settling band: its
50 % τmax step settled in 0.115 / 0.0135 / 0.1415 s on noise seeds 0 / 1 / 2; ×0.7 settles in 0.019 / 0.0165 /
0.017 s, upper gain margin 2.19 → 2.69, chatter halved (×0.8: 0.015 s on seed 0; ×0.6: 0.0205 s; docs/design.md)."""
NOISE_SLOW = 0.0125
"""The slow-down is none up to ``NOISE_NONE``, full (:data:`SPEED_MIN`) from this noise ratio, linear between."""


NOISE_QUIET = 0.0035
"""A short-delay plant (``Td/T <= DELAY_FULL``) with a noise ratio at most this is *very quiet*: its loop is
sampled at ``Ts = T/40`` with the observer poles :data:`QUIET_POLES`, no wind filter, the angle weight
×:data:`QUIET_Q` and a horizon of :data:`QUIET_NP` samples (1.5 T). On the identified rig (noise ratio 0.0028)
its 50 % τmax step settles in 1.2375 s on noise seeds 0, 1 and 2 (2.48× the oracle; the speed-up alone at T/10:
1.85 s), upper gain margin 2.09, and as fast with σ ×1.3 (noise ratio 0.0036); at T/20 the same poles settled
in 1.225 / 1.275 / 1.25 s (GM 2.01) and no longer settled with σ ×1.1 on seed 0 (docs/design.md). EMPS (noise
ratio 0.0044) keeps the speed-up."""
QUIET_POLES = (6.0, 6.0, 2.6)
"""The very quiet plant's continuous-time observer poles, × 1/T (the speed-up's ×1.4: 3.0, 2.5, 2.0)."""
QUIET_Q = 2.4
"""The very quiet plant's angle weight, × the scaled ``mpc.q_theta``."""
QUIET_PER_T = 40
"""The very quiet plant's samples per time scale (Ts = T/40: the rig's 46 ms delay is 3.7 samples of 12.5 ms)."""
QUIET_NP = 60
"""The very quiet plant's horizon, samples past the delay (1.5 T at T/40; the wing's 30 elsewhere)."""
TS_MIN = 1e-4
"""``mpc.Ts``'s lower bound, s: a plant whose T/40 is shorter keeps the speed-up's T/10 (a noise-free Silverbox)."""


def very_quiet(delay_ratio: float, noise_ratio: float) -> bool:
    """True for a plant with a short delay (``Td/T <= DELAY_FULL``) and a very quiet sensor
    (``σ/(τmax·T²/J) <= NOISE_QUIET``): :data:`NOISE_QUIET`'s faster loop at T/40."""
    return delay_ratio <= DELAY_FULL and noise_ratio <= NOISE_QUIET


def _ramp(x: float, full: float, none: float) -> float:
    """1 for ``x <= full``, 0 for ``x >= none``, linear between."""
    return min(max((none - x) / (none - full), 0.0), 1.0)


def loop_speed(delay_ratio: float, noise_ratio: float) -> tuple[float, int]:
    """``(speed-up, T/Ts)`` for a delay ``delay_ratio`` = Td/T and a noise ``noise_ratio`` = σ/(τmax·T²/J).

    The wing's tuning is delay-limited (Td = 2 T); a plant with a short delay and a quiet sensor keeps the
    wing's weights but gets a faster observer and wind filter (×:data:`SPEED_MAX` at ``Td/T <= DELAY_FULL``
    and ``σ/(τmax·T²/J) <= NOISE_FULL``) and, with a delay below :data:`DELAY_SHORT` T, twice the sample
    rate (``Ts = T/10``); one with a short delay and a noisy sensor (``σ/(τmax·T²/J) >= NOISE_SLOW``) a
    slower one (×:data:`SPEED_MIN`, at T/5). A plant with ``Td/T >= DELAY_NONE`` (the wing) keeps the wing's
    speed whatever its noise. Both ratios are dimensionless: the rule is invariant to the units of time and
    torque.
    """
    short = _ramp(delay_ratio, DELAY_FULL, DELAY_NONE)
    quiet = _ramp(noise_ratio, NOISE_FULL, NOISE_NONE)
    noisy = 1.0 - _ramp(noise_ratio, NOISE_NONE, NOISE_SLOW)
    speed = 1.0 + short * ((SPEED_MAX - 1.0) * quiet - (1.0 - SPEED_MIN) * noisy)
    return speed, 10 if speed > 1.0 and delay_ratio < DELAY_SHORT else 5


def snap_125(ratio: float) -> float:
    """``ratio`` rounded (in log) to the 1-2-5 series (… 0.5, 1, 2, 5, 10 …); exactly 1.0 on [0.71, 1.41)."""
    k = math.floor(math.log10(ratio))
    m = ratio / 10.0**k if k >= 0 else ratio * 10.0 ** (-k)
    c = 1.0 if m < math.sqrt(2.0) else 2.0 if m < math.sqrt(10.0) else 5.0 if m < math.sqrt(50.0) else 10.0
    return c * 10.0**k if k >= 0 else c / 10.0 ** (-k)


NEAR_WING = 0.05
"""A ratio within ``10^±NEAR_WING`` (±12 %) of the wing's is the wing's (:func:`snap_near`)."""


def snap_near(ratio: float) -> float:
    """``ratio`` itself, or exactly 1.0 within ±12 % of 1 (a re-identified wing keeps the wing's values)."""
    return 1.0 if abs(math.log10(ratio)) < NEAR_WING else ratio


@dataclass(frozen=True)
class PlantScales:
    """The scales of one plant the default rules use (module docstring).

    Attributes
    ----------
    T_raw : float
        The plant's time scale before snapping, s.
    T_from : str
        Which time constant it is (``"1/ωn"``, ``"J/B"`` or ``"2·Td"``).
    s : float
        The snapped time ratio ``T / T_REF`` (1 on the wing).
    theta_raw : float
        The angle scale before snapping, rad.
    integrating : bool
        True when the angle scale is τmax·T²/J (``K·T² < 0.1·J``).
    r_theta : float
        The angle ratio ``θs / THETA_REF`` (1 within ±12 %, :func:`snap_near`).
    r_J : float
        The inertia ratio ``J / NOMINAL_J`` (1 within ±12 %).
    tau_max : float
        τmax, N·m.
    r_tau : float
        ``τmax / TAU_REF`` (not snapped).
    sigma : float
        The IMU σ, rad.
    r_sigma : float
        ``σ / SIGMA_REF``; for σ = 0, ``NOISE_FREE_SIGMA·θs / SIGMA_REF``.
    delay_ratio : float
        ``Td / T`` with the snapped T (2 on the wing; 0 without a delay).
    noise_ratio : float
        ``σ / (τmax·T²/J)``: the IMU σ against the angle the full torque moves the inertia in one T (0.056 on
        the wing).
    speed : float
        The observer's and the wind filter's speed factor (:func:`loop_speed`; 1 on the wing, < 1: slower).
    per_T : int
        Samples per time scale, ``T / Ts`` (5 on the wing, 10 on a short-delay plant, 40 on a very quiet one).
    quiet : bool
        The plant is very quiet (:func:`very_quiet`): T/40, the observer poles :data:`QUIET_POLES`, no wind
        filter, the angle weight ×:data:`QUIET_Q`, :data:`QUIET_NP` samples of horizon.
    """

    T_raw: float
    T_from: str
    s: float
    theta_raw: float
    integrating: bool
    r_theta: float
    r_J: float
    tau_max: float
    r_tau: float
    sigma: float
    r_sigma: float
    delay_ratio: float = 2.0
    noise_ratio: float = 0.056
    speed: float = 1.0
    per_T: int = 5
    quiet: bool = False

    @property
    def T(self) -> float:
        """The snapped time scale, s."""
        return T_REF * self.s

    @property
    def theta(self) -> float:
        """The snapped angle scale, rad."""
        return THETA_REF * self.r_theta


def plant_scales(model: RollModel, tau_max: float, sigma_rad: float) -> PlantScales:
    """The :class:`PlantScales` of ``model`` with actuator limit ``tau_max`` (N·m) and IMU σ ``sigma_rad`` (rad).

    Raises
    ------
    ConfigError
        The plant has no time scale (K = B = 0 and no delay): ``mpc.Ts`` must then be given.
    """
    cands: list[tuple[float, str]] = []
    if model.K > 0.0:
        cands.append((math.sqrt(model.J / model.K), "1/ωn"))
    if model.B > 0.0:
        cands.append((model.J / model.B, "J/B"))
    td = model.effective_delay if model.Td is not None else 0.0
    if cands:
        T_raw, T_from = min(cands)
    elif td > 0.0:
        T_raw, T_from = 2.0 * td, "2·Td"
    else:
        raise ConfigError("mpc.Ts: the model has no time scale (K = B = 0 and no delay); give mpc.Ts in a config")
    s = min(max(snap_125(T_raw / T_REF), S_MIN), S_MAX)
    T = T_REF * s
    integrating = model.K * T * T < INTEGRATING * model.J
    theta_raw = tau_max * T * T / model.J if integrating else tau_max / model.K
    r_theta = snap_near(theta_raw / THETA_REF)
    r_sigma = sigma_rad / SIGMA_REF if sigma_rad > 0.0 else NOISE_FREE_SIGMA * THETA_REF * r_theta / SIGMA_REF
    noise_ratio = sigma_rad * model.J / (tau_max * T * T)
    speed, per_T = loop_speed(td / T, noise_ratio)
    quiet = very_quiet(td / T, noise_ratio) and T / QUIET_PER_T >= TS_MIN
    return PlantScales(
        T_raw=T_raw,
        T_from=T_from,
        s=s,
        theta_raw=theta_raw,
        integrating=integrating,
        r_theta=r_theta,
        r_J=snap_near(model.J / NOMINAL_J),
        tau_max=tau_max,
        r_tau=tau_max / TAU_REF,
        sigma=sigma_rad,
        r_sigma=r_sigma,
        delay_ratio=td / T,
        noise_ratio=noise_ratio,
        speed=speed,
        per_T=QUIET_PER_T if quiet else per_T,
        quiet=quiet,
    )


@dataclass(frozen=True)
class ScaledDefault:
    """One resolved default: its setting, value, unit and the rule it came from."""

    key: str
    value: Any
    unit: str
    rule: str


def resolve_defaults(
    model: RollModel, tau_max: float, sigma_rad: float, Ts: float | None = None
) -> tuple[PlantScales, tuple[ScaledDefault, ...]]:
    """Every default of :data:`SCALED_KEYS` for ``model``, τmax ``tau_max`` (N·m) and IMU σ ``sigma_rad`` (rad).

    Parameters
    ----------
    model : RollModel
        The design model (its Td, with a motor lag folded in, sets the delay's share of the time scale).
    tau_max : float
        Actuator limit, N·m.
    sigma_rad : float
        IMU noise σ the design uses (``[noise] imu_sigma_deg``), rad.
    Ts : float, optional
        An explicit ``mpc.Ts``, s: the continuous-time rules (poles) are discretised at it; default the scaled Ts.

    Returns
    -------
    scales : PlantScales
    defaults : tuple of ScaledDefault
        One per key of :data:`SCALED_KEYS`, in that order.
    """
    p = plant_scales(model, tau_max, sigma_rad)
    s, rt, rj, rs = p.s, p.r_theta, p.r_J, p.r_sigma
    ts_rule = TS_REF * s if p.per_T == 5 else T_REF * s / p.per_T
    ts = ts_rule if Ts is None else Ts
    expo = p.speed * (ts / (T_REF * s)) / (TS_REF / T_REF) if p.speed != 1.0 else (ts / (T_REF * s)) / (TS_REF / T_REF)
    poles = tuple(complex(z**expo) for z in (0.65, 0.7, 0.75))
    if p.quiet:
        poles = tuple(complex(math.exp(-c * ts / p.T)) for c in QUIET_POLES)
    T = f"T = {p.T:.4g} s"
    why = f"Td/T = {p.delay_ratio:.3g}, σ/(τmax·T²/J) = {p.noise_ratio:.3g}: loop_speed"
    fast = f", ×{p.speed:.3g} ({why})" if p.speed != 1.0 else ""
    quiet = (
        f"very quiet: Td/T = {p.delay_ratio:.3g} <= {DELAY_FULL:g}, σ/(τmax·T²/J) = {p.noise_ratio:.3g} "
        f"<= {NOISE_QUIET:g}"
    )
    out = (
        ScaledDefault(
            "mpc.Ts",
            ts_rule,
            "s",
            f"T/{p.per_T} ({T}: {p.T_from} = {p.T_raw:.4g} s snapped to 1-2-5 × 0.5 s, within 0.5 ms … 50 s"
            + (
                f"; T/{QUIET_PER_T}, {quiet})"
                if p.quiet
                else f"; T/10: Td/T = {p.delay_ratio:.3g} < {DELAY_SHORT:g}, the observer sped up)"
                if p.per_T != 5
                else ")"
            ),
        ),
        ScaledDefault(
            "mpc.Np",
            QUIET_NP if p.quiet else 30,
            "samples",
            f"{QUIET_NP} = 1.5 T at T/{QUIET_PER_T} ({quiet})" if p.quiet else "30 (the wing's)",
        ),
        ScaledDefault(
            "mpc.q_theta",
            (QUIET_Q if p.quiet else 1.0) / (rt * rt),
            "per (1 mrad)²",
            f"{QUIET_Q:g} × (θ_wing/θs)² ({quiet}; θs = {p.theta:.4g} rad)"
            if p.quiet
            else f"1 × (θ_wing/θs)² (θs = {p.theta:.4g} rad)",
        ),
        ScaledDefault("mpc.r_torque", 1.0 / (p.r_tau * p.r_tau), "per (100 N·m)²", "1 × (800 N·m / τmax)²"),
        ScaledDefault("mpc.theta_max_rad", _clip(0.05 * rt, 1e-6, 10.0), "rad", "1.59 θs (the wing's 0.05 rad), ≤ 10"),
        ScaledDefault(
            "observer.poles",
            poles,
            "per sample",
            f"exp(−c·Ts/T), c = {QUIET_POLES} ({quiet}), {T}"
            if p.quiet
            else f"exp(−c·Ts/T), c = (2.154, 1.783, 1.438){fast}: the wing's 0.65/0.7/0.75 at Ts = 0.1 s, {T}",
        ),
        ScaledDefault(
            "observer.Q",
            (1e-4 * rs * rs, 0.15 * rs * rs / (s * s), 3e8 * p.r_tau * p.r_tau),
            "rad², (rad/s)², (N·m)²",
            "(1e-4 (σ/σ_wing)², 0.15 (σ/σ_wing)² (0.5 s/T)², 3e8 (τmax/800 N·m)²)",
        ),
        ScaledDefault("observer.R", 0.01 * rs * rs, "rad²", "0.01 (σ/σ_wing)², σ_wing = 0.1°"),
        ScaledDefault(
            "observer.wind_filter_tau_s",
            0.0 if p.quiet else 0.3 * s if p.speed == 1.0 else 0.3 * s / p.speed,
            "s",
            f"0: off ({quiet})" if p.quiet else f"0.6 T{f' / {p.speed:.3g} ({why})' if p.speed != 1.0 else ''} ({T})",
        ),
        *(  # the wind-torque structures' own settings (their registry lines): per_T × T
            ScaledDefault(f"observer.{q.name}", q.per_T * p.T, q.unit, f"{q.per_T:g} T ({T})")
            for q in structure_params()
            if q.per_T is not None
        ),
        ScaledDefault("pid.Ts", ts, "s", "= mpc.Ts"),
        ScaledDefault("pid.Kp", 3200.0 * rj / (s * s), "N·m/rad", "3200 (J/J_wing)(0.5 s/T)² (dynamic similarity)"),
        ScaledDefault("pid.Ki", 1200.0 * rj / (s * s * s), "N·m/(rad·s)", "1200 (J/J_wing)(0.5 s/T)³"),
        ScaledDefault("pid.Kd", 700.0 * rj / s, "N·m·s/rad", "700 (J/J_wing)(0.5 s/T)"),
        ScaledDefault("pid.filter_tau_s", 0.2 * s, "s", f"0.4 T ({T})"),
        ScaledDefault(
            "safety.innovation_gate_floor_rad", min(0.02 * rt, 10.0), "rad", "0.637 θs (the wing's 0.02 rad), ≤ 10"
        ),
        ScaledDefault("safety.failure_after_s", 2.0 * s, "s", f"4 T ({T})"),
        ScaledDefault("safety.failure_ramp_s", 5.0 * s, "s", f"10 T ({T})"),
    )
    return p, out


def _clip(v: float, low: float, high: float) -> float:
    """``v`` within the setting's range (an angle bound beyond 10 rad bounds nothing)."""
    return min(max(v, low), high)


def apply_defaults(model: RollModel, settings: Settings) -> Settings:
    """``settings`` with each of its :attr:`Settings.scaled` keys set to its rule's value for ``model``.

    Idempotent: the result has no scaled keys left (and equals ``settings`` when it had none). The rules use
    ``settings.wing.tau_max_Nm``, ``settings.noise.imu_sigma_deg`` and an explicit ``mpc.Ts``.

    Raises
    ------
    ConfigError
        A scaled value outside its setting's range (the message names the setting and the rule), or a plant
        without a time scale.
    """
    if not settings.scaled:
        return settings
    explicit_ts = None if "mpc.Ts" in settings.scaled else settings.mpc.Ts
    _, defaults = resolve_defaults(
        model, settings.wing.tau_max_Nm, math.radians(settings.noise.imu_sigma_deg), explicit_ts
    )
    values = {d.key: d for d in defaults}
    if "pid.Ts" in settings.scaled and "mpc.Ts" not in settings.scaled:
        values["pid.Ts"] = replace(values["pid.Ts"], value=settings.mpc.Ts)
    changes: dict[str, dict[str, Any]] = {}
    for key in settings.scaled:
        section, name = key.split(".")
        if key in _unused_structure_keys(settings):
            continue  # another structure's own setting: left unset (its declared default), not stored
        changes.setdefault(section, {})[name] = values[key].value
    parts: dict[str, Any] = {}
    for section, kw in changes.items():
        try:
            part = getattr(settings, section)
            parts[section] = part.updated(**kw) if isinstance(part, ObserverSettings) else replace(part, **kw)
        except CwstabError as exc:
            rules = "; ".join(f"{section}.{k} = {values[f'{section}.{k}'].rule}" for k in kw)
            raise ConfigError(f"{exc} (a default scaled with the plant: {rules}; set it in a config)") from None
    return replace(settings, scaled=(), **parts)


def _unused_structure_keys(settings: Settings) -> frozenset[str]:
    """``observer.<name>`` of the structure settings that are not fields and not the selected structure's own."""
    own = {f.name for f in fields(ObserverSettings)}
    chosen = next((c for c in DISTURBANCE_MODELS if c.name == settings.observer.disturbance), None)
    used = {p.name for p in chosen.params} if chosen is not None else set()
    return frozenset(f"observer.{p.name}" for p in structure_params() if p.name not in own | used)


def settling_scales(model: RollModel, settings: Settings) -> dict[str, float]:
    """The settling band's plant-relative numbers (:class:`cwstab.metrics.SettlingSpec` keyword arguments).

    The band is ``max(5 % of the peak, 1·σ_tip, min_band_m)``: its noise term is the IMU σ already; the
    floor (for a noise-free run) is the wing's 1 mm times θs/θ_wing and arm/5.5 m (a tip displacement), the
    dwell and the quiet lead-in the wing's 1 s times T/0.5 s. The wing gives metrics.py's defaults exactly.
    """
    p = plant_scales(model, settings.wing.tau_max_Nm, math.radians(settings.noise.imu_sigma_deg))
    arm_ratio = settings.wing.arm_m / ARM_REF  # the band is a tip displacement: the angle scale times the arm
    return {"min_band_m": 1e-3 * p.r_theta * arm_ratio, "min_dwell_s": 1.0 * p.s, "quiet_start_s": 1.0 * p.s}

"""The causal limit: the least settling time any linear time-invariant controller reaches through the noisy IMU.

The oracle of :mod:`cwstab.limit.oracle` knows the disturbance. A controller only sees it through the roll
reading, with IMU noise of σ, and every gain that lets it see the wind sooner also moves the motors with the
noise. This module measures that trade-off for the whole class of linear time-invariant (LTI) controllers at
once, not for one structure.

Method (the Youla / internal-model parametrisation, as in Boyd & Barratt, *Linear Controller Design: Limits
of Performance*, 1991). The wing is stable (K > 0, B > 0), so every LTI controller that stabilises it is
``u = Q (y − P u)`` for a stable Q, P the sampled plant with its delay. On the model itself
``y − P u = d + n`` (d: the roll the wind alone causes, n: the noise), hence

* the torque is ``u = Q (d + n)`` and the roll ``θ = d + P Q (d + n)``;
* with Q a finite impulse response ``q`` (one tap per Ts, N·m/rad) the deterministic tip displacement
  ``arm·(d + (h∗d)∗q)`` and torque ``d∗q`` are *linear* in q (h: the sampled response to one torque pulse),
  the torque chatter from the noise is ``σ‖q‖₂`` (exactly the tuner's steady-state torque RMS for the same
  loop) and the tip's noise RMS ``σ·arm·‖h∗q‖₂`` — so a settling requirement is a convex (second-order cone)
  constraint on q.

:func:`causal_limit` finds the least settling time T of a target scenario (every edge, metrics.py's windows
and dwell) such that some q with chatter ≤ ``chatter_cap_Nm`` keeps ``|tip| + κ·(tip noise RMS) <= band``
from T after each edge, keeps |torque| <= τmax on every scenario, and — optionally — settles other scenarios
within stated times (``bounds``: "no slower than a given design"). T is found by bisection (feasibility is
monotone in T); each step is one SOCP (cvxpy, Clarabel), built once.

What it is, and what it is not:

* The response judged is the deterministic one (the mean over noise realisations). ``noise_margin`` κ
  tightens the band by κ times the tip's noise RMS (:data:`DEFAULT_NOISE_MARGIN` = 3, checked by replaying the
  SOCP's own Q with noise); κ = 0 judges the mean alone: a strict bound on the mean, but a design whose mean
  rides the band's edge leaves it with the noise.
* The band is metrics.py's ``max(band_frac·P, noise_factor·σ_tip, min_band)`` with P the peak *cap* of the
  window: ``peak_factor`` × the peak of the uncontrolled wing's response to that edge's change of the
  disturbance, from rest. So T bounds from below every LTI controller whose peak stays within that cap (its
  band is then at most this one; the peak itself is not constrained, which can only lower T).
* The torque bound |u| <= τmax holds on the scenarios whose wind torque reaches ``TORQUE_CHECK_FRAC`` of
  τmax; elsewhere it is left out (again only lowering T).
* It ignores robustness to other plants, the sensor gate and the torque saturation of noisy runs: a real
  controller can only do worse on those counts.
* Q has ``n_taps`` taps; a longer run would depend on later taps as well, so for runs longer than
  ``n_taps·Ts`` the bound is over controllers whose noise-to-torque response has died out within that time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cwstab.config import Settings
from cwstab.errors import ConfigError, SolverError
from cwstab.limit.lifting import Channel
from cwstab.limit.lifting import responses as responses  # re-exported: the sampled roll (tests, bench)
from cwstab.limit.multichannel import MultiChannel, TapLayout, toeplitz
from cwstab.limit.youla import noise_to_torque as noise_to_torque  # re-exported: a controller's Q (tests, bench)
from cwstab.metrics import SettlingSpec, plant_settling, settling_times
from cwstab.model import RollModel
from cwstab.ranges import check_lp_size
from cwstab.simulate.plant import ImuNoise, SimplePlant
from cwstab.simulate.scenarios import Scenario
from cwstab.validate import FloatArray, check_scalar

TIP_UNIT = 0.01
"""Tip displacement in the SOCP in cm (scaling only)."""
SHRINK = 1.0 - 1e-4
"""The SOCP's bands are this fraction of metrics.py's (solver tolerance must not decide a sample)."""
FEAS_TOL = 1e-6
"""A solution is accepted when it meets every band, the chatter cap and the torque bound within this
relative tolerance (the solution is checked, not the solver's status)."""
DEFAULT_NOISE_MARGIN = 3.0
"""κ by default. A Q at the limit keeps its mean response on the band's edge less κ noise RMS for seconds, so κ
must cover the noise over a whole window, not one sample: at κ = 3 the SOCP's own Q, replayed through the
simulator with noise seeds 0–2, settles where the SOCP said; at κ = 1.5 it does not (step_15lb: predicted 2.9 s,
replayed 5.4 s; ``bench/bench_causal.py``). κ = 0 judges the mean response alone: a strict bound on the mean,
which a noisy run does not reach."""
DEFAULT_FAST_TAPS = 20
"""Taps of every lifted FIR but the control-rate angle's (an angle's intersample phases, every gyro phase): 2 s at
Ts = 0.1 s (:mod:`cwstab.limit.multichannel`)."""
TORQUE_CHECK_FRAC = 0.5
"""With today's single angle the torque bound is imposed on the scenarios whose wind torque reaches this fraction
of τmax (elsewhere its deterministic command stays far inside it; leaving a constraint out can only lower the
bound); with any other sensor set on every scenario (:mod:`cwstab.limit.multichannel`)."""


@dataclass(frozen=True, eq=False)
class CausalLimit:
    """The causal (LTI) limit of one scenario.

    Attributes
    ----------
    scenario : str
        The target scenario.
    settling_time_s : float
        Least settling time any LTI controller within the caps reaches (worst edge), s; inf: none settles.
    chatter_cap_Nm : float
        The torque-chatter cap, N·m (steady-state RMS from the IMU noise).
    noise_margin : float
        κ, the band tightening in units of the tip's noise RMS.
    peak_factor : float
        Peak cap per window as a multiple of the uncontrolled wing's peak there.
    n_taps : int
        Taps of Q (one per Ts).
    bounds : tuple of (str, float)
        The other scenarios held to a settling time (s) in the same problem.
    q : array
        Taps of the Q that reaches it, N·m/rad (empty when none does).
    chatter_Nm : float
        That Q's torque chatter, N·m.
    tip_noise_rms_m : float
        That Q's tip RMS from the noise alone, m.
    measured_settle_s : float
        metrics.py's settling time of that Q's deterministic response (its own peak sets the band), s.
    channels : tuple of str
        The lifted channels ``q`` holds, in order (``q.reshape(len(channels), n_taps)``; N·m per rad or per
        rad/s); ``()`` for today's single angle at the control rate (``q`` its ``n_taps`` taps).
    sensor_set : str
        Name of the sensor set (``""``: today's single angle).
    """

    scenario: str
    settling_time_s: float
    chatter_cap_Nm: float
    noise_margin: float
    peak_factor: float
    n_taps: int
    bounds: tuple[tuple[str, float], ...]
    q: FloatArray
    chatter_Nm: float
    tip_noise_rms_m: float
    measured_settle_s: float
    channels: tuple[str, ...] = ()
    sensor_set: str = ""


def _edge_peak(model: RollModel, settings: Settings, scenario: Scenario, t_e: float, n: int) -> float:
    """Peak |roll| (rad) of the uncontrolled wing over ``n`` samples after the edge at ``t_e``, started at rest
    in the equilibrium before it (the change of the disturbance alone, as the oracle's windows)."""
    prev = float(scenario.tau_w(np.array([t_e - 1e-9]), settings)[0]) if t_e > 0 else 0.0
    plant = SimplePlant(model, settings.mpc.Ts, 1e12, ImuNoise(0.0, 0), settings.sim.substeps)

    def inc(tt: FloatArray) -> FloatArray:
        ta = np.asarray(tt, dtype=float) + t_e
        return np.asarray(scenario.tau_w(ta, settings) - prev, dtype=float)

    plant.reset(inc, n)
    peak = 0.0
    for _ in range(n):
        peak = max(peak, abs(plant.theta))
        plant.advance(0.0)
    return peak


@dataclass(frozen=True)
class _Window:
    scenario: int
    k0: int
    k1: int
    band: float
    dwell_ok: int
    """Largest settle offset (samples) that still leaves ``min_dwell_s`` in the window."""


MAX_NOISE_MARGIN = 10.0
"""Largest accepted noise margin κ (tip-noise standard deviations inside the band)."""


class CausalProblem:
    """The SOCP of :func:`causal_limit`, built once; :meth:`feasible` tests one settling offset.

    Parameters are those of :func:`causal_limit`.
    """

    def __init__(
        self,
        model: RollModel,
        settings: Settings,
        target: Scenario,
        chatter_cap_Nm: float,
        bounds: Sequence[tuple[Scenario, float]],
        n_taps: int,
        noise_margin: float,
        peak_factor: float,
        spec: SettlingSpec,
        channels: Sequence[Channel] | None = None,
        n_fast: int = DEFAULT_FAST_TAPS,
    ) -> None:
        import cvxpy as cp

        if not (model.K > 0 and model.B > 0):
            raise ConfigError(
                f"causal limit: the plant must be stable (K > 0 and B > 0; got K = {model.K:g}, B = {model.B:g})"
            )
        Ts, arm, tmax = settings.mpc.Ts, settings.wing.arm_m, settings.wing.tau_max_Nm
        self.sigma = math.radians(settings.noise.imu_sigma_deg)
        self.arm, self.tmax, self.Ts, self.spec = arm, tmax, Ts, spec
        sigma_tip = self.sigma * arm
        scen = [target, *(sc for sc, _ in bounds)]
        n_max = max(round(sc.duration_s / Ts) + 1 for sc in scen)
        # every scenario has two dense (samples × taps) convolution matrices, plus the noise one
        nf = min(n_fast, n_taps)
        cols = n_taps if channels is None else sum(TapLayout(c.kind, c.ratio, n_taps, nf).size for c in channels)
        check_lp_size("causal limit", n_max, cols * (2 * len(scen) + 1), "raise mpc.Ts or shorten the scenarios")
        self.h = responses(model, settings, None, max(n_max, n_taps))
        self.qs = tmax / 0.01  # one unit of v: τmax per 0.01 rad
        # None: today's single angle at the control rate (the same expressions, bit for bit)
        mc = None if channels is None else MultiChannel(channels, model, settings, n_taps, n_fast, self.h)
        self.mc = mc
        self.v = cp.Variable(n_taps if mc is None else mc.size)
        v = self.v
        # the chatter is an RMS torque: above τmax it is no cap (the motors clip there); κ is a count of
        # tip-noise standard deviations, beyond MAX_NOISE_MARGIN no band is left to settle in
        check_scalar("chatter cap (--causal-chatter, N·m)", chatter_cap_Nm, low=0.0, low_open=True, high=tmax)
        kappa = check_scalar("noise_margin", noise_margin, low=0.0, high=MAX_NOISE_MARGIN)
        if mc is None:
            chatter = self.sigma * self.qs * cp.norm(v)
            self._tip_noise = toeplitz(self.h, n_taps) * (sigma_tip * self.qs)
        else:
            chatter = cp.norm(cp.multiply(mc.chatter_w * self.qs, v))
            self._tip_noise = mc.tip_noise * (arm * self.qs)
        cons = [chatter <= chatter_cap_Nm * SHRINK]
        if mc is not None and mc.dc_rows.shape[0]:
            cons.append(mc.dc_rows @ v == 0.0)
        tipn = kappa * cp.norm(self._tip_noise @ v) / TIP_UNIT if kappa > 0 else 0.0
        self.data: list[tuple[FloatArray, FloatArray, FloatArray, FloatArray]] = []
        self.windows: list[_Window] = []
        self.torque_rows: list[bool] = []
        self.target_windows: list[_Window] = []
        for i, sc in enumerate(scen):
            n = round(sc.duration_s / Ts) + 1
            d = responses(model, settings, sc, n)
            if mc is None:
                hd = np.convolve(self.h[:n], d)[:n]
                A_tip = toeplitz(hd, n_taps) * (arm * self.qs)
                A_u = toeplitz(d, n_taps) * self.qs
            else:
                resp = mc.responses(sc, n)
                A_u = mc.design(resp) * self.qs
                hds = [[np.convolve(self.h[:n], x)[:n] for x in xs] for xs in resp]
                A_tip = mc.design(hds) * (arm * self.qs)
            c_tip = arm * d
            self.data.append((c_tip, A_tip, A_u, d))
            tip = (c_tip + A_tip @ v) / TIP_UNIT
            tw = np.asarray(sc.tau_w(np.arange(n, dtype=float) * Ts, settings), dtype=float)
            # more channels than today's angle: a gyro lets Q command beyond τmax on a small wind (the 15 lb
            # step: 1 023 N·m unbounded), so the bound holds on every scenario there
            small = bool(np.max(np.abs(tw)) < TORQUE_CHECK_FRAC * tmax)
            self.torque_rows.append(mc is not None or not small)
            if self.torque_rows[-1]:
                cons.append(cp.abs(A_u @ v) <= tmax * SHRINK)
            edges = [float(e) for e in sc.edges()]
            if not edges:
                raise ConfigError(f"causal limit: scenario {sc.name!r} has no disturbance edge to settle after")
            t = np.arange(n) * Ts
            for te, tn in zip(edges, [*edges[1:], sc.duration_s], strict=True):
                k0 = math.floor(te / Ts + 1e-9)
                k1 = min(math.ceil(tn / Ts - 1e-9), n)
                peak_cap = peak_factor * arm * _edge_peak(model, settings, sc, te, k1 - k0)
                band = max(spec.band_frac * peak_cap, spec.noise_factor * sigma_tip, spec.min_band_m)
                span = t[k0:k1]
                ok = np.flatnonzero(span[-1] - span >= spec.min_dwell_s - 1e-9)
                w = _Window(i, k0, k1, band, int(ok[-1]) if ok.size else 0)
                self.windows.append(w)
                if i == 0:
                    self.target_windows.append(w)
                else:
                    ks = k0 + math.ceil(bounds[i - 1][1] / Ts - 1e-9)
                    if ks < k1:
                        cons.append(cp.abs(tip[ks:k1]) + tipn <= band * SHRINK / TIP_UNIT)
        self.weights = [cp.Parameter(w.k1 - w.k0, nonneg=True) for w in self.target_windows]
        for par, w in zip(self.weights, self.target_windows, strict=True):
            tip = (self.data[0][0][w.k0 : w.k1] + self.data[0][1][w.k0 : w.k1] @ v) / TIP_UNIT
            cons.append(cp.multiply(par, cp.abs(tip) + tipn) <= w.band * SHRINK / TIP_UNIT)
        self.kappa = kappa
        self.cap = chatter_cap_Nm
        objective = cp.sum_squares(v) if mc is None else cp.sum_squares(cp.multiply(mc.chatter_w / self.sigma, v))
        self.prob = cp.Problem(cp.Minimize(objective), cons)
        self.bounds = bounds

    def chatter(self, q: FloatArray) -> float:
        """Torque chatter of the taps ``q`` (N·m per channel unit, the SOCP's order), N·m."""
        if self.mc is None:
            return self.sigma * float(np.linalg.norm(q))
        return float(np.linalg.norm(self.mc.chatter_w * q))

    @property
    def max_offset(self) -> int:
        """The largest settle offset (samples) every target window can still check."""
        return min(w.dwell_ok for w in self.target_windows)

    def _accept(self, v: FloatArray, offset: int) -> bool:
        """Does ``v`` meet every constraint of offset ``offset`` within :data:`FEAS_TOL` (not the status alone)?"""
        tol = 1.0 + FEAS_TOL
        if self.chatter(v * self.qs) > self.cap * tol:
            return False
        if self.mc is not None and self.mc.dc_rows.shape[0]:
            dc = np.abs(self.mc.dc_rows @ v)
            if np.any(dc > FEAS_TOL * (np.abs(self.mc.dc_rows) @ np.abs(v) + 1e-12)):
                return False
        tipn = self.kappa * float(np.linalg.norm(self._tip_noise @ v))
        for (_c, _A, A_u, _d), rows in zip(self.data, self.torque_rows, strict=True):
            if rows and float(np.max(np.abs(A_u @ v))) > self.tmax * tol:
                return False
        for w in self.windows:
            c_tip, A_tip = self.data[w.scenario][0], self.data[w.scenario][1]
            tip = np.abs(c_tip[w.k0 : w.k1] + A_tip[w.k0 : w.k1] @ v)
            if w.scenario == 0:
                start = offset
            else:
                bound = self.bounds[w.scenario - 1][1]
                start = math.ceil(bound / self.Ts - 1e-9)
            if start < tip.size and float(np.max(tip[start:])) + tipn > w.band * tol:
                return False
        return True

    def feasible(self, offset: int) -> FloatArray | None:
        """Taps ``v`` (scaled) settling every target edge ``offset`` samples after it, or None."""
        import cvxpy as cp

        for par, w in zip(self.weights, self.target_windows, strict=True):
            m = np.zeros(w.k1 - w.k0)
            m[offset:] = 1.0
            par.value = m
        try:
            self.prob.solve(solver="CLARABEL")
        except cp.error.SolverError as exc:
            raise SolverError(f"causal limit: the SOCP solver failed ({exc})") from exc
        if self.v.value is None or self.prob.status not in ("optimal", "optimal_inaccurate"):
            return None
        v = np.asarray(self.v.value, dtype=float)
        return v if self._accept(v, offset) else None


def causal_limit(
    model: RollModel,
    settings: Settings,
    target: Scenario,
    chatter_cap_Nm: float,
    *,
    bounds: Sequence[tuple[Scenario, float]] = (),
    n_taps: int = 200,
    noise_margin: float = DEFAULT_NOISE_MARGIN,
    peak_factor: float = 1.1,
    spec: SettlingSpec | None = None,
    channels: Sequence[Channel] | None = None,
    n_fast: int = DEFAULT_FAST_TAPS,
    sensor_set: str = "",
    hint_s: float | None = None,
) -> CausalLimit:
    """The least settling time of ``target`` over LTI controllers with a chatter cap (see the module docstring).

    Parameters
    ----------
    model : RollModel
        The plant (J, K, B > 0 and its delay Td, s).
    settings : Settings
        Ts, τmax, the span (``wing.arm_m``), the IMU noise σ and the simulator's substeps.
    target : Scenario
        Scenario whose (worst-edge) settling time is minimised.
    chatter_cap_Nm : float
        Steady-state torque RMS from the IMU noise the controller may cause, N·m (> 0).
    bounds : sequence of (Scenario, float)
        Other scenarios and the settling time (s) each must reach in the same controller.
    n_taps : int
        Taps of Q, one per sample (>= 10).
    noise_margin : float
        κ >= 0: the band is tightened by κ times the tip's noise RMS.
    peak_factor : float
        Peak cap per window, a multiple (>= 1) of the uncontrolled wing's peak there; it sets the band.
    spec : SettlingSpec, optional
        Band parameters (by default scaled with the plant: :func:`cwstab.metrics.plant_settling`).
    channels : sequence of Channel, optional
        The measured channels (:mod:`cwstab.limit.lifting`); None: today's one angle at the control rate with
        ``[noise] imu_sigma_deg``. The band's noise floor stays that σ whatever the channels.
    n_fast : int
        Taps of every lifted FIR but the control-rate angle's, which has ``n_taps`` (>= 1).
    sensor_set : str
        Name recorded in the result.
    hint_s : float, optional
        A settling time some Q of this problem is known to reach (e.g. a sensor set this one contains), s:
        the bisection starts there when it is feasible (fewer SOCPs; the result is the same).

    Raises
    ------
    ConfigError
        A parameter out of range, an unstable plant, a scenario without an edge.
    SolverError
        The SOCP solver failed.
    """
    spec = spec or plant_settling(model, settings)
    cap = check_scalar("chatter cap", chatter_cap_Nm, low=0.0, low_open=True)
    n_taps = int(check_scalar("n_taps", n_taps, low=10))
    pf = check_scalar("peak_factor", peak_factor, low=1.0)
    for sc, ts in bounds:
        check_scalar(f"bound on {sc.name}", ts, low=0.0)
    n_fast = int(check_scalar("n_fast", n_fast, low=1))
    pb = CausalProblem(model, settings, target, cap, bounds, n_taps, noise_margin, pf, spec, channels, n_fast)
    hi = pb.max_offset
    best = None
    if hint_s is not None and math.isfinite(hint_s):
        k = min(max(round(hint_s / pb.Ts), 0), hi)
        best = pb.feasible(k)
        hi = k if best is not None else hi
    best = best if best is not None else pb.feasible(hi)
    found = best is not None
    if best is not None:
        lo = -1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            v = pb.feasible(mid)
            if v is None:
                lo = mid
            else:
                hi, best = mid, v
    q = best * pb.qs if best is not None else np.zeros(0)
    settle = hi * pb.Ts if found else math.inf
    measured = math.inf
    chatter = tip_rms = math.nan
    if found:
        c_tip, A_tip = pb.data[0][0], pb.data[0][1]
        tip = c_tip + A_tip @ (q / pb.qs)
        t = np.arange(tip.size, dtype=float) * pb.Ts
        times, _ = settling_times(t, tip, target.edges(), pb.sigma * pb.arm, spec)
        measured = max(times)
        chatter = pb.chatter(q)
        if pb.mc is None:
            tip_rms = pb.sigma * pb.arm * float(np.linalg.norm(np.convolve(pb.h, q)[: pb.h.size]))
        else:
            tip_rms = pb.arm * float(np.linalg.norm(pb.mc.tip_noise @ q))
    names: tuple[str, ...] = ()
    if pb.mc is not None:
        names = pb.mc.names
        q = pb.mc.lifted(q).ravel() if found else np.zeros(0)
    return CausalLimit(
        scenario=target.name,
        settling_time_s=float(settle),
        chatter_cap_Nm=cap,
        noise_margin=pb.kappa,
        peak_factor=pf,
        n_taps=n_taps,
        bounds=tuple((sc.name, float(ts)) for sc, ts in bounds),
        q=np.asarray(q, dtype=float),
        chatter_Nm=chatter,
        tip_noise_rms_m=tip_rms,
        measured_settle_s=float(measured),
        channels=names,
        sensor_set=sensor_set,
    )

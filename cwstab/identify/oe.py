"""The output-error path of :func:`cwstab.identify.identify`: simulate the model, fit J, K, B, Td (and Tm)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cwstab.errors import IdentificationError
from cwstab.identify import checks
from cwstab.identify.fit import FitData, OEFit, block_mean, fit_output_error, lag_scale, refine, time_scale
from cwstab.identify.result import IdentResult, IdentSettings, LogFit, Trace
from cwstab.identify.start import start_estimate, start_ratio
from cwstab.identify.uncertainty import CorrTest, ar_covariance, corr_test, covariance, hac_covariance, nrmse_fit
from cwstab.identify.verdicts import (
    TD_MAX_STDERR,
    Z95,
    _interval,
    _lag_verdict,
    _lr_stat,
    _physical_cov,
    _width_verdict,
    _with_bootstrap,
)
from cwstab.logs import RollLog
from cwstab.model import RollModel
from cwstab.validate import FloatArray


def _fast_time_constant(J: float, K: float, B: float) -> float:
    """The faster mechanical time constant, s: ``1/ωn`` when underdamped, else ``1/|fast pole|``."""
    a, b = K / J, B / J
    disc = b * b - 4.0 * a
    if disc < 0:
        return 1.0 / math.sqrt(a)
    return 2.0 / max(b + math.sqrt(disc), 1e-300)


def block_factor(Ts: float, block_hz: float) -> int:
    """Samples per block for the residual of a log sampled at ``Ts`` (1 up to ``block_hz``)."""
    return max(1, math.floor(1.0 / (Ts * block_hz) + 1e-9))


def _fit_data(
    logs: Sequence[RollLog], s: IdentSettings, qs: Sequence[int] | None = None, *, window_s: float | None = None
) -> tuple[list[FitData], list[str], dict[str, str]]:
    """FitData per log with block length ``qs[i]`` (default 1), the saturation notes and the initial decisions
    (start window ``window_s``, s: see :func:`cwstab.identify.checks.initial_decision`)."""
    data, notes, initial = [], [], {}
    for i, lg in enumerate(logs):
        mask, note = checks.saturation_mask(lg)
        if note:
            notes.append(note)
        rest, evidence = checks.initial_decision(lg, s.initial, window_s)
        offset, why = checks.offset_decision(lg, s.offset, s.initial, rest, window_s)
        initial[f"initial:{lg.name}"] = evidence
        initial[f"offset:{lg.name}"] = why
        q = qs[i] if qs is not None else 1
        nb = lg.n // q
        m = mask[: nb * q].reshape(-1, q).all(axis=1) if q > 1 else mask
        y = block_mean(lg.theta, q)[:nb]
        data.append(FitData(lg.name, lg.Ts, y, lg.tau_m, lg.tau_d, np.asarray(m, dtype=bool), q, rest, offset))
    return data, notes, initial


def residual_blocks(Ts: float, block_hz: float, J: float, K: float, B: float) -> int:
    """Block length of the residual: at most ``block_hz`` blocks per second (a cost cap) and never fewer than
    200 blocks per natural period ``2π√(J/K)`` (or per ``J/B`` without stiffness), so that the block means keep
    the plant's dynamics whatever its time scale."""
    slow = 2.0 * math.pi * math.sqrt(J / K) if K > 0 else J / max(B, 1e-300)
    return max(1, min(block_factor(Ts, block_hz), math.floor(slow / (200.0 * Ts) + 1e-9)))


def _tests(e: FloatArray, lg: RollLog, lags: int, q: int = 1) -> tuple[CorrTest, CorrTest | None]:
    """Whiteness of ``e`` and its independence from the log's varying input (motor, else disturbance)."""
    u = lg.tau_m if checks.varies(lg.tau_m) else (lg.tau_d if checks.varies(lg.tau_d) else None)
    if u is not None:
        u = block_mean(u, q)
    return corr_test(e, lags=lags), (corr_test(e, u[: e.size], lags=lags) if u is not None else None)


def _validate_oe(
    model: RollModel, lg: RollLog, Td: float, rest: bool, q: int, offset: bool = True
) -> tuple[FloatArray, FloatArray, tuple[float, float, float]]:
    """Simulate a validation log; fit only its initial state and offset. Returns (y, ŷ, state) at block level."""
    dd = FitData(
        lg.name, lg.Ts, block_mean(lg.theta, q)[: lg.n // q], lg.tau_m, lg.tau_d, np.ones(1, bool), q, rest, offset
    )
    forced, f0, f1 = dd.responses(model.K / model.J, model.B / model.J, Td, model.Tm)
    X = dd.free_columns(f0, f1)
    r0 = dd.y - forced / model.J
    coef = np.asarray(np.linalg.lstsq(X, r0, rcond=None)[0] if X.shape[1] else np.zeros(0), dtype=float)
    return dd.y, forced / model.J + X @ coef, dd.state(coef)


def _bootstrap(data: list[FitData], fit: OEFit, s: IdentSettings, max_delay: float) -> dict[str, FloatArray]:
    rng = np.random.default_rng(s.seed)
    draws: dict[str, list[float]] = {"J": [], "K": [], "B": [], "Td": [], "Tm": []}
    for _ in range(s.bootstrap):
        boot = []
        for dd, yhat, r in zip(data, fit.yhat, fit.resid, strict=True):
            e = r[dd.mask]
            ystar = yhat.copy()
            ystar[dd.mask] = yhat[dd.mask] + rng.choice(e, size=e.size, replace=True)
            boot.append(dataclasses.replace(dd, y=ystar))
        f = refine(
            boot,
            (fit.J, fit.K, fit.B, fit.Td),
            td_free=fit.td_free,
            max_delay=max_delay,
            weights=fit.weights,
            x0=fit.x,
            max_nfev=50,
            k_scale=fit.k_scale,
            Tm=fit.Tm,
            tm_free=fit.tm_free,
            max_lag=_ml(s),
        )
        for k, v in (("J", f.J), ("K", f.K), ("B", f.B), ("Td", f.Td), ("Tm", f.Tm)):
            draws[k].append(v)
    return {k: np.array(v) for k, v in draws.items()}


def _md(s: IdentSettings) -> float:
    """The resolved ``max_delay_s`` (set at the top of :func:`_identify_oe`)."""
    return float(s.max_delay_s) if s.max_delay_s is not None else 3.0


def _ml(s: IdentSettings) -> float:
    """The resolved ``max_lag_s`` (set after the start in :func:`_identify_oe`)."""
    return float(s.max_lag_s) if s.max_lag_s is not None else 0.5


@dataclass(frozen=True, eq=False)
class _Plan:
    """The per-log decisions of one start window: data (block 1), notes, evidence, the delay and lag choice."""

    data: list[FitData]
    notes: list[str]
    initial: dict[str, str]
    td_free: bool
    fixed_td: float
    td_why: str
    tm_free: bool
    free_at_step: list[str]
    window_s: float | None

    @property
    def flags(self) -> tuple[tuple[bool, bool], ...]:
        return tuple((dd.rest, dd.offset) for dd in self.data)

    @property
    def fixed_or_none(self) -> float | None:
        return None if self.td_free else self.fixed_td


def _plan(logs: Sequence[RollLog], s: IdentSettings, window_s: float | None) -> _Plan:
    data, notes, initial = _fit_data(logs, s, window_s=window_s)
    if s.delay is not None:
        td_free, fixed_td, why = False, s.delay, f"fixed at {s.delay:g} s by --delay"
    else:
        td_free, why0 = checks.delay_identifiable(logs, [dd.rest for dd in data])
        fixed_td, why = 0.0, (f"identified ({why0})" if td_free else why0)
    free_at_step = [lg.path for lg, dd in zip(logs, data, strict=True) if not dd.rest and checks.starts_at_step(lg)]
    return _Plan(data, notes, initial, td_free, fixed_td, why, s.lag == "auto" and td_free, free_at_step, window_s)


def _start(plan: _Plan, s: IdentSettings) -> tuple[float, float, float, float]:
    return start_estimate(plan.data, max_delay=_md(s), fixed_td=plan.fixed_or_none)[0]


def _fit(
    logs: Sequence[RollLog], s: IdentSettings, plan: _Plan, start: tuple[float, float, float, float]
) -> tuple[list[FitData], OEFit]:
    qs = [residual_blocks(lg.Ts, s.block_hz, *start[:3]) for lg in logs]
    data, _, _ = _fit_data(logs, s, qs, window_s=plan.window_s)
    fit = fit_output_error(
        data,
        td_free=plan.td_free,
        fixed_td=plan.fixed_td,
        max_delay=_md(s),
        tm_free=plan.tm_free,
        max_lag=_ml(s),
        start=start,
    )
    return data, fit


def _identify_oe(logs: Sequence[RollLog], s: IdentSettings, validation: Sequence[RollLog]) -> IdentResult:
    for lg in (*logs, *validation):
        checks.check_roll_range(lg)
    ident: dict[str, str] = {"J": "identified", "K": "identified", "B": "identified"}
    if s.max_delay_s is None:  # scale-free default bound of the delay
        s = dataclasses.replace(s, max_delay_s=max(lg.duration for lg in logs) / 3.0)
    plan = _plan(logs, s, None)  # provisional decisions (absolute start window) for the first start
    try:
        start = _start(plan, s)
        if s.max_lag_s is None:  # scale-free default bound of the motor lag
            s = dataclasses.replace(s, max_lag_s=0.5 * lag_scale(*start))
        # the start window of --initial/--offset auto in the plant's own time (1/ωn), confirmed on the fit
        new = _plan(logs, s, time_scale(*start[:3]))
        if new.flags != plan.flags:
            start = _start(new, s)
        plan = new
        data, fit = _fit(logs, s, plan, start)
        new = _plan(logs, s, time_scale(fit.J, fit.K, fit.B))
        if new.flags != plan.flags:
            start = _start(new, s)
            data, fit = _fit(logs, s, new, start)
        plan = new
        resid = [r[d.mask] for r, d in zip(fit.resid, data, strict=True)]
        checks.check_snr([lg.path for lg in logs], fit.forced, resid, data_ratio=start_ratio(data, start))
    except IdentificationError:
        if plan.free_at_step:
            raise IdentificationError(f"{plan.free_at_step[0]}: {checks.STEP_AT_START}") from None
        raise
    notes, initial, free_at_step = plan.notes, plan.initial, plan.free_at_step
    td_free, tm_free = plan.td_free, plan.tm_free
    ident["Td"] = plan.td_why
    for path in free_at_step:
        notes.append(f"{path}: the torque is already on at the first sample; it is taken as held before the log")

    unc: dict[str, object] = {}

    def cov_of(f: OEFit) -> tuple[FloatArray, float]:
        wres = np.concatenate([w * r[d.mask] for w, r, d in zip(f.weights, f.resid, data, strict=True)])
        cov_iid, s2_ = covariance(f.jac, wres)
        coloured = [d.name for r, d in zip(f.resid, data, strict=True) if not corr_test(r[d.mask], lags=s.lags).passed]
        unc.clear()
        if not coloured or s.covariance == "iid":
            unc.update(method="iid", reason=("residuals white" if not coloured else "--covariance iid"))
            return cov_iid, s2_
        segs = [int(d.mask.sum()) for d in data]
        cov_ar, orders = ar_covariance(f.jac, wres, segs)
        cov_nw, bands = hac_covariance(f.jac, wres, segs)
        if s.covariance == "newey-west":
            cov_c, how = cov_nw, "the Newey-West (Bartlett HAC, prewhitened) sandwich covariance"
        else:
            # per parameter the largest variance of the three, keeping the AR model's correlations
            var = np.maximum(np.maximum(np.diag(cov_ar), np.diag(cov_nw)), np.diag(cov_iid))
            d = np.sqrt(var / np.maximum(np.diag(cov_ar), 1e-300))
            cov_c = cov_ar * np.outer(d, d)
            how = (
                "the coloured-noise output-error covariance (residuals' AR model, Ljung 1999 §9.3), each variance "
                "at least the Newey-West (Newey & West 1987) and the i.i.d. one"
            )
        unc.update(
            method="coloured-ar" if s.covariance == "auto" else "newey-west",
            reason=(
                f"residuals NOT white in {', '.join(coloured)}: the i.i.d. covariance s²(JᵀJ)⁻¹ would understate "
                f"the uncertainty; the intervals use {how}"
            ),
            ar_order=orders,
            bandwidth=bands,
        )
        return cov_c, s2_

    cov, s2 = cov_of(fit)
    if tm_free:
        names, pcov = _physical_cov(fit, cov)
        nolag = refine(
            data,
            fit.lag_free or (fit.J, fit.K, fit.B, fit.Td + fit.Tm),
            td_free=td_free,
            max_delay=_md(s),
            weights=fit.weights,
            k_scale=fit.k_scale,
        )
        ok, why = _lag_verdict(fit, names, pcov, _ml(s), _lr_stat(fit, nolag, data))
        fast = _fast_time_constant(fit.J, fit.K, fit.B)
        if ok and fit.Tm >= fast:
            ok, why = (
                False,
                (
                    f"not identified: Tm = {fit.Tm:.4g} s is not faster than the plant's own fastest time constant "
                    f"{fast:.3g} s, so the lag and the mechanics can swap roles; it is fitted as part of Td"
                ),
            )
        ident["Tm"] = why
        if not ok:  # without the lag Td carries it (the design uses Td + Tm anyway)
            fit = nolag
            cov, s2 = cov_of(fit)
    else:
        ident["Tm"] = (
            "not fitted (--lag off)"
            if s.lag == "off"
            else "not fitted: the lag is fitted only together with the delay (fixed or not identifiable here)"
        )
    names_cov, cov_si = _physical_cov(fit, cov)
    se = np.sqrt(np.maximum(np.diag(cov_si), 0.0))
    integrating = fit.K - Z95 * se[1] <= 0.0
    short = checks.check_duration(
        logs, fit.K, fit.J, fit.B, fit.Td if td_free else 0.0, integrating=integrating, allow_short=s.allow_short
    )
    if short:
        notes.append(short)
    params = [
        _interval("J", fit.J, se[0], True),
        _interval("K", fit.K, se[1], False),
        _interval("B", fit.B, se[2], True),
    ]
    Td: float | None = fit.Td if td_free else s.delay
    if td_free:
        td_est = _interval("Td", fit.Td, float(se[3]), False)
        if "Td" in fit.at_bound:
            bound = (
                f"not identified: Td reached the search bound --max-delay {_md(s):g} s (the true delay may "
                "be longer); widen --max-delay"
            )
            ident["Td"] = bound
            for k in ("J", "K", "B"):
                ident[k] = "not identified: biased, because " + bound.removeprefix("not identified: ")
            Td = None
        elif td_est.stderr > TD_MAX_STDERR:
            ident["Td"] = (
                f"delay not identifiable: the motor excitation is too small (standard error {td_est.stderr:.3g} s "
                f"> {TD_MAX_STDERR:g} s); give --delay or use larger motor steps"
            )
            Td = None
        else:
            params.append(td_est)
    Tm = 0.0
    if fit.tm_free:
        Tm = fit.Tm
        params.append(_interval("Tm", fit.Tm, float(se[3 + int(td_free)]), True))
    for k in ("J", "B"):
        if k in fit.at_bound:
            ident[k] = (
                f"not identified: {k} reached its search bound (a factor e^25 from the data's start value): the "
                "fit ran away; check the torque units, the delay and the sign of the torque column"
            )
    jb_ok = all(_width_verdict(q) is None for q in (params[0], params[2]))
    hint = "; the axis looks integrating (K reaches 0): try --method inverse-dynamics" if integrating else ""
    for est in params[:3]:
        wide = _width_verdict(est)
        if wide is None or not ident[est.name].startswith("identified"):
            continue
        if est.name == "K" and integrating and jb_ok:
            ident["K"] = (
                f"identified as indistinguishable from 0 (K = {est.value:.3g} ± {est.stderr:.2g} N·m/rad): an "
                "integrating axis; if it was logged in closed loop, output error is biased: use "
                "--method inverse-dynamics"
            )
        else:
            ident[est.name] = wide + hint
    if s.unit_check:
        cols = [(lg.roll_column, lg.roll_unit) for lg in logs]
        msg = checks.unit_suspicion(cols, fit.J, fit.K, fit.B, s.reference)
        if msg is not None:
            raise IdentificationError(f"{logs[0].path}: {msg}")
    keep = [i for i, n in enumerate(names_cov) if n != "Td" or (Td is not None and td_free)]
    names_cov = [names_cov[i] for i in keep]
    cov_si = cov_si[np.ix_(keep, keep)]
    if s.bootstrap:
        draws = _bootstrap(data, fit, s, _md(s))
        params = [_with_bootstrap(p, draws[p.name]) for p in params]
    model = RollModel(fit.J, fit.K, fit.B, Td, Tm)
    fits, traces = [], []
    for lg, dd, r, yhat, st in zip(logs, data, fit.resid, fit.yhat, fit.states, strict=True):
        e = r[dd.mask]
        wt, ind = _tests(e, lg, s.lags, dd.q)
        fits.append(
            LogFit(
                lg.name,
                lg.path,
                lg.sha256,
                "estimation",
                lg.n,
                lg.Ts,
                "roll",
                nrmse_fit(dd.y[dd.mask], yhat[dd.mask]),
                float(np.sqrt(np.mean(e**2))),
                wt,
                ind,
                st,
            )
        )
        traces.append(Trace(lg.name, "estimation", "roll", block_mean(lg.t, dd.q)[: dd.y.size], dd.y, yhat))
    for lg in validation:
        if Td is None and checks.varies(lg.tau_m):
            notes.append(f"{lg.path}: validated with Td = 0 s (the delay was not identified)")
        window = time_scale(fit.J, fit.K, fit.B)
        rest, evidence = checks.initial_decision(lg, s.initial, window)
        offset, why = checks.offset_decision(lg, s.offset, s.initial, rest, window)
        initial[f"initial:{lg.name}"] = evidence
        initial[f"offset:{lg.name}"] = why
        q = residual_blocks(lg.Ts, s.block_hz, fit.J, fit.K, fit.B)
        yv, yhat, st = _validate_oe(model, lg, Td or 0.0, rest, q, offset)
        e = yv - yhat
        wt, ind = _tests(e, lg, s.lags, q)
        fits.append(
            LogFit(
                lg.name,
                lg.path,
                lg.sha256,
                "validation",
                lg.n,
                lg.Ts,
                "roll",
                nrmse_fit(yv, yhat),
                float(np.sqrt(np.mean(e**2))),
                wt,
                ind,
                st,
            )
        )
        traces.append(Trace(lg.name, "validation", "roll", block_mean(lg.t, q)[: yv.size], yv, yhat))
    ident["initial"] = s.initial
    ident.update(initial)
    return IdentResult(
        model=model,
        method=s.method,
        params=tuple(params),
        fits=tuple(fits),
        identifiability=ident,
        notes=tuple(notes),
        traces=tuple(traces),
        residual_sigma=math.sqrt(s2),
        settings=s,
        covariance=(tuple(names_cov), cov_si),
        uncertainty=dict(unc),
    )

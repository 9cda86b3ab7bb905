"""The top-level :func:`identify`: logs in, :class:`IdentResult` out."""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from cwstab.errors import IdentificationError
from cwstab.identify import checks
from cwstab.identify.fit import FitData, OEFit, block_mean, fit_output_error, refine
from cwstab.identify.invdyn import IDFit, fit_inverse_dynamics, predict_torque
from cwstab.identify.result import IdentResult, IdentSettings, LogFit, ParamEstimate, Trace
from cwstab.identify.uncertainty import CorrTest, corr_test, covariance, nrmse_fit
from cwstab.logs import LogWarning, RollLog, load_log
from cwstab.model import RollModel
from cwstab.ulog import UlogOptions, is_ulog, load_ulog
from cwstab.validate import FloatArray

Z95 = 1.959963984540054
TD_MAX_STDERR = 0.1
"""A fitted delay with a larger standard error (s) is reported as not identifiable."""
UNITS = {"J": "kg·m²", "K": "N·m/rad", "B": "N·m·s/rad", "Td": "s", "Tm": "s", "Fc": "N·m", "offset": "N·m"}
LR_LAG = 10.83
"""99.9 % quantile of χ²₁: the likelihood-ratio threshold for keeping a motor lag."""
CI_MAX_RATIO = 3.0
"""A parameter whose 95 % interval spans more than this factor (high/low) is not identified."""


def identify(
    logs: Sequence[RollLog], settings: IdentSettings | None = None, validation: Sequence[RollLog] = ()
) -> IdentResult:
    """Fit J, K, B (and Td where identifiable) jointly to ``logs``; score on ``validation``.

    Parameters
    ----------
    logs : sequence of RollLog
        Estimation logs (any mix of weight and motor tests); each gets its own initial state and offset.
    settings : IdentSettings, optional
    validation : sequence of RollLog
        Held-out logs: simulated with the fitted model (only their initial state and offset fitted).

    Raises
    ------
    IdentificationError
        No excitation, too little excitation, logs too short, saturated IMU, no convergence.
    """
    s = settings or IdentSettings()
    if not logs:
        raise IdentificationError("identify: no estimation logs given")
    t0 = time.perf_counter()
    checks.check_min_length(logs)
    # a torque already on at the first sample counts as a step only when the user states rest (--initial rest)
    checks.check_excitation(logs, [s.method == "output-error" and s.initial == "rest"] * len(logs))
    run = _identify_id if s.method == "inverse-dynamics" else _identify_oe
    # the fit's linear algebra is many small BLAS calls: threads only add start-up and, on a busy
    # machine, contention (measured 5-10x slower with 2 OpenBLAS threads on 2 loaded cores)
    with threadpool_limits(limits=1, user_api="blas"):
        result = run(logs, s, validation)
    sources = {lg.path: dict(lg.source) for lg in (*logs, *validation) if lg.source}
    return dataclasses.replace(result, elapsed_s=time.perf_counter() - t0, sources=sources)


def _interval(name: str, value: float, se: float, log_scale: bool) -> ParamEstimate:
    if log_scale and value > 0:
        rel = min(se / value, 300.0)
        lo, hi = value * math.exp(-Z95 * rel), value * math.exp(Z95 * rel)
    else:
        lo, hi = value - Z95 * se, value + Z95 * se
        if name in ("K", "Td", "Tm"):
            lo = max(lo, 0.0)
    return ParamEstimate(name, float(value), float(se), float(lo), float(hi), UNITS.get(name, ""))


def block_factor(Ts: float, block_hz: float) -> int:
    """Samples per block for the residual of a log sampled at ``Ts`` (1 up to ``block_hz``)."""
    return max(1, math.floor(1.0 / (Ts * block_hz) + 1e-9))


def _fit_data(logs: Sequence[RollLog], s: IdentSettings) -> tuple[list[FitData], list[str], dict[str, str]]:
    data, notes, initial = [], [], {}
    for lg in logs:
        mask, note = checks.saturation_mask(lg)
        if note:
            notes.append(note)
        rest, evidence = checks.initial_decision(lg, s.initial)
        initial[f"initial:{lg.name}"] = evidence
        q = block_factor(lg.Ts, s.block_hz)
        nb = lg.n // q
        m = mask[: nb * q].reshape(-1, q).all(axis=1) if q > 1 else mask
        y = block_mean(lg.theta, q)[:nb]
        data.append(FitData(lg.name, lg.Ts, y, lg.tau_m, lg.tau_d, np.asarray(m, dtype=bool), q, rest))
    return data, notes, initial


def _tests(e: FloatArray, lg: RollLog, lags: int, q: int = 1) -> tuple[CorrTest, CorrTest | None]:
    """Whiteness of ``e`` and its independence from the log's varying input (motor, else disturbance)."""
    u = lg.tau_m if checks.varies(lg.tau_m) else (lg.tau_d if checks.varies(lg.tau_d) else None)
    if u is not None:
        u = block_mean(u, q)
    return corr_test(e, lags=lags), (corr_test(e, u[: e.size], lags=lags) if u is not None else None)


def _validate_oe(
    model: RollModel, lg: RollLog, Td: float, rest: bool, q: int
) -> tuple[FloatArray, FloatArray, tuple[float, float, float]]:
    """Simulate a validation log; fit only its initial state and offset. Returns (y, ŷ, state) at block level."""
    dd = FitData(lg.name, lg.Ts, block_mean(lg.theta, q)[: lg.n // q], lg.tau_m, lg.tau_d, np.ones(1, bool), q, rest)
    forced, f0, f1 = dd.responses(model.K / model.J, model.B / model.J, Td, model.Tm)
    X = dd.free_columns(f0, f1)
    coef, *_ = np.linalg.lstsq(X, dd.y - forced / model.J, rcond=None)
    st = (0.0, 0.0, float(coef[0])) if rest else (float(coef[0]), float(coef[1]), float(coef[2]))
    return dd.y, forced / model.J + X @ coef, st


def _with_bootstrap(p: ParamEstimate, draws: FloatArray) -> ParamEstimate:
    """Bootstrap standard error and a normal-approximation 95 % interval ``value ± 1.96 se*``.

    (Percentiles of a few dozen replicates under-cover: 82–90 % measured with 50; see docs.)
    """
    se = float(np.std(draws, ddof=1)) if draws.size > 1 else 0.0
    lo, hi = p.value - Z95 * se, p.value + Z95 * se
    if p.name in ("K", "Td", "Tm"):
        lo = max(lo, 0.0)
    return dataclasses.replace(p, boot_stderr=se, boot_low=lo, boot_high=hi)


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
            max_lag=s.max_lag_s,
        )
        for k, v in (("J", f.J), ("K", f.K), ("B", f.B), ("Td", f.Td), ("Tm", f.Tm)):
            draws[k].append(v)
    return {k: np.array(v) for k, v in draws.items()}


def _physical_cov(fit: OEFit, cov: FloatArray) -> tuple[list[str], FloatArray]:
    """Covariance of (J, K, B[, Td][, Tm]) in SI units from that of the optimiser's vector."""
    names = ["J", "K", "B", *(["Td"] if fit.td_free else []), *(["Tm"] if fit.tm_free else [])]
    D = np.array([fit.J, fit.k_scale, fit.B, *([1.0] * (len(names) - 3))])
    p = len(names)
    T = np.diag(D)
    if fit.td_free and fit.tm_free:  # the optimiser's S = Td + Tm: Td = S − Tm
        T[3, 4] = -1.0
    c = T @ cov[:p, :p] @ T.T
    return names, 0.5 * (c + c.T)


def _rss(fit: OEFit, data: Sequence[FitData]) -> tuple[float, int]:
    r = np.concatenate([w * e[d.mask] for w, e, d in zip(fit.weights, fit.resid, data, strict=True)])
    return float(r @ r), int(r.size)


def _lr_stat(lag: OEFit, nolag: OEFit, data: Sequence[FitData]) -> float:
    """Likelihood-ratio statistic ``N log(RSS₀/RSS₁)`` of the lag (≈ χ²₁ under no lag, Gaussian noise)."""
    r1, n = _rss(lag, data)
    r0, _ = _rss(nolag, data)
    return float(n * math.log(max(r0, 1e-300) / max(r1, 1e-300)))


def _lag_verdict(fit: OEFit, names: list[str], cov: FloatArray, max_lag: float, lr: float) -> tuple[bool, str]:
    """Whether the fitted motor lag is identified, and why (its own check: told apart from the delay?).

    Kept only when (1) not on the search bound, (2) the fit with the lag is better than the fit with
    the delay alone by a likelihood-ratio statistic above the 99.9 % χ²₁ quantile (the Jacobian interval
    alone is too optimistic near Tm = 0, where the lag is first indistinguishable from extra delay),
    and (3) its 95 % interval excludes 0 and spans at most :data:`CI_MAX_RATIO`."""
    i = names.index("Tm")
    se = math.sqrt(max(cov[i, i], 0.0))
    lo, hi = fit.Tm - Z95 * se, fit.Tm + Z95 * se
    corr = ""
    if "Td" in names:
        j = names.index("Td")
        den = math.sqrt(max(cov[i, i] * cov[j, j], 1e-300))
        corr = f", correlation with Td {cov[i, j] / den:+.3f}"
    what = f"Tm = {fit.Tm:.4g} ± {se:.2g} s (95 % [{max(lo, 0.0):.3g}, {hi:.3g}] s{corr}; LR {lr:.3g})"
    if "Tm" in fit.at_bound:
        return False, (
            f"not identified: {what} reached the search bound --max-lag {max_lag:g} s; widen --max-lag "
            "if the motor really is that slow"
        )
    if lr < LR_LAG:
        return False, (
            f"not identified: {what}: the lag does not fit better than extra delay (likelihood ratio < {LR_LAG:g}); "
            "it is fitted as part of Td"
        )
    if lo <= 0.0:
        return False, (
            f"not identified: {what} cannot be told apart from the delay (the interval reaches 0); the lag is "
            "fitted as part of Td"
        )
    if hi / lo > CI_MAX_RATIO:
        return False, (
            f"not identified: {what}: the 95 % interval spans more than a factor {CI_MAX_RATIO:g}; the lag is "
            "fitted as part of Td"
        )
    return True, f"identified ({what})"


def _width_verdict(p: ParamEstimate) -> str | None:
    """A reason when the 95 % interval of ``p`` is wider than :data:`CI_MAX_RATIO` (high/low)."""
    if p.low > 0 and p.high / p.low <= CI_MAX_RATIO:
        return None
    if p.low <= 0:
        return f"not identified: its 95 % interval [{p.low:.3g}, {p.high:.3g}] {p.unit} reaches 0"
    return (
        f"not identified: its 95 % interval [{p.low:.4g}, {p.high:.4g}] {p.unit} spans a factor "
        f"{p.high / p.low:.3g} > {CI_MAX_RATIO:g}"
    )


def _identify_oe(logs: Sequence[RollLog], s: IdentSettings, validation: Sequence[RollLog]) -> IdentResult:
    for lg in (*logs, *validation):
        checks.check_roll_range(lg)
    data, notes, initial = _fit_data(logs, s)
    ident: dict[str, str] = {"J": "identified", "K": "identified", "B": "identified"}
    if s.delay is not None:
        td_free, fixed_td = False, s.delay
        ident["Td"] = f"fixed at {s.delay:g} s by --delay"
    else:
        td_free, why = checks.delay_identifiable(logs, [dd.rest for dd in data])
        fixed_td = 0.0
        ident["Td"] = f"identified ({why})" if td_free else why
    tm_free = s.lag == "auto" and td_free
    free_at_step = [lg.path for lg, dd in zip(logs, data, strict=True) if not dd.rest and checks.starts_at_step(lg)]
    try:
        fit = fit_output_error(
            data, td_free=td_free, fixed_td=fixed_td, max_delay=s.max_delay_s, tm_free=tm_free, max_lag=s.max_lag_s
        )
        resid = [r[d.mask] for r, d in zip(fit.resid, data, strict=True)]
        checks.check_snr([lg.path for lg in logs], fit.forced, resid)
    except IdentificationError:
        if free_at_step:
            raise IdentificationError(f"{free_at_step[0]}: {checks.STEP_AT_START}") from None
        raise
    for path in free_at_step:
        notes.append(f"{path}: the torque is already on at the first sample; it is taken as held before the log")

    def cov_of(f: OEFit) -> tuple[FloatArray, float]:
        wres = np.concatenate([w * r[d.mask] for w, r, d in zip(f.weights, f.resid, data, strict=True)])
        return covariance(f.jac, wres)

    cov, s2 = cov_of(fit)
    if tm_free:
        names, pcov = _physical_cov(fit, cov)
        nolag = refine(
            data,
            (fit.J, fit.K, fit.B, fit.Td + fit.Tm),
            td_free=td_free,
            max_delay=s.max_delay_s,
            weights=fit.weights,
            k_scale=fit.k_scale,
        )
        ok, why = _lag_verdict(fit, names, pcov, s.max_lag_s, _lr_stat(fit, nolag, data))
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
    checks.check_duration(logs, fit.K, fit.J, fit.B, fit.Td if td_free else 0.0, integrating=integrating)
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
                f"not identified: Td reached the search bound --max-delay {s.max_delay_s:g} s (the true delay may "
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
        draws = _bootstrap(data, fit, s, s.max_delay_s)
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
        rest, evidence = checks.initial_decision(lg, s.initial)
        initial[f"initial:{lg.name}"] = evidence
        q = block_factor(lg.Ts, s.block_hz)
        yv, yhat, st = _validate_oe(model, lg, Td or 0.0, rest, q)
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
    )


def _identify_id(logs: Sequence[RollLog], s: IdentSettings, validation: Sequence[RollLog]) -> IdentResult:
    Td = s.delay or 0.0
    fit: IDFit = fit_inverse_dynamics(logs, coulomb=s.coulomb, stiffness=s.stiffness, cutoff_hz=s.id_cutoff_hz, Td=Td)
    ident = {"J": "identified", "B": "identified"}
    ident["K"] = "identified" if s.stiffness else "fixed at 0 (--no-stiffness: an integrating axis)"
    ident["Td"] = (
        f"fixed at {s.delay:g} s by --delay"
        if s.delay is not None
        else "not estimated: the inverse-dynamics method takes the delay from --delay"
    )
    K = max(fit.value("K"), 0.0)
    names_cov = [n for n in ("J", "K", "B") if n in fit.names]
    ix = [fit.names.index(n) for n in names_cov]
    cov_id = fit.cov[np.ix_(ix, ix)]
    params = [_interval(n, fit.value(n), fit.stderr(n), n in ("J", "B")) for n in ("J", "K", "B") if n in fit.names]
    if not s.stiffness:
        params.insert(1, ParamEstimate("K", 0.0, 0.0, 0.0, 0.0, UNITS["K"]))
    extra = tuple(_interval(n, fit.value(n), fit.stderr(n), False) for n in ("Fc", "offset") if n in fit.names)
    notes = [] if fit.value("K") >= 0 else [f"K estimate {fit.value('K'):.3g} < 0 clipped to 0 in [model]"]
    model = RollModel(fit.value("J"), K, max(fit.value("B"), 0.0), s.delay)
    fits, traces = [], []
    pairs = [(lg, "estimation", fit.t[i], fit.tau[i], fit.tau_hat[i]) for i, lg in enumerate(logs)]
    pairs += [(lg, "validation", *predict_torque(fit, lg, Td)) for lg in validation]
    for lg, role, t, tau, tau_hat in pairs:
        e = tau - tau_hat
        wt = corr_test(e, lags=s.lags)
        ind = corr_test(e, tau, lags=s.lags)
        fits.append(
            LogFit(
                lg.name,
                lg.path,
                lg.sha256,
                role,
                lg.n,
                lg.Ts,
                "torque",
                nrmse_fit(tau, tau_hat),
                float(np.sqrt(np.mean(e**2))),
                wt,
                ind,
            )
        )
        traces.append(Trace(lg.name, role, "torque", t, tau, tau_hat))
    return IdentResult(
        model=model,
        method=s.method,
        params=tuple(params),
        fits=tuple(fits),
        identifiability=ident,
        notes=tuple(notes),
        extra=extra,
        traces=tuple(traces),
        residual_sigma=float(
            np.sqrt(np.mean(np.concatenate([a - b for a, b in zip(fit.tau, fit.tau_hat, strict=True)]) ** 2))
        ),
        settings=s,
        covariance=(tuple(names_cov), 0.5 * (cov_id + cov_id.T)),
    )


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and a.samefile(b))
    except OSError:
        return False


def check_outputs(inputs: Sequence[Path | str], out: Path | str | None, report: Path | str | None) -> None:
    """Refuse an ``--out`` that is a directory or the same file as an input, and a ``--report`` that is a file."""
    if out is not None:
        o = Path(out)
        if o.is_dir():
            raise IdentificationError(f"--out {o}: is a directory (expected the path of model.toml)")
        for p in inputs:
            if _same_file(o, Path(p)):
                raise IdentificationError(f"--out {o}: the same path as an input log; the log would be overwritten")
    if report is not None and Path(report).exists() and not Path(report).is_dir():
        raise IdentificationError(f"--report {report}: exists and is not a directory")


def identify_files(
    paths: Sequence[Path | str],
    settings: IdentSettings | None = None,
    *,
    validate: Sequence[Path | str] = (),
    columns: Mapping[str, str] | None = None,
    resample: bool = False,
    out: Path | str | None = None,
    report: Path | str | None = None,
    ulog: UlogOptions | None = None,
) -> IdentResult:
    """Load the logs, identify, and write ``model.toml`` / the report (only if everything succeeded).

    The loader's repair notes (``--resample``) are added to the result's notes. ``.ulg`` files are read
    as PX4 flight logs with ``ulog`` (signals, scale and span; see :mod:`cwstab.ulog`).
    """
    from cwstab.identify.io import write_model_toml
    from cwstab.identify.report import write_report

    s = settings or IdentSettings()
    check_outputs([*paths, *validate], out, report)
    load_notes: list[str] = []

    def load(p: Path | str) -> RollLog:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LogWarning)
            if is_ulog(p):
                o = ulog or UlogOptions()
                lg = load_ulog(
                    p, roll=o.roll, torque=o.torque, torque_scale=o.torque_scale, t_from=o.t_from, t_to=o.t_to
                )
            else:
                lg = load_log(p, columns, arm_m=s.arm_m, resample=resample)
        load_notes.extend(lg.notes)
        return lg

    # numerical warnings (overflow in a wild start point, ...) are collected, never printed before an error line
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        logs = [load(p) for p in paths]
        val = [load(p) for p in validate]
        res = identify(logs, s, val)
    numeric = sorted({f"numerical warning during the fit: {w.message}" for w in caught})
    res = dataclasses.replace(res, notes=(*load_notes, *res.notes, *numeric))
    if report is not None:
        write_report(res, report)
    if out is not None:
        write_model_toml(res, out)
    if not res.usable:
        bad = next(k for k in ("J", "K", "B") if res.identifiability[k].startswith("not identified"))
        where = f" (written to {out} for the record; design refuses it)" if out is not None else ""
        raise IdentificationError(f"{logs[0].path}: {bad} {res.identifiability[bad]}{where}")
    return res

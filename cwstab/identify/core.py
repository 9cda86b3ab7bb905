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
from cwstab.identify.fit import FitData, OEFit, fit_output_error, refine
from cwstab.identify.invdyn import IDFit, fit_inverse_dynamics, predict_torque
from cwstab.identify.result import IdentResult, IdentSettings, LogFit, ParamEstimate, Trace
from cwstab.identify.sim import unit_responses
from cwstab.identify.uncertainty import CorrTest, corr_test, covariance, nrmse_fit
from cwstab.logs import LogWarning, RollLog, load_log
from cwstab.model import RollModel
from cwstab.validate import FloatArray

Z95 = 1.959963984540054
TD_MAX_STDERR = 0.1
"""A fitted delay with a larger standard error (s) is reported as not identifiable."""
UNITS = {"J": "kg·m²", "K": "N·m/rad", "B": "N·m·s/rad", "Td": "s", "Fc": "N·m", "offset": "N·m"}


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
    checks.check_excitation(logs)
    run = _identify_id if s.method == "inverse-dynamics" else _identify_oe
    # the fit's linear algebra is many small BLAS calls: threads only add start-up and, on a busy
    # machine, contention (measured 5-10x slower with 2 OpenBLAS threads on 2 loaded cores)
    with threadpool_limits(limits=1, user_api="blas"):
        result = run(logs, s, validation)
    return dataclasses.replace(result, elapsed_s=time.perf_counter() - t0)


def _interval(name: str, value: float, se: float, log_scale: bool) -> ParamEstimate:
    if log_scale and value > 0:
        rel = se / value
        lo, hi = value * math.exp(-Z95 * rel), value * math.exp(Z95 * rel)
    else:
        lo, hi = value - Z95 * se, value + Z95 * se
        if name in ("K", "Td"):
            lo = max(lo, 0.0)
    return ParamEstimate(name, float(value), float(se), float(lo), float(hi), UNITS.get(name, ""))


def _fit_data(logs: Sequence[RollLog]) -> tuple[list[FitData], list[str]]:
    data, notes = [], []
    for lg in logs:
        mask, note = checks.saturation_mask(lg)
        if note:
            notes.append(note)
        data.append(FitData(lg.name, lg.Ts, lg.theta, lg.tau_m, lg.tau_d, mask))
    return data, notes


def _tests(e: FloatArray, lg: RollLog, lags: int) -> tuple[CorrTest, CorrTest | None]:
    """Whiteness of ``e`` and its independence from the log's varying input (motor, else disturbance)."""
    u = lg.tau_m if checks.varies(lg.tau_m) else (lg.tau_d if checks.varies(lg.tau_d) else None)
    return corr_test(e, lags=lags), (corr_test(e, u[: e.size], lags=lags) if u is not None else None)


def _validate_oe(model: RollModel, lg: RollLog, Td: float) -> tuple[FloatArray, tuple[float, float, float]]:
    """Simulate a validation log; fit only its initial state and offset. Returns (ŷ, state)."""
    forced, f0, f1 = unit_responses(model.K / model.J, model.B / model.J, Td, lg.Ts, lg.tau_m, lg.tau_d)
    X = np.column_stack((f0, f1, np.ones_like(f0)))
    coef, *_ = np.linalg.lstsq(X, lg.theta - forced / model.J, rcond=None)
    return forced / model.J + X @ coef, (float(coef[0]), float(coef[1]), float(coef[2]))


def _with_bootstrap(p: ParamEstimate, draws: FloatArray) -> ParamEstimate:
    """Bootstrap standard error and a normal-approximation 95 % interval ``value ± 1.96 se*``.

    (Percentiles of a few dozen replicates under-cover: 82–90 % measured with 50; see docs.)
    """
    se = float(np.std(draws, ddof=1)) if draws.size > 1 else 0.0
    lo, hi = p.value - Z95 * se, p.value + Z95 * se
    if p.name in ("K", "Td"):
        lo = max(lo, 0.0)
    return dataclasses.replace(p, boot_stderr=se, boot_low=lo, boot_high=hi)


def _bootstrap(data: list[FitData], fit: OEFit, s: IdentSettings, max_delay: float) -> dict[str, FloatArray]:
    rng = np.random.default_rng(s.seed)
    draws: dict[str, list[float]] = {"J": [], "K": [], "B": [], "Td": []}
    for _ in range(s.bootstrap):
        boot = []
        for dd, yhat, r in zip(data, fit.yhat, fit.resid, strict=True):
            e = r[dd.mask]
            ystar = yhat.copy()
            ystar[dd.mask] = yhat[dd.mask] + rng.choice(e, size=e.size, replace=True)
            boot.append(FitData(dd.name, dd.Ts, ystar, dd.u, dd.d, dd.mask))
        f = refine(
            boot,
            (fit.J, fit.K, fit.B, fit.Td),
            td_free=fit.td_free,
            max_delay=max_delay,
            weights=fit.weights,
            x0=fit.x,
            max_nfev=50,
            k_scale=fit.k_scale,
        )
        for k, v in (("J", f.J), ("K", f.K), ("B", f.B), ("Td", f.Td)):
            draws[k].append(v)
    return {k: np.array(v) for k, v in draws.items()}


def _identify_oe(logs: Sequence[RollLog], s: IdentSettings, validation: Sequence[RollLog]) -> IdentResult:
    data, notes = _fit_data(logs)
    ident: dict[str, str] = {"J": "identified", "K": "identified", "B": "identified"}
    if s.delay is not None:
        td_free, fixed_td = False, s.delay
        ident["Td"] = f"fixed at {s.delay:g} s by --delay"
    else:
        td_free, why = checks.delay_identifiable(logs)
        fixed_td = 0.0
        ident["Td"] = f"identified ({why})" if td_free else why
    fit = fit_output_error(data, td_free=td_free, fixed_td=fixed_td, max_delay=s.max_delay_s)
    checks.check_snr([lg.path for lg in logs], fit.forced, [r[d.mask] for r, d in zip(fit.resid, data, strict=True)])
    wres = np.concatenate([w * r[d.mask] for w, r, d in zip(fit.weights, fit.resid, data, strict=True)])
    cov, s2 = covariance(fit.jac, wres)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    integrating = fit.K - Z95 * fit.k_scale * se[1] <= 0.0
    checks.check_duration(logs, fit.K, fit.J, fit.B, fit.Td if td_free else 0.0, integrating=integrating)
    params = [
        _interval("J", fit.J, fit.J * se[0], True),
        _interval("K", fit.K, fit.k_scale * se[1], False),
        _interval("B", fit.B, fit.B * se[2], True),
    ]
    Td: float | None = fit.Td if td_free else s.delay
    if td_free:
        td_est = _interval("Td", fit.Td, float(se[3]), False)
        if td_est.stderr > TD_MAX_STDERR:
            ident["Td"] = (
                f"delay not identifiable: the motor excitation is too small (standard error {td_est.stderr:.3g} s "
                f"> {TD_MAX_STDERR:g} s); give --delay or use larger motor steps"
            )
            Td = None
        else:
            params.append(td_est)
    names_cov = ["J", "K", "B", *(["Td"] if Td is not None and td_free else [])]
    D = np.array([fit.J, fit.k_scale, fit.B, 1.0])[: len(names_cov)]
    cov_si = cov[: len(names_cov), : len(names_cov)] * np.outer(D, D)
    if s.bootstrap:
        draws = _bootstrap(data, fit, s, s.max_delay_s)
        params = [_with_bootstrap(p, draws[p.name]) for p in params]
    model = RollModel(fit.J, fit.K, fit.B, Td)
    fits, traces = [], []
    for lg, dd, r, yhat, st in zip(logs, data, fit.resid, fit.yhat, fit.states, strict=True):
        e = r[dd.mask]
        wt, ind = _tests(e, lg, s.lags)
        fits.append(
            LogFit(
                lg.name,
                lg.path,
                lg.sha256,
                "estimation",
                lg.n,
                lg.Ts,
                "roll",
                nrmse_fit(lg.theta[dd.mask], yhat[dd.mask]),
                float(np.sqrt(np.mean(e**2))),
                wt,
                ind,
                st,
            )
        )
        traces.append(Trace(lg.name, "estimation", "roll", lg.t, lg.theta, yhat))
    for lg in validation:
        if Td is None and checks.varies(lg.tau_m):
            notes.append(f"{lg.path}: validated with Td = 0 s (the delay was not identified)")
        yhat, st = _validate_oe(model, lg, Td or 0.0)
        e = lg.theta - yhat
        wt, ind = _tests(e, lg, s.lags)
        fits.append(
            LogFit(
                lg.name,
                lg.path,
                lg.sha256,
                "validation",
                lg.n,
                lg.Ts,
                "roll",
                nrmse_fit(lg.theta, yhat),
                float(np.sqrt(np.mean(e**2))),
                wt,
                ind,
                st,
            )
        )
        traces.append(Trace(lg.name, "validation", "roll", lg.t, lg.theta, yhat))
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
        covariance=(tuple(names_cov), 0.5 * (cov_si + cov_si.T)),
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


def identify_files(
    paths: Sequence[Path | str],
    settings: IdentSettings | None = None,
    *,
    validate: Sequence[Path | str] = (),
    columns: Mapping[str, str] | None = None,
    resample: bool = False,
    out: Path | str | None = None,
    report: Path | str | None = None,
) -> IdentResult:
    """Load the logs, identify, and write ``model.toml`` / the report (only if everything succeeded).

    The loader's repair notes (``--resample``) are added to the result's notes.
    """
    from cwstab.identify.io import write_model_toml
    from cwstab.identify.report import write_report

    s = settings or IdentSettings()
    load_notes: list[str] = []

    def load(p: Path | str) -> RollLog:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LogWarning)
            lg = load_log(p, columns, arm_m=s.arm_m, resample=resample)
        load_notes.extend(lg.notes)
        return lg

    logs = [load(p) for p in paths]
    val = [load(p) for p in validate]
    res = identify(logs, s, val)
    res = dataclasses.replace(res, notes=(*load_notes, *res.notes))
    if report is not None:
        write_report(res, report)
    if out is not None:
        write_model_toml(res, out)
    return res

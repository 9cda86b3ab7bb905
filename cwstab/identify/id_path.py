"""The inverse-dynamics path of :func:`cwstab.identify.identify` (the fit itself: :mod:`cwstab.identify.invdyn`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cwstab.identify.invdyn import IDFit, fit_inverse_dynamics, predict_torque
from cwstab.identify.result import IdentResult, IdentSettings, LogFit, ParamEstimate, Trace
from cwstab.identify.uncertainty import corr_test, nrmse_fit
from cwstab.identify.verdicts import UNITS, _interval
from cwstab.logs import RollLog
from cwstab.model import RollModel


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

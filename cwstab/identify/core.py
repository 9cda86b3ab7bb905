"""The top-level :func:`identify`: logs in, :class:`IdentResult` out (the paths: ``oe.py``, ``id_path.py``)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

from threadpoolctl import threadpool_limits

from cwstab.errors import IdentificationError
from cwstab.identify import checks
from cwstab.identify.diagnose import diagnose
from cwstab.identify.id_path import _identify_id
from cwstab.identify.noise_logs import identify_noise
from cwstab.identify.oe import _identify_oe
from cwstab.identify.result import IdentResult, IdentSettings
from cwstab.identify.verdicts import refusals
from cwstab.logs import RollLog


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
    # a torque already on at the first sample counts as a step when the log starts at rest (--initial rest, or auto
    # deciding a switch-on step), whatever the method
    checks.check_excitation(logs, [checks.initial_decision(lg, s.initial)[0] for lg in logs])
    run = _identify_id if s.method == "inverse-dynamics" else _identify_oe
    # the fit's linear algebra is many small BLAS calls: threads only add start-up and, on a busy
    # machine, contention (measured 5-10x slower with 2 OpenBLAS threads on 2 loaded cores)
    with threadpool_limits(limits=1, user_api="blas"):
        result = run(logs, s, validation)
    sources = {lg.path: dict(lg.source) for lg in (*logs, *validation) if lg.source}
    result = diagnose(refusals(result))
    noise = identify_noise(logs, result.traces)
    return dataclasses.replace(result, elapsed_s=time.perf_counter() - t0, sources=sources, noise=noise)

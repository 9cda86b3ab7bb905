"""Property: the loader returns clean, uniformly sampled data or raises LogError — nothing else."""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cwstab.errors import LogError
from cwstab.logs import LogWarning, load_log

cell = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32).map(lambda v: f"{v:g}"),
    st.sampled_from(["", "abc", "1e400", "-0", " 3 ", "1,5", '"2"', "0x10", "1_0"]),
    st.integers(-5, 5).map(str),
)


@st.composite
def csv_text(draw: st.DrawFn) -> str:
    header = draw(
        st.sampled_from(
            [
                "time_s,roll_rad,motor_torque_Nm",
                "time_s,roll_deg,motor_torque_Nm,disturbance_torque_Nm",
                "time_s,roll_rad",
                "t,roll_rad,motor_torque_Nm",
                "",
            ]
        )
    )
    ncol = max(1, header.count(",") + 1)
    n = draw(st.integers(0, 40))
    Ts = draw(st.sampled_from([0.01, 0.02, 0.1]))
    rows = []
    for k in range(n):
        t = k * Ts if not draw(st.booleans()) or n < 3 else draw(st.floats(-1, 1)) + k * Ts
        t_cell = f"{t:.6f}" if draw(st.integers(0, 9)) else draw(cell)
        rest = [
            draw(cell) if draw(st.integers(0, 9)) == 0 else f"{draw(st.floats(-1, 1)):.4g}" for _ in range(ncol - 1)
        ]
        if draw(st.integers(0, 30)) == 0:
            rest = rest[:-1]
        rows.append(",".join([t_cell, *rest]))
    return "\n".join([header, *rows]) + "\n"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=csv_text(), resample=st.booleans())
def test_loader_returns_clean_data_or_raises_log_error(text: str, resample: bool) -> None:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "log.csv"
        p.write_text(text, encoding="utf-8")
        message = ""
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", LogWarning)
                log = load_log(p, resample=resample)
        except LogError as exc:
            message = str(exc)
    if message:
        assert "\n" not in message
        return
    for v in (log.t, log.theta, log.tau_m, log.tau_d):
        assert v.shape == (log.n,)
        assert np.all(np.isfinite(v))
    assert log.n >= 20
    assert log.Ts > 0
    assert np.allclose(np.diff(log.t), log.Ts, rtol=0.05)

"""The ranges in which cwstab's numerics mean something, checked before any computation.

Every setting and model parameter has a range in its own check (config/, model.py,
scenarios.py, docs/ranges.md); this module holds the checks that need the model *and* the
settings together, i.e. the relation between the physics and the sample time and horizon:

* ``Td / mpc.Ts <= MAX_DELAY_SAMPLES`` (5 s at the default Ts = 0.1 s) — the delay buffer and
  every matrix of the design that grows with it (the prediction past the delay, the delay chain
  of the closed-loop review, the C arrays) stay small; ``--delay 1e6`` would ask for terabytes,
  ``--delay 30`` for minutes of design review;
* an LP (``cwstab limit``) of at most :data:`MAX_LP_COEFFICIENTS` dense coefficients (window samples ×
  (window samples + free commands)): ``mpc.Ts = 1e-4`` or a 10-hour scenario would ask for hundreds of GiB; the refusal
  states the size the LP would take;
* a closed-loop run of at most :data:`MAX_RUN_SAMPLES` controller samples and a batch (``sweep``,
  ``tune``) of at most :data:`MAX_BATCH_ELEMENTS` samples × plants per chunk, refused with the size;
* ``sqrt(K/J) · Ts <= MAX_OMEGA_TS`` and ``(B/J) · Ts <= MAX_DAMPING_TS`` — the sample time
  must resolve the roll mode; beyond, the discrete model is all rounding (e^{A·Ts} either
  aliases a fast oscillation many times over or is zero to machine precision).
"""

from __future__ import annotations

import math

from cwstab.config import Settings
from cwstab.errors import ConfigError, ModelError
from cwstab.model import RollModel

MAX_DELAY_SAMPLES = 50
"""The delay may be at most this many controller samples long."""
MAX_LP_COEFFICIENTS = 20_000_000
"""Largest dense LP of ``cwstab limit``: window samples × (window samples + free commands), 153 MiB
of float64 (cvxpy's copies take a few times that); about 440 s of window at Ts = 0.1 s. The default
scenarios' largest is 500 × 600 (step_15lb)."""
MAX_RUN_SAMPLES = 10_000_000
"""Longest closed-loop run, controller samples (10 h at 278 Hz; a run keeps about eight float64
arrays of this length: 610 MiB)."""
MAX_BATCH_ELEMENTS = 20_000_000
"""Largest batched run (a sweep or tune chunk): samples × plants (three float64 arrays of 153 MiB
each); the default sweep chunk of a 115 s scenario is 1 151 × 250."""
MAX_OMEGA_TS = 100.0
"""Largest natural frequency times sample time, rad."""
MAX_DAMPING_TS = 1000.0
"""Largest (B/J)·Ts."""


def check_model_for_settings(
    model: RollModel, settings: Settings, *, Ts: float | None = None, delay: bool = True
) -> None:
    """Refuse a model the sampled design cannot represent meaningfully (see the module docstring).

    Parameters
    ----------
    model : RollModel
        The design model.
    settings : Settings
        Its ``mpc.Ts`` and ``mpc.Np`` set the horizon.
    Ts : float, optional
        The sample time to check the mode against (default ``settings.mpc.Ts``).
    delay : bool
        Also check the delay against the horizon (not for a simulated plant).

    Raises
    ------
    ModelError
        Naming the parameter and the accepted range.
    """
    Ts = settings.mpc.Ts if Ts is None else Ts
    longest = MAX_DELAY_SAMPLES * settings.mpc.Ts
    if delay and model.Td is not None and model.Td > longest * (1 + 1e-12):
        raise ModelError(
            f"Td: expected <= {MAX_DELAY_SAMPLES} samples of mpc.Ts = {longest:g} s "
            f"(a longer delay needs a longer mpc.Ts), got {model.Td:g} s"
        )
    wn_ts = math.sqrt(model.K / model.J) * Ts
    if wn_ts > MAX_OMEGA_TS:
        raise ModelError(
            f"K/J: expected sqrt(K/J)·Ts <= {MAX_OMEGA_TS:g} (the sample time must resolve the roll mode), "
            f"got {wn_ts:.3g} (K = {model.K:g}, J = {model.J:g}, Ts = {Ts:g})"
        )
    d_ts = model.B / model.J * Ts
    if d_ts > MAX_DAMPING_TS:
        raise ModelError(
            f"B/J: expected (B/J)·Ts <= {MAX_DAMPING_TS:g}, got {d_ts:.3g} "
            f"(B = {model.B:g}, J = {model.J:g}, Ts = {Ts:g})"
        )


def check_lp_size(what: str, rows: int, cols: int, hint: str) -> None:
    """Refuse an LP larger than :data:`MAX_LP_COEFFICIENTS`, stating the size it would take.

    Parameters
    ----------
    what : str
        The LP (e.g. ``"limit: scenario 'x', edge at 1 s"``).
    rows, cols : int
        Its dense coefficient matrix's shape.
    hint : str
        What to change.

    Raises
    ------
    ConfigError
        ``rows × cols`` is above the budget.
    """
    n = rows * cols
    if n > MAX_LP_COEFFICIENTS:
        raise ConfigError(
            f"{what}: the LP would have {rows} × {cols} = {n:.3g} coefficients ({_bytes(8 * n)} as float64), "
            f"more than the budget of {MAX_LP_COEFFICIENTS:.3g} ({_bytes(8 * MAX_LP_COEFFICIENTS)}); {hint}"
        )


def _bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} TiB"  # pragma: no cover


def check_run_samples(what: str, n: int, Ts: float, rows: int = 1) -> None:
    """Refuse a closed-loop run of ``n`` samples at ``Ts`` (s) over ``rows`` plants beyond the budgets.

    Parameters
    ----------
    what : str
        The run (controller name).
    n : int
        Its samples.
    Ts : float
        Its sample time, s.
    rows : int
        Plants run together (1: a single run; a batch: :data:`MAX_BATCH_ELEMENTS` applies).

    Raises
    ------
    ConfigError
        Stating the size the run would take and the budget.
    """
    if n > MAX_RUN_SAMPLES:
        raise ConfigError(
            f"{what}: the run would have {n:.4g} samples of Ts = {Ts:g} s ({_bytes(8.0 * 8 * n)} of trajectories), "
            f"more than the budget of {MAX_RUN_SAMPLES:.3g} samples; raise the sample time or shorten the scenario"
        )
    if rows > 1 and n * rows > MAX_BATCH_ELEMENTS:
        raise ConfigError(
            f"{what}: the batch would have {n} samples × {rows} plants = {n * rows:.3g} "
            f"({_bytes(3 * 8.0 * n * rows)} of trajectories), more than the budget of {MAX_BATCH_ELEMENTS:.3g}; "
            f"run at most {max(1, MAX_BATCH_ELEMENTS // n)} plants together ([sweep] chunk_size, "
            "[tune] ensemble_samples) or shorten the scenario"
        )

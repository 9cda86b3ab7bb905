"""The physical limit: the least settling time and the least peak any controller could reach.

An *oracle* knows the disturbance the moment it starts. Its torque is still piecewise constant at
the controller's sample time Ts, bounded by ±τmax, and waits out the plant's (possibly fractional)
input delay Td; with a *reaction time* t_r the command may change only at samples t_k >= t_e + t_r
after a disturbance edge t_e (0 = the oracle; Ts = the earliest a sampled controller that sees the
edge in its next measurement can act; more = a detection delay).

Per disturbance edge (the same windows as :mod:`cwstab.metrics`): the wing is at rest at the edge,
in the equilibrium of the disturbance just before it (θ = 0, torque cancelling it: the best any
controller can have left behind), and the window runs to the next edge or the end of the run.
The true tip displacement at the samples is affine in the commands,
``e = e_free + G Δu`` (both taken from the :class:`~cwstab.simulate.plant.SimplePlant` with its
exact ZOH, fractional delay and midpoint-sampled disturbance), so

* the least peak is the LP ``min P  s.t. |e_j| <= P`` on the window, ``|u| <= τmax``;
* the least settling time is the smallest sample index k_T for which the LP
  ``min s  s.t. |e_j| <= s (j >= k_T)`` reaches ``s <= b``, found by bisection on k_T (feasibility
  is monotone in k_T). ``b = max(band_frac·P, noise_factor·σ_tip, min_band)`` is the band of
  metrics.py, with P the peak any admissible trajectory must reach (the part of the free response
  the torque cannot yet affect); a second pass widens the band to the peak of the first solution
  and keeps that peak as a constraint, which can only shorten the time. The reported settling time
  and peak are computed by :func:`cwstab.metrics.settling_times` on the solution itself.

Every LP is built once per edge as a parametrised cvxpy problem (DPP) and solved with HiGHS (Clarabel as the fallback).

A controller only sees the disturbance through the noisy IMU: :mod:`cwstab.limit.causal` computes the
*causal* limit, the least settling time of any linear time-invariant controller within a torque-chatter cap
(an SOCP over the Youla parameter; :mod:`cwstab.limit.youla` replays its controller in the simulator).

Per sensor set (issue 21): :mod:`cwstab.limit.lifting` (channels, lifted to the control rate, and their exact
sampled responses), :mod:`cwstab.limit.multichannel` (Q as one FIR per lifted channel) and
:mod:`cwstab.limit.sensorsets` (the named sets from ``[sensors]`` and the table of what each buys).

The LPs are :mod:`cwstab.limit.problem`, the per-edge and per-scenario limit :mod:`cwstab.limit.oracle`,
the ratios to it and ``limit.md`` :mod:`cwstab.limit.ratios`; import them from here.
"""

from __future__ import annotations

from cwstab.limit.causal import DEFAULT_NOISE_MARGIN, CausalLimit, causal_limit
from cwstab.limit.lifting import Channel
from cwstab.limit.oracle import LIMIT_COLUMNS, EdgeLimit, LimitResult, edge_limit, scenario_limit
from cwstab.limit.problem import POLISH_DU_WEIGHT
from cwstab.limit.ratios import (
    MIN_PEAK_FOR_RATIO_M,
    causal_markdown,
    limit_markdown,
    limit_ratios,
    ratio_text,
    settle_text,
)
from cwstab.limit.sensorsets import SensorSet, SensorSetTable, named_sets, sensor_set_limits

__all__ = [
    "DEFAULT_NOISE_MARGIN",
    "LIMIT_COLUMNS",
    "MIN_PEAK_FOR_RATIO_M",
    "POLISH_DU_WEIGHT",
    "CausalLimit",
    "Channel",
    "EdgeLimit",
    "LimitResult",
    "SensorSet",
    "SensorSetTable",
    "causal_limit",
    "causal_markdown",
    "edge_limit",
    "limit_markdown",
    "limit_ratios",
    "named_sets",
    "ratio_text",
    "scenario_limit",
    "sensor_set_limits",
    "settle_text",
]

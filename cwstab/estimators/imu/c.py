"""The IMU estimator's C variant: the numbers and files the generic exporter (:mod:`cwstab.export`) asks for.

The C is the family's own, beside it: ``cwstab_imu.h`` (the estimator's state in the controller's state and the
public fast step ``cwstab_imu_sample``) and ``cwstab_imu_impl.h`` (the code, included once by
``cwstab_controller.c`` through ``CWSTAB_ESTIMATOR_IMPL``). This module turns an
:class:`~cwstab.estimators.imu.design.ImuEstimatorDesign` into the header's ``#define`` lines and arrays
(:func:`c_part`); the exporter prints them in the header's precision. It knows nothing of C formatting.

What the C runs is :class:`cwstab.estimators.imu.batch.BatchImuObserver` at N = 1, step for step:

* ``cwstab_imu_sample(&st, readings, n)`` at the IMU rate: advance x̂ over the last fast sample with the gain of
  the channels the gates accepted then (``cwstab_imu_L[gain_row[mask]]``, mask bit c = channel c), then gate the
  new readings (each channel its own gate) and hold them for the next advance;
* ``cwstab_step(&st, y)`` at the control rate: the period's missing samples as lost ones, on the first step the
  gyros' biases from their first accepted samples, the set's failure (every angle channel failed), the wind
  filter and the law on the first ``CWSTAB_NX_AUG`` states, the guard, the command history.

The sums are in the header's precision (no double-float low parts as the angle observer's): measured, that is
within 5e-6 τmax of Python in closed loop, and what fits the constrained image's 16 kB (docs/export.md).
Not in C: the two-IMU isolation (issue 21 item 4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cwstab.errors import DesignError
from cwstab.estimators.imu.design import ImuEstimatorDesign
from cwstab.safety import GateParams
from cwstab.validate import FloatArray

C_FILES = ("cwstab_imu.h", "cwstab_imu_impl.h")
"""The family's C files (next to this module), copied into an export of an IMU design."""
MAX_CHANNELS = 8
"""The C's set index has ``2**channels`` entries (one gain row per set with a gain); beyond 8 channels it would not
fit a small target (two IMUs with angle + gyro, 4 channels, already do not fit the constrained 16 kB)."""


@dataclass(frozen=True)
class CArray:
    """One constant array of the header (``static const``; an array the C does not read is not in its image).

    Attributes
    ----------
    name : str
        C identifier.
    values : array
        Its values (1-D or 2-D; row-major).
    unit : str
        The comment printed above it (units).
    kind : str
        ``"real"`` (``cwstab_real_t``), ``"int"`` (``int``) or ``"schar"`` (``signed char``).
    """

    name: str
    values: FloatArray
    unit: str
    kind: str = "real"


@dataclass(frozen=True)
class CInit:
    """A brace initializer printed as a ``#define`` (a table of the family's own struct type, defined after
    ``cwstab_gains.h``): one ``{...}`` per row, each value with its kind (``"real"``, ``"bound"``, ``"int"``).

    Attributes
    ----------
    name : str
        The macro's name.
    rows : tuple of tuple of (float, str)
        The rows' values and kinds.
    comment : str
        What it holds (units).
    """

    name: str
    rows: tuple[tuple[tuple[float, str], ...], ...]
    comment: str


@dataclass(frozen=True)
class EstimatorC:
    """What the exporter needs from an estimator family with its own C.

    Attributes
    ----------
    defines : tuple of (str, str, str)
        ``(name, value, comment)`` of each ``#define``.
    arrays : tuple of CArray
        The constants.
    inits : tuple of CInit
        Tables of the family's struct types, as initializer macros.
    files : tuple of str
        The family's C files to copy (package resources of :attr:`package`).
    package : str
        The package holding :attr:`files`.
    doc : tuple of str
        Lines for the header's comment (names and what they mean).
    guard : GateParams
        The command guard's numbers (ramp step, τmax) at the control sample time.
    wind_alpha : float
        The fed-forward wind estimate's low-pass coefficient per control sample.
    """

    defines: tuple[tuple[str, str, str], ...]
    arrays: tuple[CArray, ...]
    inits: tuple[CInit, ...]
    files: tuple[str, ...]
    package: str
    doc: tuple[str, ...]
    guard: GateParams
    wind_alpha: float


DOC = (
    "IMU estimator (observer.sensors = 'all'; cwstab_imu.h, cwstab_imu_impl.h):",
    "  CWSTAB_IMU_M              measured channels (the columns of a readings vector, in this order)",
    "  CWSTAB_IMU_NX             estimator states: the NX_AUG wind-model states, then one gyro bias per gyro",
    "  CWSTAB_IMU_RATIO          IMU samples per control period",
    "  CWSTAB_IMU_KD             whole IMU samples of delay; CWSTAB_IMU_HAS_B1: the fractional tap",
    "  CWSTAB_IMU_NH             control-rate commands the fast steps reach back to",
    "  cwstab_imu_A/B0/B1        the fast model (IMU sample time)",
    "  cwstab_imu_L[G][NX*M]     predictor gain of accepted-channel set s (bit c = channel c): L[gain_row[s]][i*M+c]",
    "  cwstab_imu_gain_row[2^M]  set s's row of cwstab_imu_L; -1: no stabilising gain (predict only)",
    "  cwstab_imu_bias[M]        a rate channel's bias state (its row of C: theta' + bias), -1 for an angle (theta)",
    "  CWSTAB_IMU_GATES          each channel's gate {bound (angle rad, rate rad/s), innovation gate (0 = none),",
    "                            reacquire, stale, fail, run cap} (cwstab_imu_gate_params_t)",
)


SHORT_MAX = 32767
"""The C's gate counts are ``short``."""


def _gates(design: ImuEstimatorDesign) -> CInit:
    rows = []
    for c, p in zip(design.channels, design.gates, strict=True):
        counts = (p.reacquire, p.stale, p.fail_samples, max(p.reacquire, p.fail_samples))
        if max(counts) > SHORT_MAX:
            raise DesignError(f"safety: {c.name}'s gate counts {counts} exceed the C's {SHORT_MAX}")
        rows.append(((p.theta_bound, "bound"), (p.gate, "real"), *((float(n), "int") for n in counts)))
    what = "per channel: bound, innovation gate, reacquire, stale, fail, run cap"
    return CInit("CWSTAB_IMU_GATES", tuple(rows), what)


def gain_table(design: ImuEstimatorDesign) -> tuple[FloatArray, list[int]]:
    """``(L, row)``: the gains of the accepted-channel sets that have one, a row each ``L[r][i*m + c]`` (zero
    columns off the set), and per set ``s`` (bit c = channel c) its row ``r``, or −1 (no gain: predict only)."""
    n, m = design.aug.n, len(design.channels)
    masks = sorted(sum(1 << c for c in sub) for sub in design.gains)
    row = [masks.index(s) if s in masks else -1 for s in range(2**m)]
    L = np.zeros((len(masks), n * m))
    for sub, Ls in design.gains.items():
        full = np.zeros((n, m))
        full[:, list(sub)] = Ls
        L[masks.index(sum(1 << c for c in sub))] = full.reshape(-1)
    return L, row


def _check_rows(design: ImuEstimatorDesign) -> None:
    """The C predicts a channel from its bias index alone: angle ``e_θ``, rate ``e_θ' + e_bias``."""
    gyros = sorted({c.imu for c in design.channels if c.kind == "rate"})
    for row, c in zip(design.aug.C, design.channels, strict=True):
        want = np.zeros(design.aug.n)
        if c.kind == "angle":
            want[0] = 1.0
        else:
            want[1] = want[design.n_wind + gyros.index(c.imu)] = 1.0
        if not np.array_equal(row, want):
            raise DesignError(f"sensors: {c.name}'s measurement row {row.tolist()} is not the C's {want.tolist()}")


def c_part(design: ImuEstimatorDesign) -> EstimatorC:
    """The header's defines and arrays of ``design`` (:class:`EstimatorC`).

    Raises
    ------
    DesignError
        Two IMUs with the cross-IMU isolation (no C variant yet), more channels than :data:`MAX_CHANNELS`, or a
        channel matrix the C's rows do not describe.
    """
    aug, fast = design.aug, design.dm_fast
    m, n = len(design.channels), aug.n
    if design.isolation is not None:
        raise DesignError(
            "sensors.imu: two IMUs: the cross-IMU isolation (issue 21 item 4) has no C variant yet, and a C without "
            "it would not be the controller Python runs (docs/export.md)"
        )
    if not 1 <= m <= MAX_CHANNELS:
        raise DesignError(f"sensors: {m} channels; the C variant takes 1 to {MAX_CHANNELS}")
    gyros = sorted({c.imu for c in design.channels if c.kind == "rate"})
    bias = [-1 if c.kind == "angle" else design.n_wind + gyros.index(c.imu) for c in design.channels]
    L, row = gain_table(design)
    nh = (fast.kd + 1) // design.ratio + 2
    defines = (
        ("CWSTAB_ESTIMATOR_H", '"cwstab_imu.h"', "the estimator family's C: its state"),
        ("CWSTAB_ESTIMATOR_IMPL", '"cwstab_imu_impl.h"', "the estimator family's C: its code"),
        ("CWSTAB_IMU_M", str(m), "channels: " + ", ".join(design.channel_names)),
        ("CWSTAB_IMU_NX", str(n), f"estimator states ({design.n_wind} wind model + {len(gyros)} gyro bias)"),
        ("CWSTAB_IMU_RATIO", str(design.ratio), "IMU samples per control period"),
        ("CWSTAB_IMU_KD", str(fast.kd), "whole IMU samples of delay"),
        ("CWSTAB_IMU_HAS_B1", "1" if fast.n_buffer > fast.kd else "0", "fractional delay tap in use"),
        ("CWSTAB_IMU_NH", str(nh), "control-rate commands kept for the fast steps"),
        ("CWSTAB_IMU_TS_S", repr(float(design.Ts_fast)), "IMU sample time, s"),
    )
    arrays = [
        CArray("cwstab_imu_A", aug.A, "fast A: (theta, theta', wind states, gyro biases) per IMU sample"),
        CArray("cwstab_imu_B0", aug.B0, "fast B0 per N*m on tau_m(j-kd)"),
        CArray("cwstab_imu_B1", aug.B1, "fast B1 per N*m on tau_m(j-kd-1)"),
        CArray("cwstab_imu_L", L, "gain of each accepted-channel set that has one, L[gain_row[s]][i*M + c]"),
        CArray("cwstab_imu_gain_row", np.array(row, dtype=float), "row of set s in cwstab_imu_L, -1: none", "schar"),
        CArray("cwstab_imu_bias", np.array(bias, dtype=float), "bias state of a rate channel, -1: angle", "schar"),
    ]
    _check_rows(design)
    return EstimatorC(
        defines=defines,
        arrays=tuple(arrays),
        inits=(_gates(design),),
        files=C_FILES,
        package=__package__ or "cwstab.estimators.imu",
        doc=DOC,
        guard=design.gate,
        wind_alpha=design.wind_alpha,
    )


__all__ = ["C_FILES", "CArray", "CInit", "EstimatorC", "c_part", "gain_table"]

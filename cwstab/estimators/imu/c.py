"""The IMU estimator's C variant: the numbers and files the generic exporter (:mod:`cwstab.export`) asks for.

The C is the family's own, beside it: ``cwstab_imu.h`` (the estimator's state in the controller's state and the
public fast step ``cwstab_imu_sample``) and ``cwstab_imu_impl.h`` (the code, included once by
``cwstab_controller.c`` through ``CWSTAB_ESTIMATOR_IMPL``). This module turns an
:class:`~cwstab.estimators.imu.design.ImuEstimatorDesign` into the header's ``#define`` lines and arrays
(:func:`c_part`); the exporter prints them in the header's precision. It knows nothing of C formatting.

What the C runs is :class:`cwstab.estimators.imu.batch.BatchImuObserver` at N = 1, step for step:

* ``cwstab_imu_sample(&st, readings, n)`` at the IMU rate: advance x̂ over the last fast sample with the gain of
  the channels used then (the columns ``cwstab_imu_L[gain_col[mask] + k]``, mask bit c = channel c), then gate the
  new readings (each channel its own gate), with two IMUs the cross check (which channels the next advance
  uses), and hold them for the next advance;
* ``cwstab_step(&st, y)`` at the control rate: the period's missing samples as lost ones, on the first step the
  gyros' biases from their first accepted samples, the set's failure (every angle channel failed or isolated), the wind
  filter and the law on the first ``CWSTAB_NX_AUG`` states, the guard, the command history.

With two IMUs measuring a common channel kind (``design.isolation``) the C also runs the cross-IMU check of
:class:`cwstab.estimators.imu.isolation.BatchIsolation` at every fast sample (``CWSTAB_IMU_ISO``): the same
decisions, sample by sample (isolate, skip a suspect sample, re-admit, both lost → the set's failure).

The sums are in the header's precision (no double-float low parts as the angle observer's): measured, that is
within 5e-6 τmax of Python in closed loop, and what fits the constrained image's 16 kB (docs/export.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cwstab.errors import DesignError
from cwstab.estimators.imu import isolation as iso_mod
from cwstab.estimators.imu.design import ImuEstimatorDesign
from cwstab.safety import GateParams
from cwstab.validate import FloatArray

C_FILES = ("cwstab_imu.h", "cwstab_imu_impl.h")
"""The family's C files (next to this module), copied into an export of an IMU design."""
MAX_CHANNELS = 8
"""The C's set index has ``2**channels`` entries (a first gain column per set with a gain); beyond 8 channels it
would not fit a small target."""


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
    "  CWSTAB_IMU_NX             estimator states: the NW wind-model states, then one gyro bias per gyro",
    "  CWSTAB_IMU_RATIO          IMU samples per control period",
    "  CWSTAB_IMU_KD             whole IMU samples of delay; CWSTAB_IMU_HAS_B1: the fractional tap",
    "  CWSTAB_IMU_NH             control-rate commands the fast steps reach back to",
    "  cwstab_imu_A/B0/B1        the fast model's wind-model rows (IMU sample time; the biases are held)",
    "  cwstab_imu_L[K][NX]       gain columns: accepted-channel set s (bit c = channel c) has one per channel of s,",
    "                            in channel order, from column gain_col[s]",
    "  cwstab_imu_gain_col[2^M]  set s's first column of cwstab_imu_L; -1: no stabilising gain (predict only)",
    "  cwstab_imu_bias[M]        a rate channel's bias state (its row of C: theta' + bias), -1 for an angle (theta)",
    "  CWSTAB_IMU_GATES          each channel's gate {bound (angle rad, rate rad/s), innovation gate (0 = none),",
    "                            reacquire, stale, fail, run cap} (cwstab_imu_gate_params_t)",
)
ISO_DOC = (
    "  CWSTAB_IMU_ISO            two IMUs: the cross-IMU check (cwstab.estimators.imu.isolation) runs",
    "  cwstab_imu_slot_mask[2]   the channels of IMU slot s (bit c; slot s is IMU CWSTAB_IMU_SLOT_IMU{s})",
    "  cwstab_imu_pair[P][2]     channels measuring one quantity, slot 0's first",
    "  cwstab_imu_pair_thr[P][4] per pair: averaged difference to isolate, to agree; one sample's to isolate, to skip",
    "  cwstab_imu_inv_sigma[M]   1/sigma of each channel (rad^-1 or s/rad)",
    "  CWSTAB_IMU_BETA           the innovations' moving-average coefficient per IMU sample",
    "  CWSTAB_IMU_ISO_AFTER      rejections in a row (partner accepted) that isolate; CWSTAB_IMU_RECOVER: agreeing",
    "                            samples in a row that re-admit",
)


SHORT_MAX = 32767
"""The C's gate counts are ``short``."""


def _gates(design: ImuEstimatorDesign) -> CInit:
    rows = []
    # the run counter saturates past every threshold it is compared with (the isolation's too)
    iso = 0 if design.isolation is None else design.isolation.isolate_samples
    for c, p in zip(design.channels, design.gates, strict=True):
        counts = (p.reacquire, p.stale, p.fail_samples, max(p.reacquire, p.fail_samples, iso))
        if max(counts) > SHORT_MAX:
            raise DesignError(f"safety: {c.name}'s gate counts {counts} exceed the C's {SHORT_MAX}")
        rows.append(((p.theta_bound, "bound"), (p.gate, "real"), *((float(n), "int") for n in counts)))
    what = "per channel: bound, innovation gate, reacquire, stale, fail, run cap"
    return CInit("CWSTAB_IMU_GATES", tuple(rows), what)


def gain_table(design: ImuEstimatorDesign) -> tuple[FloatArray, list[int]]:
    """``(L, col)``: the gain columns of the accepted-channel sets that have one, ``L[k]`` the ``n`` gains of one
    channel of one set (each set's channels in channel order, consecutive), and per set ``s`` (bit c = channel c)
    its first column, or −1 (no gain: predict only)."""
    n, m = design.aug.n, len(design.channels)
    by_mask = {sum(1 << c for c in sub): Ls for sub, Ls in design.gains.items()}
    col: list[int] = [-1] * 2**m
    cols: list[FloatArray] = []
    for s in sorted(by_mask):
        col[s] = len(cols)
        cols += list(np.asarray(by_mask[s], dtype=float).T)
    return (np.array(cols) if cols else np.zeros((0, n))), col


def _check_model(design: ImuEstimatorDesign) -> None:
    """The C holds the gyro biases: their rows of A are e_i, their columns of the wind rows and their B zero."""
    aug, nw = design.aug, design.n_wind
    held = np.array_equal(aug.A[nw:], np.eye(aug.n)[nw:]) and not np.any(aug.A[:nw, nw:])
    if not held or np.any(aug.B0[nw:]) or np.any(aug.B1[nw:]):
        raise DesignError("sensors: the IMU model's bias states are not held constant (the C's model holds them)")


def _isolation(design: ImuEstimatorDesign) -> tuple[list[tuple[str, str, str]], list[CArray]]:
    """The cross check's defines and arrays (two IMUs), or nothing."""
    p = design.isolation
    if p is None:
        return [("CWSTAB_IMU_ISO", "0", "one IMU: no cross-IMU check")], []
    thr = [
        (iso_mod.ISOLATE_SIGMA * s, iso_mod.AGREE_SIGMA * s, iso_mod.INSTANT_SIGMA * s1, iso_mod.SUSPECT_SIGMA * s1)
        for s, s1 in zip(p.pair_sigma, p.pair_sigma_now, strict=True)
    ]
    defines = [
        ("CWSTAB_IMU_ISO", "1", f"two IMUs ({p.imus[0]}, {p.imus[1]}): the cross-IMU check"),
        ("CWSTAB_IMU_PAIRS", str(len(p.pairs)), "channel pairs compared"),
        ("CWSTAB_IMU_SLOT_IMU0", str(p.imus[0]), "the IMU of slot 0"),
        ("CWSTAB_IMU_SLOT_IMU1", str(p.imus[1]), "the IMU of slot 1"),
        ("CWSTAB_IMU_BETA", "((cwstab_real_t)" + repr(float(p.beta)) + ")", "moving-average coefficient per sample"),
        ("CWSTAB_IMU_ISO_AFTER", str(p.isolate_samples), "rejections in a row that isolate (partner accepted)"),
        ("CWSTAB_IMU_RECOVER", str(p.recover_samples), "agreeing samples in a row that re-admit"),
    ]
    masks = [sum(1 << c for c, k in enumerate(p.slot) if k == s) for s in (0, 1)]
    arrays = [
        CArray("cwstab_imu_slot_mask", np.array(masks, dtype=float), "channels of slot 0, of slot 1 (bit c)", "int"),
        CArray("cwstab_imu_pair", np.array(p.pairs, dtype=float), "channel pairs, slot 0's first", "schar"),
        CArray("cwstab_imu_pair_thr", np.array(thr), "per pair: isolate, agree (averaged); isolate, skip (one sample)"),
        CArray("cwstab_imu_inv_sigma", 1.0 / np.asarray(p.sigma, dtype=float), "1/sigma per channel"),
    ]
    return defines, arrays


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
        More channels than :data:`MAX_CHANNELS`, or a model or channel matrix the C's rows do not describe.
    """
    aug, fast = design.aug, design.dm_fast
    m, n, nw = len(design.channels), aug.n, design.n_wind
    if not 1 <= m <= MAX_CHANNELS:
        raise DesignError(f"sensors: {m} channels; the C variant takes 1 to {MAX_CHANNELS}")
    _check_model(design)
    gyros = sorted({c.imu for c in design.channels if c.kind == "rate"})
    bias = [-1 if c.kind == "angle" else nw + gyros.index(c.imu) for c in design.channels]
    L, col = gain_table(design)
    nh = (fast.kd + 1) // design.ratio + 2
    iso_defines, iso_arrays = _isolation(design)
    defines = (
        ("CWSTAB_ESTIMATOR_H", '"cwstab_imu.h"', "the estimator family's C: its state"),
        ("CWSTAB_ESTIMATOR_IMPL", '"cwstab_imu_impl.h"', "the estimator family's C: its code"),
        ("CWSTAB_IMU_M", str(m), "channels: " + ", ".join(design.channel_names)),
        ("CWSTAB_IMU_NX", str(n), f"estimator states ({nw} wind model + {len(gyros)} gyro bias)"),
        ("CWSTAB_IMU_NW", str(nw), "wind-model states (the model's rows; the biases are held)"),
        ("CWSTAB_IMU_RATIO", str(design.ratio), "IMU samples per control period"),
        ("CWSTAB_IMU_KD", str(fast.kd), "whole IMU samples of delay"),
        ("CWSTAB_IMU_HAS_B1", "1" if fast.n_buffer > fast.kd else "0", "fractional delay tap in use"),
        ("CWSTAB_IMU_NH", str(nh), "control-rate commands kept for the fast steps"),
        ("CWSTAB_IMU_TS_S", repr(float(design.Ts_fast)), "IMU sample time, s"),
        *iso_defines,
    )
    arrays = [
        CArray("cwstab_imu_A", aug.A[:nw, :nw], "fast A's wind-model block (theta, theta', wind states)"),
        CArray("cwstab_imu_B0", aug.B0[:nw], "fast B0 per N*m on tau_m(j-kd)"),
        CArray("cwstab_imu_B1", aug.B1[:nw], "fast B1 per N*m on tau_m(j-kd-1)"),
        CArray("cwstab_imu_L", L, "gain columns of the accepted-channel sets, L[gain_col[s] + k][i]"),
        CArray("cwstab_imu_gain_col", np.array(col, dtype=float), "set s's first column of L, -1: none", "schar"),
        CArray("cwstab_imu_bias", np.array(bias, dtype=float), "bias state of a rate channel, -1: angle", "schar"),
        *iso_arrays,
    ]
    if len(L) > 127:
        raise DesignError(f"sensors: {len(L)} gain columns; the C's index takes 127")
    _check_rows(design)
    return EstimatorC(
        defines=defines,
        arrays=tuple(arrays),
        inits=(_gates(design),),
        files=C_FILES,
        package=__package__ or "cwstab.estimators.imu",
        doc=DOC if design.isolation is None else DOC + ISO_DOC,
        guard=design.gate,
        wind_alpha=design.wind_alpha,
    )


__all__ = ["C_FILES", "CArray", "CInit", "EstimatorC", "c_part", "gain_table"]

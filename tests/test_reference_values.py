"""The nominal design against reference values pinned once from an independent computation (to 1e-10).

Source: ``tests/reference/nominal_reference.py`` — numpy/scipy.linalg.expm and Python's exact
``fractions`` only, no cwstab code, written again from the paper's formulation with different
algorithms where there is a choice (observer gain by Ackermann's formula in exact rational
arithmetic on the float64 A_a; the prediction by simulating unit responses sample by sample;
the explicit gain by ``numpy.linalg.solve``; the loop matrix by stepping the controller equations
on basis vectors and its characteristic polynomial by Faddeev–LeVerrier in exact arithmetic).
Run on 2026-12-15 (numpy 2.4.6, scipy 1.17.1); the printed
values are pasted below. A consistent drift of the library (its own tests compare it with itself
or with scipy at run time) fails here. Pinned for the unblocked MPC (``[mpc] blocks = []``), the
paper's formulation the script implements; the move-blocked default differs only in its
parametrisation of U.

The closed loop has a double eigenvalue at 0.75 (observer pole = wind-filter pole 1 − α) and a
cluster of ten near 0.03 (the delay chain): individual eigenvalues there are only determined to
≈ √eps, so the loop is pinned by its characteristic polynomial (well conditioned) and its
dominant, simple pair.
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from cwstab.config import MPCSettings, Settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.design.review import DesignReview, gain_margins, review_design
from cwstab.design.statespace import closed_loop, loop_gain
from cwstab.model import RollModel

L_REF = [0.8150981775699472, 1.6708561778781679, 17187.09256171175]
K_FIRST = [
    -4922.784440365513,
    -12152.233269982064,
    -15031.873699178812,
    -14894.244515858334,
    -12932.805287440086,
    -10105.70859621986,
    -7106.742273724383,
    -4380.922150684714,
    -2165.3655020374968,
    -540.4389433458753,
    519.2712011243741,
    1100.5215101711744,
    1316.5616946360512,
    1282.5279206384712,
    1100.1881893253758,
    850.3174812076394,
    590.6903778617535,
    357.75571638522575,
    170.34881068334084,
    34.18167563151637,
    -53.75473162445814,
    -101.39315894144923,
    -118.63682218468463,
    -115.29070600036766,
    -99.79253897979879,
    -78.59425926144456,
    -56.0259871563814,
    -34.48587694559155,
    -14.827216738109747,
    63.04087803879082,
]
H_DIAG = [
    0.0006541935546434295,
    0.0007068555714943759,
    0.000769811069108093,
    0.000833545442166076,
    0.0008874707254101584,
    0.0009215715933464476,
    0.0009281190369301055,
    0.0009031748005913772,
    0.0008476169590368232,
    0.0007674696488152753,
    0.0006734137089176585,
    0.0005794783716322596,
    0.0005010496863923838,
    0.00045245782434938267,
    0.00044450097542111846,
    0.0004823093479219948,
    0.0005639363227002436,
    0.000679981678107711,
    0.0008144110995178143,
    0.0009465544219036137,
    0.0010540682536697265,
    0.0011164678789698426,
    0.0011187001305533932,
    0.0010541700024653436,
    0.0009266662142301536,
    0.0007507583940860558,
    0.0005504493033455462,
    0.000356132920704744,
    0.00020019458336954392,
    0.00011184728883226467,
]
H_ROW0 = [
    0.0006541935546434295,
    0.0005663130090175307,
    0.0005583009694247692,
    0.0005317323817422467,
    0.0004887338076252564,
    0.00043186077918791385,
    0.00036396799968911993,
    0.00028807839267191895,
    0.00020725661602639825,
    0.00012449204410157417,
    4.2595420733869064e-05,
    -3.5887554115771676e-05,
    -0.00010874347035193627,
    -0.0001741381174154255,
    -0.0002306429372991253,
    -0.00027724188399521943,
    -0.0003133204269535161,
    -0.00033863916503096536,
    -0.00035329507258019446,
    -0.0003576737621704634,
    -0.00035239631047698184,
    -0.00033826415682297687,
    -0.0003162053592221084,
    -0.00028722510102227724,
    -0.0002523628106071997,
    -0.00021265762145256724,
    -0.00016912319889146653,
    -0.00012273223430691487,
    -7.44101985096654e-05,
    -2.5037293378168345e-05,
]
H_SUM = 0.07155588404792684
EIG_DOMINANT = [(0.7420770817997437, 0.24398528575920367), (0.7420770817997437, -0.24398528575920367)]
CHARPOLY = [
    1.0,
    -4.334154163599168,
    7.882546581255525,
    -7.696504605494472,
    4.252457736270648,
    -1.259693234371253,
    0.15617490908852527,
    -2.1685665133455302e-15,
    1.6436227377503736e-15,
    -7.035007893856867e-16,
    2.7377800679906306e-16,
    -2.4182311766225354e-16,
    5.619853289094226e-17,
    3.0213690156334017e-16,
    -3.790390828950052e-16,
    1.7835529202130955e-16,
    -3.039923288875129e-17,
]

TOL = 1e-10


@pytest.fixture(scope="module")
def nominal() -> tuple[EstimationMPCDesign, DesignReview]:
    # the paper's formulation, which the reference script computes: every move free (no move
    # blocking; the blocked default is checked against this one at run time in tests/test_blocking*)
    s = Settings(mpc=MPCSettings(blocks=(), constraint_horizon=0))
    d = design_estimation_mpc(RollModel.nominal(), s)
    return d, review_design(d, s)


def _rel(got: np.ndarray, want: list[float]) -> float:
    w = np.asarray(want)
    return float(np.max(np.abs(np.asarray(got) - w)) / np.max(np.abs(w)))


def test_observer_gain(nominal: tuple[EstimationMPCDesign, DesignReview]) -> None:
    L = nominal[0].observer.L
    assert np.all(np.abs(L - np.array(L_REF)) <= TOL * np.abs(L_REF))


def test_explicit_mpc_gain_and_hessian(nominal: tuple[EstimationMPCDesign, DesignReview]) -> None:
    mpc = nominal[0].mpc
    assert _rel(mpc.k_first, K_FIRST) <= TOL
    assert _rel(np.diag(mpc.H), H_DIAG) <= TOL
    assert _rel(mpc.H[0], H_ROW0) <= TOL
    assert abs(float(mpc.H.sum()) - H_SUM) <= TOL * abs(H_SUM)


def test_closed_loop_eigenvalues(nominal: tuple[EstimationMPCDesign, DesignReview]) -> None:
    eig = nominal[1].loop_eigenvalues
    assert np.max(np.abs(np.real(np.poly(eig)) - np.array(CHARPOLY))) <= TOL
    dominant = sorted(eig[:2], key=lambda z: z.imag)
    want = sorted((complex(*z) for z in EIG_DOMINANT), key=lambda z: z.imag)
    assert np.max(np.abs(np.array(dominant) - np.array(want))) <= TOL
    assert abs(nominal[1].spectral_radius - abs(want[0])) <= TOL


def test_closed_loop_as_python_control_statespace(nominal: tuple[EstimationMPCDesign, DesignReview]) -> None:
    """The loop users get as a control.StateSpace has the review's eigenvalues and the pinned polynomial."""
    d, rv = nominal
    cl = closed_loop(d)
    assert cl.dt == d.Ts
    assert np.max(np.abs(np.real(np.poly(cl.poles())) - np.array(CHARPOLY))) <= TOL
    assert np.max(np.abs(np.sort_complex(cl.poles()) - np.sort_complex(rv.loop_eigenvalues))) <= TOL
    # the steady state: a constant wind torque is cancelled (θ → 0), the command tends to −τw
    dc = np.asarray(cl.dcgain()).ravel()
    assert abs(dc[0]) < 1e-12
    assert dc[1] == pytest.approx(-1.0, abs=1e-9)


def test_gain_margins_cross_checked_with_python_control(nominal: tuple[EstimationMPCDesign, DesignReview]) -> None:
    """Classical margins of L = −C P (python-control) = the review's eigenvalue-scan margins (its bisection 1e-6)."""
    d = nominal[0]
    with warnings.catch_warnings():  # python-control warns that L's transfer-function form is ill-conditioned
        warnings.simplefilter("ignore")
        gms, *_ = control.stability_margins(loop_gain(d), returnall=True)
    up, down = gain_margins(d)
    above = [g for g in np.atleast_1d(gms) if g > 1.0]
    assert min(above) == pytest.approx(up, rel=2e-6)
    assert down == 0.0
    assert all(g > 1.0 for g in np.atleast_1d(gms))  # no lower gain margin: stable down to ×0

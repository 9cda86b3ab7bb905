"""The checks a design read from design.json passes before it is flown, whatever its content hash says.

The SHA-256 in design.json detects corruption; anyone can recompute it, so it says nothing about the
values. :func:`check_loaded_design` therefore checks every number of the loaded design:

* finite, and of the shape the stored settings give (horizon ``mpc.Np``, observer states, delay buffer);
* in the same ranges as the settings (``wing.tau_max_Nm``, ``safety.*``, the model's ranges and
  :func:`cwstab.ranges.check_model_for_settings`);
* every matrix that is physics or bookkeeping — the discretised plant, the augmented model, the
  prediction matrices, the weights, the QP data, the gate and the scalars — equal to what
  :func:`cwstab.design.bundle.design_estimation_mpc` gives for the stored model and settings, within
  :data:`REL_TOL` of each array's largest entry (they are deterministic functions of both);
* the gains themselves (:data:`GAINS`: observer ``L`` and ``P``, ``mpc.K_full``, ``mpc.k_first``) may
  differ from the re-derived ones (a hand-tuned gain is not nonsense), but the observer's error
  eigenvalues recomputed from the stored ``L`` must be the stored ones and lie inside the unit
  circle, and the nominal closed loop (plant, delay, observer, unconstrained MPC) with the stored
  gains must be asymptotically stable, as ``cwstab design`` requires.

Every failure is one :class:`~cwstab.errors.ExportError` naming the field (the caller adds the file).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from cwstab.config import Settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.errors import CwstabError, ExportError
from cwstab.ranges import MAX_DELAY_SAMPLES, check_model_for_settings
from cwstab.validate import check_int, check_scalar

GAINS = ("observer.L", "observer.P", "observer.error_eigenvalues", "mpc.K_full", "mpc.k_first")
"""The design's gains: checked for stability, not for equality with a re-derivation."""
REL_TOL = 1e-6
"""Largest accepted difference between a stored array and the re-derived one, relative to the
re-derived array's largest |entry| (the re-derivation agrees to ~1e-13 on one machine; the margin
covers another BLAS)."""


def _arrays(d: EstimationMPCDesign) -> Iterator[tuple[str, np.ndarray | None]]:
    dm, aug, obs, mpc, qp = d.dm, d.aug, d.observer, d.mpc, d.qp
    yield from (("discrete.A", dm.A), ("discrete.B0", dm.B0), ("discrete.B1", dm.B1), ("discrete.Bw", dm.Bw))
    yield from (("discrete.C", dm.C), ("augmented.A_a", aug.A), ("augmented.B0_a", aug.B0))
    yield from (("augmented.B1_a", aug.B1), ("augmented.C_a", aug.C), ("observer.L", obs.L), ("observer.P", obs.P))
    yield ("observer.error_eigenvalues", np.asarray(obs.error_eigenvalues))
    for k in ("Phi", "gamma", "G", "Qc", "Rc", "H", "K_full", "k_first", "gamma_wind"):
        yield f"mpc.{k}", getattr(mpc, k)
    yield from (("qp.Hn", qp.Hn), ("qp.f_map", qp.f_map), ("qp.Gn", qp.Gn))


def _scalars(d: EstimationMPCDesign) -> Iterator[tuple[str, float]]:
    yield from (("discrete.Ts", d.dm.Ts), ("discrete.frac", d.dm.frac), ("controller.tau_max", d.tau_max))
    yield from (("controller.wind_alpha", d.wind_alpha), ("qp.tau_max", d.qp.tau_max))
    yield from (("qp.theta_max", d.qp.theta_max), ("qp.rho", d.qp.rho), ("qp.cost_scale", d.qp.cost_scale))
    g = d.gate
    yield from (("gate.theta_bound", g.theta_bound), ("gate.gate", g.gate), ("gate.reacquire", g.reacquire))
    yield from (("gate.stale", g.stale), ("gate.fail_samples", g.fail_samples), ("gate.ramp_step", g.ramp_step))
    yield ("gate.tau_max", g.tau_max)


def _check_ranges(d: EstimationMPCDesign, settings: Settings) -> None:
    """Finite numbers, the shapes of the stored horizon and the settings' ranges."""
    for name, a in _arrays(d):
        if a is not None and not np.all(np.isfinite(a)):
            raise ExportError(f"{name}: expected finite values")
    E = ExportError
    Ts = check_scalar("discrete.Ts", d.dm.Ts, low=1e-4, high=10.0, error=E)  # the range of mpc.Ts
    if Ts != settings.mpc.Ts:
        raise E(f"discrete.Ts: {Ts!r} s, but the stored settings say mpc.Ts = {settings.mpc.Ts!r} s")
    check_int("discrete.kd", d.dm.kd, low=0, high=MAX_DELAY_SAMPLES, error=E)
    check_scalar("discrete.frac", d.dm.frac, low=0.0, high=Ts, high_open=True, error=E)
    Np = check_int("mpc.Np", d.mpc.Np, low=1, high=2000, error=E)
    if Np != settings.mpc.Np:
        raise E(f"mpc.Np: {Np}, but the stored settings say mpc.Np = {settings.mpc.Np}")
    tmax = check_scalar("controller.tau_max", d.tau_max, low=1e-9, high=1e38, error=E)  # wing.tau_max_Nm
    for name, v in (("qp.tau_max", d.qp.tau_max), ("gate.tau_max", d.gate.tau_max)):
        if v != tmax:
            raise E(f"{name}: {v!r} N·m, but controller.tau_max is {tmax!r} N·m")
    check_scalar("controller.wind_alpha", d.wind_alpha, low=0.0, high=1.0, error=E)
    check_scalar("qp.theta_max", d.qp.theta_max, low=1e-6, high=10.0, error=E)
    check_scalar("qp.rho", d.qp.rho, low=0.0, low_open=True, high=1e10, error=E)
    check_scalar("qp.cost_scale", d.qp.cost_scale, low=0.0, low_open=True, error=E)
    g = d.gate
    check_scalar("gate.theta_bound", g.theta_bound, low=0.0, low_open=True, high=10.0, error=E)
    check_scalar("gate.gate", g.gate, low=0.0, high=10.0, error=E)
    check_int("gate.reacquire", g.reacquire, low=1, high=1_000_000, error=E)
    check_int("gate.stale", g.stale, low=0, high=1_000_000, error=E)
    check_int("gate.fail_samples", g.fail_samples, low=1, high=10**12, error=E)
    check_scalar("gate.ramp_step", g.ramp_step, low=0.0, low_open=True, high=tmax, error=E)
    n, nb = d.aug.n, d.dm.n_buffer
    expected = {
        "discrete.A": (2, 2), "discrete.B0": (2,), "discrete.B1": (2,), "discrete.Bw": (2,), "discrete.C": (1, 2),
        "observer.L": (n,), "observer.error_eigenvalues": (n,), "mpc.Phi": (Np, 2 + nb), "mpc.gamma": (Np,),
    }  # fmt: skip
    for name, a in _arrays(d):
        if name in expected and a is not None and a.shape != expected[name]:
            raise E(f"{name}: expected shape {expected[name]} (mpc.Np = {Np}, {n} observer states), got {a.shape}")


def _same(name: str, got: np.ndarray | float | None, want: np.ndarray | float | None) -> None:
    if (got is None) != (want is None):
        raise ExportError(
            f"{name}: {'present' if got is not None else 'missing'}, unlike the design of the stored model and settings"
        )
    if got is None or want is None:
        return
    g, w = np.asarray(got), np.asarray(want)
    if g.shape != w.shape:
        raise ExportError(f"{name}: shape {g.shape}, but the stored model and settings give {w.shape}")
    if g.size == 0:
        return
    scale = float(np.max(np.abs(w)))
    diff = float(np.max(np.abs(g - w)))
    if not diff <= REL_TOL * scale + (0.0 if scale > 0 else 1e-300):
        raise ExportError(
            f"{name}: differs from the design of the stored model and settings by {diff:.3g} "
            f"(largest entry {scale:.3g}); the file was edited after `cwstab design` — re-run it"
        )


def check_loaded_design(design: EstimationMPCDesign, settings: Settings) -> None:
    """Refuse a loaded design that is not the one its stored model and settings give (module docstring).

    Parameters
    ----------
    design : EstimationMPCDesign
        As read from design.json.
    settings : Settings
        The settings stored with it (already validated and matching ``settings_digest``).

    Raises
    ------
    ExportError
        Naming the field and what was expected.
    """
    _check_ranges(design, settings)
    try:
        check_model_for_settings(design.model, settings)
        fresh = design_estimation_mpc(design.model, settings)
    except ExportError:
        raise
    except CwstabError as exc:
        raise ExportError(f"model and settings: {exc}") from None
    if design.observer.method != fresh.observer.method:
        raise ExportError(
            f"observer.method: {design.observer.method!r}, the stored settings give {fresh.observer.method!r}"
        )
    if (design.dm.kd, design.dm.frac) != (fresh.dm.kd, fresh.dm.frac):
        raise ExportError(
            f"discrete.kd, discrete.frac: ({design.dm.kd}, {design.dm.frac!r}), but Td = {design.model.delay!r} s "
            f"at Ts = {fresh.dm.Ts!r} s gives ({fresh.dm.kd}, {fresh.dm.frac!r})"
        )
    for (name, a), (_, b) in zip(_arrays(design), _arrays(fresh), strict=True):
        if name not in GAINS:
            _same(name, a, b)
    _check_gains(design)
    for (name, x), (_, y) in zip(_scalars(design), _scalars(fresh), strict=True):
        if not (math.isfinite(x) and abs(x - y) <= REL_TOL * abs(y)):
            raise ExportError(f"{name}: {x!r}, but the stored model and settings give {y!r}; re-run `cwstab design`")


def _check_gains(d: EstimationMPCDesign) -> None:
    """The stored gains give the stored observer eigenvalues, inside the unit circle, and a stable loop."""
    from cwstab.design.loop import loop_matrices, mpc_realisation, plant_from_discrete

    aug, obs = d.aug, d.observer
    stored = np.sort_complex(np.asarray(obs.error_eigenvalues, dtype=complex))
    with np.errstate(all="ignore"):
        eig = np.sort_complex(np.linalg.eigvals(aug.A - np.outer(obs.L, aug.C[0])))
    if eig.shape != stored.shape or not np.all(np.isfinite(eig)) or np.max(np.abs(eig - stored)) > 1e-6:
        raise ExportError("observer.L: its error eigenvalues are not observer.error_eigenvalues (the gain was edited)")
    if np.max(np.abs(eig)) >= 1.0:
        raise ExportError(
            f"observer.L: the observer is unstable (error eigenvalue of modulus {np.max(np.abs(eig)):.6g})"
        )
    with np.errstate(all="ignore"):
        M = loop_matrices(mpc_realisation(d), plant_from_discrete(d.dm))[0]
        ok = bool(np.all(np.isfinite(M)))
        rho = float(np.max(np.abs(np.linalg.eigvals(M)))) if ok else math.inf
    if not rho < 1.0:
        raise ExportError(
            f"mpc.k_first: the nominal closed loop with the stored gains is unstable (spectral radius {rho:.6g}); "
            "not a design `cwstab design` writes"
        )

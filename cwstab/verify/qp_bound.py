"""How many DAQP iterations can one step of the constrained MPC need? Measured over sampled states.

The QP of a step depends on the controller state only through ``z = (θ̂, θ̂', τm(k−1) … τm(k−n))``
(and the wind-rate estimate with the ramp wind model) and the fed-forward wind estimate τf
(``F = Φ z + γ τf [+ Γ_w w]``, bounds shifted by τf). The states are

* every state the controller met in closed loop on the compare scenarios (Python controller,
  DAQP path),
* when a sweep ensemble is present (a model with a covariance or ``[stderr]``, or ``[sweep]``
  distributions: what ``cwstab sweep`` would draw from the same model and settings;
  :func:`cwstab.steps.target.ensemble_spec` draws it), the states the batched constrained MPC met on
  the sweep's scenarios against its plants (:func:`ensemble_states`; the sweep itself keeps
  metrics, not states, so they are re-simulated here; at most ``max_ensemble`` of them, drawn
  uniformly), and
* ``n_box`` states drawn uniformly from a box around all of them: each coordinate's range,
  widened by ``widen`` times the range on each side (the buffered commands clipped to ±τmax, the
  only values they can take).

Each QP is solved by DAQP from a cold start (empty working set: the worst start; in flight the
controller warm-starts from the previous step's working set), and the iteration counts are
summarised. The exported cap (``[mpc] qp_iter_cap``) must exceed the worst count found with a
margin; a solve that reaches it is a counted fallback to the saturated explicit law.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import daqp
import numpy as np

from cwstab.config import Settings
from cwstab.config.sensors import resolved_imus
from cwstab.controllers.mpc import BatchMPC, EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP, daqp_matrices, daqp_vectors
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import ExportError
from cwstab.simulate.batch import BatchSimplePlant, IntArray, PlantBatch, SharedTorque, batch_sensor, simulate_batch
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import Scenario, select_scenarios
from cwstab.simulate.turbulence import BatchTurbulence, Turbulence
from cwstab.validate import FloatArray

CAP_MARGIN = 2.0
"""The cap must be at least this many times the worst count found."""


@dataclass(frozen=True)
class SourceCount:
    """Iteration counts over the states of one source.

    Attributes
    ----------
    name : str
        ``scenarios``, ``ensemble`` or ``box``.
    n_states : int
        States of this source that were solved (0: the source is absent).
    worst : int
        Largest iteration count (0 when absent).
    p99, median : float
        Percentiles (NaN when absent).
    failures : int
        Solves that did not end optimal.
    note : str
        Where the states came from, or why the source is absent.
    """

    name: str
    n_states: int
    worst: int
    p99: float
    median: float
    failures: int
    note: str

    @classmethod
    def of(cls, name: str, its: np.ndarray, failures: int, note: str) -> SourceCount:
        """Summarise the counts ``its`` of one source."""
        if its.size == 0:
            return cls(name, 0, 0, float("nan"), float("nan"), 0, note)
        return cls(
            name, int(its.size), int(its.max()), float(np.percentile(its, 99)), float(np.median(its)), failures, note
        )

    def to_dict(self) -> dict[str, object]:
        """Plain data (for JSON; NaN as None)."""
        return {
            "name": self.name,
            "n_states": self.n_states,
            "worst_iterations": self.worst,
            "p99_iterations": None if np.isnan(self.p99) else self.p99,
            "median_iterations": None if np.isnan(self.median) else self.median,
            "failed_solves": self.failures,
            "note": self.note,
        }


@dataclass(frozen=True)
class IterationBound:
    """Iteration counts of cold-started DAQP solves over sampled states.

    Attributes
    ----------
    n_states : int
        States evaluated (all sources).
    n_scenario_states : int
        Of which from the closed-loop scenario runs.
    worst : int
        Largest iteration count.
    worst_scenarios : int
        Largest count over the scenario states alone.
    p99, median : float
        Percentiles over all states.
    failures : int
        Solves that did not end optimal (exit flag <= 0).
    cap : int
        The design's iteration cap.
    widen : float
        Box widening factor.
    sources : tuple of SourceCount
        The counts per source: scenarios, ensemble (``n_states`` 0 when no ensemble is present), box.
    """

    n_states: int
    n_scenario_states: int
    worst: int
    worst_scenarios: int
    p99: float
    median: float
    failures: int
    cap: int
    widen: float
    sources: tuple[SourceCount, ...] = field(default=())

    @property
    def cap_ok(self) -> bool:
        """The cap covers the worst count with :data:`CAP_MARGIN`."""
        return self.cap >= CAP_MARGIN * self.worst

    def source(self, name: str) -> SourceCount | None:
        """The counts of source ``name`` (None if it was not sampled)."""
        return next((s for s in self.sources if s.name == name), None)

    def to_dict(self) -> dict[str, object]:
        """Plain data (for JSON)."""
        return {
            "n_states": self.n_states,
            "n_scenario_states": self.n_scenario_states,
            "worst_iterations": self.worst,
            "worst_iterations_scenarios": self.worst_scenarios,
            "p99_iterations": self.p99,
            "median_iterations": self.median,
            "failed_solves": self.failures,
            "iteration_cap": self.cap,
            "cap_margin_required": CAP_MARGIN,
            "cap_ok": self.cap_ok,
            "box_widen": self.widen,
            "sources": [s.to_dict() for s in self.sources],
        }


class _RecordingQP:
    """The DAQP path, recording the state ``(x̂[:2], buffer, τf)`` of every QP the controller hands it."""

    def __init__(self, design: EstimationMPCDesign) -> None:
        self.inner = DaqpQP(design.qp)
        self.rows: list[FloatArray] = []
        self.ctrl: EstimationMPC | None = None

    def solve(self, F: FloatArray, tau_w_hat: float) -> FloatArray | None:
        assert self.ctrl is not None
        est = self.ctrl.estimator
        wind = est.x_hat[3 : 3 + self.ctrl.design.mpc.n_wind]  # the wind states after the torque
        row = np.concatenate([est.x_hat[:2], est.commands, wind, [tau_w_hat]])
        if not np.allclose(free_responses(self.ctrl.design, row[None, :])[0], F, rtol=1e-9, atol=1e-12):
            raise ExportError("qp_bound: the controller's F is not Φ z + γ τf of its state (layout changed?)")
        self.rows.append(row)
        return self.inner.solve(F, tau_w_hat)


def scenario_states(design: EstimationMPCDesign, settings: Settings) -> FloatArray:
    """``(z, τf)`` rows of every QP the constrained controller solved on the compare scenarios (Python plant)."""
    rows: list[FloatArray] = []
    for sc in select_scenarios(settings, model=design.model):
        rec = _RecordingQP(design)
        ctrl = EstimationMPC(design, rec)
        rec.ctrl = ctrl
        simulate(ctrl, make_plant(design.model, settings, design.Ts), sc, settings)
        rows.extend(rec.rows)
    return np.array(rows)


class _RecordingBatchMPC(BatchMPC):
    """The batched constrained MPC, recording the ``(z, τf)`` of every row at every step.

    The rows are checked against the controller's own free response once per step, so a change of
    the batched controller's state layout is an error here, not a silently wrong sample.
    """

    def __init__(self, design: EstimationMPCDesign, n: int) -> None:
        super().__init__(design, n, constrained=True)
        self.rows: list[FloatArray] = []

    def _law(self, y: FloatArray, acc: np.ndarray) -> FloatArray:
        nb = self.design.dm.n_buffer
        wind = self._xh[3 : 3 + self.design.mpc.n_wind]  # the wind states after the torque
        z = np.vstack([self._xh[:2], self._buf[:nb], wind, self._tf[None, :]]).T
        F = self._free_response()
        mine = free_responses(self.design, z)
        if not np.allclose(mine, F.T, rtol=1e-9, atol=1e-9 * (1.0 + float(np.max(np.abs(F))))):
            raise ExportError("qp_bound: the batched MPC's state no longer gives F = Φ z + γ τf (layout changed?)")
        self.rows.append(z)
        return super()._law(y, acc)


@dataclass(frozen=True, eq=False)
class EnsembleSpec:
    """The plants of a sweep ensemble to sample states on (built by :func:`cwstab.steps.target.ensemble_spec`).

    Attributes
    ----------
    plants : PlantBatch
        The plants (J, K, B, Td per row).
    noise_seed, turb_seed : int arrays
        Per-row IMU-noise and turbulence seeds.
    scenarios : tuple of Scenario
        The sweep's scenarios.
    source : str
        How the ensemble was drawn (for the report).
    """

    plants: PlantBatch
    noise_seed: IntArray
    turb_seed: IntArray
    scenarios: tuple[Scenario, ...]
    source: str


@dataclass(frozen=True)
class EnsembleStates:
    """States met against the plants of a sweep ensemble (:func:`ensemble_states`)."""

    states: FloatArray
    """``(z, τf)`` rows (at most ``max_states``)."""
    n_met: int
    """States met in all (before the uniform subsample)."""
    note: str
    """Which plants and scenarios."""


def ensemble_states(
    design: EstimationMPCDesign, settings: Settings, spec: EnsembleSpec, *, max_states: int = 30_000, seed: int = 0
) -> EnsembleStates:
    """The constrained MPC's states against the plants of ``spec`` on its scenarios (batched engine, simple plant).

    At most ``max_states`` of the states met are kept, drawn uniformly (seed ``seed``).
    """
    plants = spec.plants
    tau_max = settings.wing.tau_max_Nm
    # the sensors the sweep's batched runs measure (run_batch's): the controllers' angle, and every configured
    # channel for an estimator that reads them (the IMU estimator)
    sigma, sensor = batch_sensor(settings, design.Ts)
    imus = resolved_imus(settings.sensors, design.Ts, settings.noise.imu_sigma_deg)
    met: list[FloatArray] = []
    for sc in spec.scenarios:
        ctrl = _RecordingBatchMPC(design, plants.n)
        plant = BatchSimplePlant(plants, design.Ts, tau_max, settings.sim.substeps)
        if isinstance(sc.disturbance, Turbulence):
            seeds = [int(x) for x in spec.turb_seed]
            tau_w: object = BatchTurbulence(sc.disturbance, seeds, settings, sc.duration_s + 2 * design.Ts)
        else:
            tau_w = SharedTorque(sc, settings, design.Ts / settings.sim.substeps)
        simulate_batch(
            ctrl,
            plant,
            tau_w,  # type: ignore[arg-type]
            sc.duration_s,
            sigma,
            spec.noise_seed,
            arm_m=settings.wing.arm_m,
            scenario=sc.name,
            sensor=sensor,
            imus=imus,
            faults=sc.sensor,
        )
        met.extend(ctrl.rows)
    allrows = np.concatenate(met)
    allrows = allrows[np.all(np.isfinite(allrows), axis=1)]
    n_met = len(allrows)
    if n_met > max_states:
        allrows = allrows[np.sort(np.random.default_rng(seed).choice(n_met, max_states, replace=False))]
    names = ", ".join(sc.name for sc in spec.scenarios)
    note = (
        f"{plants.n} plants of the sweep ensemble ({spec.source}) on {names}, batched constrained MPC: "
        f"{n_met} states met, {len(allrows)} solved"
    )
    return EnsembleStates(np.asarray(allrows, dtype=float), n_met, note)


def box_states(states: FloatArray, n: int, widen: float, tau_max: float, n_buffer: int, seed: int = 0) -> FloatArray:
    """``n`` states uniform in the box of ``states`` widened by ``widen`` × range per side."""
    lo, hi = states.min(axis=0), states.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    lo, hi = lo - widen * span, hi + widen * span
    buf = slice(2, 2 + n_buffer)
    lo[buf] = np.maximum(lo[buf], -tau_max)
    hi[buf] = np.minimum(hi[buf], tau_max)
    rng = np.random.default_rng(seed)
    return np.asarray(lo + (hi - lo) * rng.random((n, states.shape[1])), dtype=float)


def free_responses(design: EstimationMPCDesign, states: FloatArray) -> FloatArray:
    """F (rows, Np) of ``(θ̂, θ̂', buffer…, [wind states after the torque], τf)`` rows: ``Φ z + γ τf (+ Γ_w w)``."""
    mpc = design.mpc
    nz = mpc.Phi.shape[1]
    F = states[:, :nz] @ mpc.Phi.T + np.outer(states[:, -1], mpc.gamma)
    if mpc.gamma_wind is not None:
        F = F + states[:, nz : nz + mpc.n_wind] @ mpc.gamma_wind.T
    return np.asarray(F, dtype=float)


def cold_iterations(design: EstimationMPCDesign, states: FloatArray) -> tuple[np.ndarray, int]:
    """DAQP iterations of a cold-started solve for each ``(z, τf)`` row; and the number of failed solves."""
    qp = design.qp
    H, A = daqp_matrices(qp)
    sense = np.zeros(H.shape[0] + A.shape[0], dtype=np.int32)
    its = np.empty(len(states), dtype=np.int64)
    failed = 0
    F_all = free_responses(design, states)
    for k, (F, tf) in enumerate(zip(F_all, states[:, -1], strict=True)):
        f, bu, bl = daqp_vectors(qp, F, float(tf))
        _x, _fval, flag, info = daqp.solve(H, f, A, bu, bl, sense)
        its[k] = int(info["iterations"])
        failed += int(flag <= 0)
    return its, failed


def iteration_bound(
    design: EstimationMPCDesign,
    settings: Settings,
    *,
    n_box: int = 100_000,
    widen: float = 0.5,
    seed: int = 0,
    ensemble: EnsembleSpec | str | None = None,
    max_ensemble: int = 30_000,
) -> IterationBound:
    """Sample the scenario states, the sweep ensemble's (when given) and a box around them all.

    Parameters
    ----------
    design, settings
        The design and the settings it was made with.
    n_box : int
        Uniform samples in the widened box.
    widen : float
        Box widening, × the range per side.
    seed : int
        Seed of the box samples and of the ensemble subsample.
    ensemble : EnsembleSpec or str, optional
        The ensemble's plants (:func:`ensemble_states`), or why there is none (reported as such).
    max_ensemble : int
        Ensemble states solved at most.
    """
    sc = scenario_states(design, settings)
    ens: EnsembleStates | str = "not sampled"
    if isinstance(ensemble, str):
        ens = ensemble
    elif ensemble is not None:
        ens = ensemble_states(design, settings, ensemble, max_states=max_ensemble, seed=seed)
    ens_rows = ens.states if isinstance(ens, EnsembleStates) else np.empty((0, sc.shape[1]))
    box = box_states(np.vstack([sc, ens_rows]), n_box, widen, design.tau_max, design.dm.n_buffer, seed)
    its_sc, fail_sc = cold_iterations(design, sc)
    its_en, fail_en = cold_iterations(design, ens_rows)
    its_box, fail_box = cold_iterations(design, box)
    its = np.concatenate([its_sc, its_en, its_box])
    n_sc = len(select_scenarios(settings, model=design.model))
    box_note = f"uniform in the box of the states above, widened by {widen:g}× per side"
    sources = (
        SourceCount.of("scenarios", its_sc, fail_sc, f"every QP state of the {n_sc} compare scenarios (Python MPC)"),
        SourceCount.of("ensemble", its_en, fail_en, ens.note if isinstance(ens, EnsembleStates) else ens),
        SourceCount.of("box", its_box, fail_box, box_note),
    )
    return IterationBound(
        n_states=len(its),
        n_scenario_states=len(its_sc),
        worst=int(its.max()),
        worst_scenarios=int(its_sc.max()),
        p99=float(np.percentile(its, 99)),
        median=float(np.median(its)),
        failures=fail_sc + fail_en + fail_box,
        cap=int(design.qp.iter_cap),
        widen=widen,
        sources=sources,
    )


def design_md_section(design: EstimationMPCDesign, settings: Settings, *, sample: bool) -> str:
    """The constrained QP's size and solve bound as a Markdown section of design.md.

    With ``sample`` the iteration count is measured here (:func:`iteration_bound`, ≈ 5 s); without,
    the section states the QP and the exported cap only (``cwstab design --target`` adds the
    measured figures in its "On the target" section, :mod:`cwstab.report.target_section`).
    """
    qp = design.qp
    m = settings.mpc
    blocks = ", ".join(map(str, m.horizon_blocks)) or "none (every move free)"
    n = qp.n_v + qp.n_c
    lines = [
        "## The constrained QP on the target",
        "",
        (
            f"Move blocking: {blocks} ({qp.n_v} free moves over Np = {qp.Np}); soft output bound on the first "
            f"{qp.n_c} predicted outputs. DAQP problem: {n} variables, {n + 2 * qp.n_c} constraints ({n} simple "
            f"bounds). Iteration cap {qp.iter_cap} (`[mpc] qp_iter_cap`); a solve that reaches it is a counted "
            "fallback to the saturated explicit law."
        ),
    ]
    if sample:
        b = iteration_bound(design, settings)
        verdict = "covers it" if b.cap_ok else f"does NOT cover it with the margin of {CAP_MARGIN:g}"
        per = "; ".join(f"{c.name}: {c.n_states} states, worst {c.worst} ({c.note})" for c in b.sources)
        lines += [
            "",
            (
                f"DAQP iterations from a cold start over {b.n_states} sampled states: worst {b.worst}, p99 "
                f"{b.p99:g}, median {b.median:g}, failed solves {b.failures} ({per}). The cap {b.cap} {verdict}."
            ),
        ]
    return "\n".join(lines) + "\n"

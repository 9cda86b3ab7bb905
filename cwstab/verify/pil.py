"""Processor-in-the-loop: the exported controller on an emulated Cortex-M4F, in closed loop with the Python plant.

The controller of a design is cross-compiled for the Cortex-M4F (:func:`cwstab.export.firmware.cross_build`,
``-Os``, hard float) with ``target/pil_main.c`` and run in QEMU's ``mps2-an386`` board model
(Debian's ``qemu-system-arm``). UART0 is QEMU's stdio, a byte stream to this process: every Ts of
simulated time :func:`cwstab.simulate.closed_loop.simulate` hands the plant's measured roll
(float32) to :class:`PilController`, which writes it to the target and reads back the command,
the instructions ``cwstab_step`` executed, the DAQP iterations and the counters.

Instruction count: QEMU runs with ``-icount shift=10`` (every executed instruction advances the
virtual clock by 1024 ns), and the target reads SysTick (processor clock, 25 MHz on this board)
before and after ``cwstab_step``; at boot it times an empty measurement and a calibration loop
of a known instruction count, from which the host converts ticks to instructions exactly.
QEMU does not model pipeline timing, so a time in µs is an estimate: instructions × CPI / clock
at the stated :data:`CLOCK_HZ` and :data:`CPI`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cwstab.config import Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP
from cwstab.controllers.registry import c_variant_name
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.export.c_build import find_daqp_sources, require_daqp_sources
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.export.firmware import cross_build, ensure_cross_compiler, target_sources
from cwstab.fileio import atomic_write_text
from cwstab.simulate.closed_loop import SimResult, make_plant, simulate
from cwstab.simulate.plant_scenarios import PIL_SET, default_set
from cwstab.simulate.scenarios import Scenario, select_scenarios
from cwstab.validate import FloatArray
from cwstab.verify.pil_link import (  # re-exported: the target link moved there
    CLOCK_HZ,
    CPI,
    HELLO,
    ICOUNT_SHIFT,
    MACHINE,
    QEMU,
    QEMU_APT,
    PilController,
    StepRecord,
    ensure_qemu,
)

__all__ = [
    "CLOCK_HZ",
    "CPI",
    "HELLO",
    "ICOUNT_SHIFT",
    "MACHINE",
    "PIL_FILE",
    "QEMU",
    "QEMU_APT",
    "SUITE",
    "PilController",
    "PilRun",
    "StepRecord",
    "build_pil_image",
    "ensure_qemu",
    "export_design",
    "format_run",
    "iteration_fit",
    "python_commands",
    "run_pil",
    "run_pil_suite",
]

PIL_FILE = "pil.json"
"""Written by :func:`run_pil_suite` into its output directory."""


def export_design(design: EstimationMPCDesign, out: Path, digest: str = "pil") -> Path:
    """Write the float32 header and the controller sources of ``design`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / HEADER_NAME, render_gains_header(design, digest, double=False))
    write_controller_sources(out, double=False, design=design)
    return out


def build_pil_image(export_dir: Path, csrc: Path | None, *, constrained: bool) -> Path:
    """Cross-compile the PIL image of the controller in ``export_dir``; the ELF's path."""
    cc = ensure_cross_compiler(install=False)
    build = Path(export_dir) / "pil" / c_variant_name(constrained)
    tgt = target_sources(build / "target")
    elf, _ = cross_build(export_dir, csrc, tgt["pil_main.c"], build, constrained=constrained, cc=cc)
    return elf


@dataclass(frozen=True)
class PilRun:
    """One PIL closed-loop run and its comparison with the Python controller on the same readings."""

    scenario: str
    variant: str
    faults: bool
    result: SimResult
    readings: FloatArray
    tau_python: FloatArray
    records: tuple[StepRecord, ...] = field(repr=False)
    tau_max: float = 0.0
    iso_python: tuple[int, int] = (0, 0)
    """Two-IMU builds: the Python controller's isolations and re-admissions in the same closed loop."""

    @property
    def max_err(self) -> float:
        """Largest |τ_target − τ_Python| over the run, N·m."""
        return float(np.max(np.abs(self.result.tau_cmd - self.tau_python)))

    @property
    def instructions(self) -> np.ndarray:
        """Instructions of each ``cwstab_step``."""
        return np.array([r.instructions for r in self.records])

    def summary(self) -> dict[str, object]:
        """Plain-data figures of the run."""
        ins = self.instructions
        iters = np.array([r.iterations for r in self.records])
        last = self.records[-1]
        return {
            "scenario": self.scenario,
            "variant": self.variant,
            "sensor_faults": self.faults,
            "steps": len(self.records),
            "max_abs_tau_error_Nm": self.max_err,
            "max_abs_tau_error_per_tau_max": self.max_err / self.tau_max,
            "max_abs_tau_Nm": float(np.max(np.abs(self.result.tau_cmd))),
            "all_finite": bool(np.all(np.isfinite(self.result.tau_cmd))),
            "instructions_median": int(np.median(ins)),
            "instructions_p99": int(np.percentile(ins, 99)),
            "instructions_max": int(ins.max()),
            "instructions_max_after_first": int(ins[1:].max()) if len(ins) > 1 else int(ins.max()),
            "us_max_estimate": float(ins.max() * CPI / CLOCK_HZ * 1e6),
            "iterations_max": int(iters.max()),
            "qp_fallbacks": last.fallbacks,
            "rejected": last.rejected,
            "sensor_failures": last.failures,
            "iteration_cap_hits": last.cap_hits,
            "stack_peak_bytes": max(r.stack_bytes for r in self.records),
            **self._fast_summary(),
            **self._iso_summary(),
        }

    def _iso_summary(self) -> dict[str, object]:
        """The two-IMU cross check's counts on the target, beside Python's in the same closed loop; {} otherwise."""
        if self.result.imu_isolations is None:
            return {}
        return {
            "imu_isolations": self.result.imu_isolations,
            "imu_recoveries": self.result.imu_recoveries,
            "imu_isolations_python": self.iso_python[0],
            "imu_recoveries_python": self.iso_python[1],
        }

    def _fast_summary(self) -> dict[str, object]:
        """Instructions per IMU sample (``cwstab_imu_sample``) of an IMU-estimator build; {} otherwise."""
        n = sum(r.fast_samples for r in self.records)
        if n == 0:
            return {}
        per_step = np.array([r.fast_instructions_total / r.fast_samples for r in self.records if r.fast_samples])
        return {
            "fast_samples": n,
            "fast_instructions_mean": float(sum(r.fast_instructions_total for r in self.records) / n),
            "fast_instructions_median_of_periods": int(np.median(per_step)),
            "fast_instructions_max": max(r.fast_instructions_max for r in self.records),
        }


def python_commands(design: EstimationMPCDesign, constrained: bool, readings: FloatArray) -> FloatArray:
    """The Python controller's commands for ``readings`` (the PIL's reference), N·m."""
    ctrl = EstimationMPC(design, DaqpQP(design.qp) if constrained else None)
    return np.array([ctrl.step(float(y)) for y in readings])


def run_pil(
    design: EstimationMPCDesign,
    elf: Path,
    scenario: Scenario,
    settings: Settings,
    *,
    constrained: bool,
) -> PilRun:
    """Close the loop on ``scenario``: Python plant, controller on the emulated target.

    The scenario's own sensor faults (``[scenarios.NAME] sensor``, e.g. the built-in ``step_15lb_faults``)
    corrupt the readings the target receives, exactly as in ``cwstab compare``; ``r.theta_meas`` is what it saw.
    """
    name = c_variant_name(constrained)
    channels = () if design.sensing is None else design.sensing.channel_names
    iso = None if design.sensing is None or design.sensing.isolation is None else design.sensing.isolation.imus
    target = PilController(elf, design.Ts, f"pil_{name}", channels=channels, isolation=iso)
    try:
        plant = make_plant(design.model, settings, design.Ts)
        r = simulate(target, plant, scenario, settings)
        readings = np.array(r.theta_meas, dtype=float)
        # the target receives float32; the Python reference gets the same numbers
        readings = readings.astype(np.float32).astype(float)
        if channels:
            # the IMU estimator's reference is the Python controller in the same closed loop (same plant, seeded
            # sensors): replayed open loop, its law + estimator alone amplify a float32 rounding (docs/pil.md)
            py = EstimationMPC(design, DaqpQP(design.qp) if constrained else None)
            ref = simulate(py, make_plant(design.model, settings, design.Ts), scenario, settings)
            tau_py = ref.tau_cmd
            iso_py = (ref.imu_isolations or 0, ref.imu_recoveries or 0)
        else:
            tau_py = python_commands(design, constrained, readings)
            iso_py = (0, 0)
        return PilRun(
            scenario=scenario.name,
            variant=name,
            faults=r.faulted_samples > 0,
            result=r,
            readings=readings,
            tau_python=tau_py,
            records=tuple(target.records),
            tau_max=design.tau_max,
            iso_python=iso_py,
        )
    finally:
        target.close()


SUITE = ("step_15lb", "step_30lb", "step_15lb_faults")
"""The PIL suite: two weight steps and the hardening issue's sensor-fault scenario (a 1 s NaN burst from
t = 12 s and a 1e30 rad spike at t = 20 s on the 15 lb step), on the paper's wing; on any other plant the same
three as τmax-relative scenarios (``cwstab.simulate.plant_scenarios.PIL_SET``)."""


def run_pil_suite(
    design: EstimationMPCDesign,
    settings: Settings,
    out: Path,
    *,
    daqp_src: Path | None = None,
    digest: str = "pil",
    progress: Callable[[str], None] | None = None,
) -> list[PilRun]:
    """Export (float32, header digest ``digest``), cross-compile both builds and run :data:`SUITE` on each.

    Writes ``out/pil.json``.
    """
    ensure_cross_compiler(install=False)
    ensure_qemu(install=False)
    csrc = require_daqp_sources(daqp_src) if daqp_src is not None else find_daqp_sources()
    if csrc is None:
        csrc = require_daqp_sources(None)
    export = export_design(design, Path(out) / "export", digest)
    suite = default_set(design.model, SUITE, PIL_SET)  # the plant's own steps when it is not the paper's wing
    scenarios = {sc.name: sc for sc in select_scenarios(settings, suite, model=design.model)}
    runs = []
    for constrained in (False, True):
        elf = build_pil_image(export, csrc, constrained=constrained)
        for name in suite:
            run = run_pil(design, elf, scenarios[name], settings, constrained=constrained)
            runs.append(run)
            if progress is not None:
                progress(format_run(run))
    doc = {
        "target": f"Cortex-M4F on QEMU {MACHINE} (-icount shift={ICOUNT_SHIFT})",
        "precision": "float",
        "clock_hz_assumed": CLOCK_HZ,
        "cpi_assumed": CPI,
        "runs": [r.summary() for r in runs],
    }
    atomic_write_text(Path(out) / PIL_FILE, json.dumps(doc, indent=2, sort_keys=True) + "\n")
    return runs


def format_run(run: PilRun) -> str:
    """One line for the console."""
    s = run.summary()
    return (
        f"{s['variant']:18s} {s['scenario']:17s} "
        f"max|tau_target-tau_py| {s['max_abs_tau_error_per_tau_max']:.2e} tau_max, "
        f"instructions median {s['instructions_median']} max {s['instructions_max']} "
        f"(~{s['us_max_estimate']:.0f} us at {CLOCK_HZ / 1e6:.0f} MHz, CPI {CPI}), "
        f"iterations max {s['iterations_max']}, "
        f"fallbacks {s['qp_fallbacks']}, rejected {s['rejected']}, stack {s['stack_peak_bytes']} B"
        + (
            f"; IMU fast step: {s['fast_samples']} samples, instructions mean {s['fast_instructions_mean']:.0f} "
            f"max {s['fast_instructions_max']}"
            if "fast_samples" in s
            else ""
        )
    )


def iteration_fit(runs: list[PilRun], worst: int, cap: int) -> dict[str, float]:
    """Least-squares instructions ≈ base + per_iteration × iterations over the constrained PIL steps (not the first)."""
    pts = [
        (r.iterations, r.instructions) for run in runs if run.variant == c_variant_name(True) for r in run.records[1:]
    ]
    it = np.array([p[0] for p in pts], dtype=float)
    ins = np.array([p[1] for p in pts], dtype=float)
    per, base = np.polyfit(it, ins, 1) if np.ptp(it) > 0 else (0.0, float(ins.mean()))
    at_worst, at_cap = base + per * worst, base + per * cap
    us = CPI / CLOCK_HZ * 1e6
    return {
        "base": float(base),
        "per_iteration": float(per),
        "at_worst": float(at_worst),
        "at_worst_us": float(at_worst * us),
        "at_cap": float(at_cap),
        "at_cap_us": float(at_cap * us),
    }

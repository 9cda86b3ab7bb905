"""The target step: a design measured on the Cortex-M4F (``cwstab design --target``, ``make pil``).

:func:`measure_target` draws the sweep ensemble the iteration bound samples (:func:`ensemble_spec`:
what ``cwstab sweep --model MODEL`` would draw with the same settings) and runs
:func:`cwstab.verify.on_target.measure_on_target` (footprint, iteration bound, PIL → embedded.json).
``python -m cwstab.steps.target OUT [--model M] [--config C]`` is ``make pil`` (docs/pil.md).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from cwstab.config import Settings
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import ConfigError, ModelError
from cwstab.model import RollModel
from cwstab.steps.inputs import load_model
from cwstab.sweep.ensemble import read_covariance
from cwstab.sweep.spec import build_spec
from cwstab.verify.on_target import TargetRun, measure_on_target
from cwstab.verify.qp_bound import EnsembleSpec

ENSEMBLE_PLANTS = 200
"""Plants of the sweep ensemble simulated for the iteration bound (the first ones drawn; 200 = `make sweep`)."""


def ensemble_spec(
    design: EstimationMPCDesign, settings: Settings, model_path: Path | None, n_plants: int = ENSEMBLE_PLANTS
) -> EnsembleSpec | str:
    """The first ``n_plants`` plants (and seeds, scenarios) of the sweep ensemble around ``design.model``.

    Returns the reason instead when there is no ensemble: no model file with ``[covariance]`` or
    ``[stderr]`` (the nominal wing) and no ``[sweep]`` distribution, or no parameter spread.
    """
    sw = settings.sweep
    if model_path is None and sw.source == "covariance" and not any((sw.J, sw.K, sw.B, sw.Td)):
        return "no sweep ensemble: no model file with [covariance] or [stderr] (nominal wing), no [sweep] distribution"
    try:
        cov = read_covariance(model_path) if model_path is not None else None
        spec = build_spec(design.model, settings, cov)
    except (ConfigError, ModelError) as exc:
        return f"no sweep ensemble ({exc})"
    ens = spec.ensemble
    if not ens.spread:
        return "no sweep ensemble (no parameter spread)"
    rows = np.arange(min(n_plants, ens.n))
    source = f"{ens.source}; [sweep] seed {sw.seed}, first {rows.size} of {ens.n} samples"
    return EnsembleSpec(ens.plants(rows), ens.noise_seed[rows], ens.turb_seed[rows], tuple(spec.scenarios), source)


def measure_target(
    design: EstimationMPCDesign,
    settings: Settings,
    design_dir: Path,
    *,
    model_path: Path | None,
    model_label: str,
    design_hash: str,
    install: bool = True,
    out: Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> TargetRun:
    """Measure ``design`` (exported in ``design_dir``) on the Cortex-M4F, the bound over its sweep ensemble included."""
    return measure_on_target(
        design,
        settings,
        design_dir,
        ensemble=ensemble_spec(design, settings, model_path),
        model_label=model_label,
        design_hash=design_hash,
        install=install,
        out=out,
        progress=progress,
    )


def target_design_model(model_path: Path | None) -> RollModel:
    """The model ``main`` designs on: the nominal wing, or the model.toml's design model (Td_eff = Td + Tm).

    Raises
    ------
    ModelError
        A bad model.toml, or one without Td.
    """
    return load_model(model_path, None)[0]


def main(argv: list[str] | None = None) -> int:
    """``python -m cwstab.steps.target OUT [--model MODEL.toml] [--config CONFIG.toml]`` (``make pil``).

    Designs the controller (nominal wing unless ``--model``), exports it (float32) to ``OUT/export``
    and measures it on the target; writes ``OUT/embedded.json`` and ``OUT/embedded.md`` (the section
    design.md and the report show). Exit 1 when the PIL equivalence (1e-3 τmax) or the cap fails,
    2 on bad input or when the PIL could not run.
    """
    import argparse
    import sys

    from cwstab.config import load_settings
    from cwstab.design.bundle import design_estimation_mpc
    from cwstab.errors import CwstabError
    from cwstab.fileio import atomic_write_text
    from cwstab.report.target_section import section_markdown, target_section
    from cwstab.verify.pil import export_design

    ap = argparse.ArgumentParser(prog="python -m cwstab.steps.target")
    ap.add_argument("out", type=Path)
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument("--config", type=Path, default=None)
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        settings = load_settings(args.config)
        model = target_design_model(args.model)
        design = design_estimation_mpc(model, settings)
        export = export_design(design, Path(args.out) / "export", "pil")
        run = measure_target(
            design,
            settings,
            export,
            model_path=args.model,
            model_label="nominal" if args.model is None else str(args.model),
            design_hash="pil",
            install=False,
            out=Path(args.out),
            progress=print,
        )
    except CwstabError as exc:
        print(f"cwstab: error: {exc}", file=sys.stderr)
        return 2
    md = "\n".join(section_markdown(target_section(run.embedded))) + "\n"
    atomic_write_text(Path(args.out) / "embedded.md", md)
    print(md)
    if run.worst_pil_error is None:
        print(f"cwstab: error: the PIL did not run ({run.embedded.pil_not_measured})", file=sys.stderr)
        return 2
    print(f"largest |tau_target - tau_python| over the suite: {run.worst_pil_error:.2e} tau_max (required <= 1e-3)")
    return 0 if run.worst_pil_error <= 1e-3 and run.embedded.cap_ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

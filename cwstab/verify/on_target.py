"""One design measured on the target: footprint, DAQP iteration bound, processor in the loop → ``embedded.json``.

:func:`measure_on_target` is what ``cwstab design --target cortex-m4`` runs (and so ``make report``
when arm-none-eabi-gcc is installed) and what ``make pil`` runs (both through :mod:`cwstab.steps.target`,
which draws the sweep ensemble): the cross-built footprint of both
builds (:func:`cwstab.export.firmware.build_firmware`), the cold-start iteration counts over the
scenario, sweep-ensemble and box states (:func:`cwstab.verify.qp_bound.iteration_bound`), and, when
``qemu-system-arm`` is installed, the PIL suite of both builds (:func:`cwstab.verify.pil.run_pil_suite`).
Measured on this 2-core machine: ≈ 15–20 s in all (docs/pil.md).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from cwstab.artifacts.embedded_json import EMBEDDED_FILE, Embedded, read_embedded, write_embedded
from cwstab.config import Settings
from cwstab.controllers.registry import c_variants
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.export.c_build import fetch_daqp_sources, find_daqp_sources
from cwstab.export.firmware import build_firmware
from cwstab.verify.pil import PIL_FILE, QEMU, QEMU_APT, format_run, iteration_fit, run_pil_suite
from cwstab.verify.qp_bound import EnsembleSpec, iteration_bound

PIL_DIR = "pil"
"""Sub-directory of the design directory with the PIL's float32 export, images and pil.json."""


@dataclass(frozen=True)
class TargetRun:
    """What :func:`measure_on_target` measured."""

    embedded: Embedded
    lines: tuple[str, ...]
    """Console summary (footprint, iterations, one line per PIL run)."""
    worst_pil_error: float | None
    """Largest |τ_target − τ_Python| / τmax over the PIL runs (None without a PIL run)."""


def measure_on_target(
    design: EstimationMPCDesign,
    settings: Settings,
    design_dir: Path,
    *,
    ensemble: EnsembleSpec | str | None,
    model_label: str,
    design_hash: str,
    pil: bool = True,
    install: bool = True,
    daqp_src: Path | None = None,
    out: Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> TargetRun:
    """Measure ``design`` (exported in ``design_dir``) on the Cortex-M4F; write ``embedded.json``.

    Parameters
    ----------
    design, settings
        The design and its settings.
    design_dir : Path
        Holds cwstab_gains.h and the controller sources (a ``cwstab design`` output or its stage);
        the footprint build lands in ``design_dir/firmware``, the PIL in ``design_dir/pil``.
    ensemble : EnsembleSpec or str or None
        The sweep ensemble's plants for the iteration bound, or why there is none
        (:func:`cwstab.steps.target.ensemble_spec`).
    model_label, design_hash : str
        Recorded in embedded.json.
    pil : bool
        Run the PIL suite when qemu-system-arm is installed (otherwise embedded.json says why not).
    install : bool
        Install the cross compiler with apt-get when it is missing (as ``make firmware`` does).
    daqp_src : Path, optional
        DAQP sources (looked up or fetched otherwise).
    out : Path, optional
        Directory of embedded.json (default ``design_dir``).
    progress : callable, optional
        Called with each console line as it is measured.
    """
    design_dir = Path(design_dir)
    say = progress or (lambda _s: None)
    fp = build_firmware(design_dir, daqp_src, variants=c_variants(), install=install)
    lines = [str(fp)]
    say(lines[-1])
    bound = iteration_bound(design, settings, ensemble=ensemble)
    per_source = ", ".join(f"{s.name} {s.worst} ({s.n_states})" for s in bound.sources)
    lines.append(f"DAQP iterations over {bound.n_states} states: worst {bound.worst} [{per_source}], cap {bound.cap}")
    say(lines[-1])
    pil_doc: dict[str, object] | None = None
    why = ""
    worst: float | None = None
    if not pil:
        why = "not asked for"
    elif shutil.which(QEMU) is None:
        why = f"{QEMU} not found: `make pil-tools` or `apt-get install {' '.join(QEMU_APT)}` installs it"
    else:
        csrc = find_daqp_sources(daqp_src) or fetch_daqp_sources(design_dir / "firmware" / "daqp-src")
        runs = run_pil_suite(design, settings, design_dir / PIL_DIR, daqp_src=csrc, digest=design_hash, progress=say)
        lines += [format_run(r) for r in runs]
        pil_doc = json.loads((design_dir / PIL_DIR / PIL_FILE).read_text(encoding="utf-8"))
        pil_doc["instructions_per_iteration"] = iteration_fit(runs, bound.worst, bound.cap)
        worst = max(r.max_err / r.tau_max for r in runs)
    doc = {
        "model": model_label,
        "design_hash": design_hash,
        "settings_digest": design.settings_digest,
        "footprint": fp.to_dict(),
        "qp_iterations": bound.to_dict(),
        "pil": pil_doc,
        "pil_not_measured": why or None,
    }
    path = write_embedded(Path(out or design_dir) / EMBEDDED_FILE, doc)
    emb = read_embedded(path)
    assert emb is not None
    return TargetRun(emb, tuple(lines), worst)

"""The project pipeline: a project file (``cwstab.toml``) → identify → design → compare → (sweep) → report.

``cwstab run PROJECT`` and ``make report PROJECT=...`` call :func:`run_project`. The project file is read
and checked whole first (:func:`cwstab.artifacts.project_toml.read_project`), then every step runs into
one stage of the output directory, which enters it only when the report is written: a failing step (a
log that does not fit, an unstable design) leaves the output directory as it was. The output directory
holds ``model.toml``, ``identify/``, ``design/``, ``compare/``, ``sweep/`` (with ``[report] sweep_samples``),
``report.md``, ``report.pdf`` and ``figures/``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from cwstab.artifacts.design_json import load_design
from cwstab.artifacts.model_toml import read_model_toml
from cwstab.artifacts.project_toml import Project
from cwstab.fileio import check_output_path, staged_dir
from cwstab.simulate.plant_scenarios import is_paper_wing
from cwstab.staging import MANIFEST
from cwstab.steps.compare import CompareRequest, compare_step
from cwstab.steps.design import DESIGN_JSON, design_step
from cwstab.steps.design_noise import config_sets_sigma
from cwstab.steps.identify import identify_step
from cwstab.steps.report import report_step

MODEL = "model.toml"
IDENTIFY, DESIGN, COMPARE, SWEEP, REPORT_TMP = "identify", "design", "compare", "sweep", ".report"


@dataclass(frozen=True)
class ProjectRun:
    """What :func:`run_project` wrote.

    Attributes
    ----------
    out : Path
        The output directory.
    report : Path
        ``report.md`` in it.
    paper_wing : bool
        Whether the identified model is the paper's wing (it then gets the wing's lb scenarios).
    scenarios : tuple of str
        The scenarios compared.
    """

    out: Path
    report: Path
    paper_wing: bool
    scenarios: tuple[str, ...]


def run_project(project: Project, progress: Callable[[str], None] | None = None) -> ProjectRun:
    """Run the whole pipeline of ``project`` into ``project.default_out()`` (staged: all or nothing).

    Raises
    ------
    CwstabError
        Any step's error (bad log, identification refused, unstable design, ...); nothing is written then.
    """
    say = progress or (lambda _msg: None)
    out = project.default_out()
    inputs = [project.path, project.config, *project.estimate, *project.validate]
    check_output_path("--out", out, inputs, directory=True)
    with staged_dir(out, "project") as stage:
        model = stage / MODEL
        res = identify_step(
            project.estimate,
            project.ident,
            validate=project.validate,
            columns=project.columns,
            resample=project.resample,
            out=model,
            report=stage / IDENTIFY,
        )
        fitted = ", ".join(f"{p.name} {p.value:.4g}" for p in res.params)
        say(f"identify: {fitted} ({len(project.estimate)} log(s), {len(project.validate)} held out)")
        wing = is_paper_wing(read_model_toml(model))
        explicit = config_sets_sigma(project.config)  # the project's config setting σ is the user's choice
        run = design_step(
            model,
            None,
            None,
            stage / DESIGN,
            settings=project.settings,
            sigma_explicit=explicit,
            shown_as=(stage, out),
        )
        designed = load_design(stage / DESIGN / DESIGN_JSON).settings  # with the σ the design chose
        kind = "the paper's wing: its lb scenarios" if wing else "not the paper's wing: τmax-relative scenarios"
        say(f"design: {run.content_hash[:16]} ({kind})")
        req = CompareRequest(
            design_dir=stage / DESIGN,
            scenarios=project.scenarios or None,
            controllers=project.controllers or None,
            plant=project.plant,
            limit=project.limit,
            out=stage / COMPARE,
        )
        cmp = compare_step(req)
        scenarios = tuple(sc.name for sc in cmp.result.scenarios)
        say(f"compare: {len(scenarios)} scenarios × {len(cmp.result.controllers)} controllers ({', '.join(scenarios)})")
        sweep_dir = _sweep(project, model, stage / SWEEP, say) if project.sweep_samples else None
        tmp = stage / REPORT_TMP
        report_step(
            model,
            stage / DESIGN,
            stage / COMPARE,
            tmp,
            identify=stage / IDENTIFY,
            sweep=sweep_dir,
            settings=designed,
            shown_as=(stage, out),
            title=f"{project.name}: identified model, design review and comparison"
            + (f" ({project.description})" if project.description else ""),
        )
        for entry in os.listdir(tmp):  # report.md, report.pdf, figures/ at the top of the output directory
            if entry != MANIFEST:
                os.replace(tmp / entry, stage / entry)
        (tmp / MANIFEST).unlink(missing_ok=True)
        tmp.rmdir()
    say(f"report: {out / 'report.md'}")
    return ProjectRun(out, out / "report.md", wing, scenarios)


def _sweep(project: Project, model: Path, out: Path, say: Callable[[str], None]) -> Path:
    """The robustness sweep of the report (``[report] sweep_samples``), in this process."""
    from cwstab.steps.sweep import SweepRequest, sweep_step

    tau = project.settings.wing.tau_max_Nm
    req = SweepRequest(out, model_path=model, config=project.config, samples=project.sweep_samples, tau_max=tau)
    sweep_step(req)
    say(f"sweep: {project.sweep_samples} samples")
    return out

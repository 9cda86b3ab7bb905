"""Assemble a report from the pipeline's outputs into one :class:`Report` object.

Inputs (each written by its own command; the report only reads them):

* ``model.toml`` (``cwstab identify``): parameters, standard errors, 95 % intervals, fit per log,
  residual tests, source logs with hashes, identifiability statements;
* the identify report directory (``--report`` of ``cwstab identify``): its PNG figures;
* the design directory (``cwstab design``): ``design.json`` (the review numbers) and the exported
  files, listed with their SHA-256;
* the compare directory (``cwstab compare``): ``metrics.csv`` and ``trajectories.csv``.

The Markdown and the PDF are both rendered from the same :class:`Report`; neither parses the other.
"""

from __future__ import annotations

import datetime as dt
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cwstab import __version__
from cwstab.artifacts import metrics_csv, torque_study_csv, trajectories_csv
from cwstab.artifacts.design_dir import DesignSummary, read_design_dir
from cwstab.artifacts.metrics_csv import MetricsRecord, read_metrics
from cwstab.artifacts.model_toml import LogFitEntry, NoiseEntry, ParamEntry, read_model_file
from cwstab.artifacts.torque_study_csv import StudyRow, read_study
from cwstab.artifacts.trajectories_csv import Trajectory, read_trajectories
from cwstab.config import Settings
from cwstab.controllers.registry import role_name
from cwstab.errors import ConfigError, ReportError
from cwstab.fileio import sha256_file
from cwstab.model import RollModel
from cwstab.report.claims import Claim, ClaimCriteria, compute_claims, sensor_peak_claim
from cwstab.report.sensors_section import SensorsSection, sensors_section
from cwstab.simulate.plant_scenarios import STEP, WING_STEP, is_paper_wing
from cwstab.simulate.scenarios import known_scenarios

PAPER_FIGURE_SCENARIOS = ("step_15lb", "square_gust_15lb", "wind_profile")
"""Scenarios whose paper figures are recreated (wingtip, motor commands, wind torque)."""


@dataclass(frozen=True)
class Identification:
    """What ``model.toml`` (and the identify report) say."""

    path: Path
    model: RollModel
    params: tuple[ParamEntry, ...]
    fits: tuple[LogFitEntry, ...]
    sources: tuple[tuple[str, str, str], ...]
    """(path, sha256, role) of each log."""
    identifiability: tuple[tuple[str, str], ...]
    figures: tuple[tuple[Path, str], ...]
    """PNG files of the identify report (measured vs model, residuals) with their captions, in name order."""
    noise: NoiseEntry | None = None
    """model.toml's ``[noise]`` (the sensor noise identified from the logs), None without one."""


@dataclass(frozen=True, eq=False)
class Comparison:
    """Metrics and trajectories of ``cwstab compare``."""

    path: Path
    rows: tuple[MetricsRecord, ...]
    trajectories: Mapping[tuple[str, str], Trajectory]
    edges: Mapping[str, tuple[float, ...]]
    """Disturbance-change times per scenario, s."""
    study: tuple[StudyRow, ...] = ()
    """The torque-limit tuning study (``torque_study.csv``), when the comparison ran it."""

    def metric(self, scenario: str, controller: str) -> MetricsRecord | None:
        """The row of (scenario, controller), or None."""
        for r in self.rows:
            if r.scenario == scenario and r.controller == controller:
                return r
        return None


@dataclass(frozen=True, eq=False)
class Report:
    """Everything the report shows; rendered to Markdown and PDF."""

    title: str
    generated_utc: str
    version: str
    settings_digest: str
    tau_max_Nm: float
    ident: Identification
    design: DesignSummary
    compare: Comparison
    claims: tuple[Claim, ...]
    verdict: tuple[str, ...]
    paper_wing: bool = True
    """Whether the identified model is the paper's wing (:func:`cwstab.simulate.plant_scenarios.is_paper_wing`)."""
    sensors: SensorsSection | None = None
    """The sensors section (:mod:`cwstab.report.sensors_section`), None when it would say nothing new."""

    @property
    def shows_claims(self) -> bool:
        """Whether the paper-claims section is shown: only when the paper's configuration was run, i.e. the model
        is the paper's wing and the run has data for at least one claim (its scenarios and controllers); a run on
        another plant, or on the wing's own other scenarios, gets no "0 of 9"."""
        return self.paper_wing and any(c.met is not None for c in self.claims)


def read_identification(model_path: Path, identify_dir: Path | None = None) -> Identification:
    """Read ``model.toml`` (:func:`cwstab.artifacts.model_toml.read_model_file`) and the PNGs of the identify report
    directory, when given."""
    mf = read_model_file(model_path)
    figures: tuple[tuple[Path, str], ...] = ()
    if identify_dir is not None:
        figures = _identify_figures(Path(identify_dir))
    return Identification(
        Path(model_path), mf.model, mf.params, mf.fits, mf.sources, mf.identifiability, figures, mf.noise
    )


_IMG = re.compile(r"!\[([^\]]*)\]\(([^)\s]+)\)")


def confined(root: Path, link: str, where: Path) -> Path:
    """``root/link`` resolved (symbolic links followed); a ReportError when it leaves ``root``.

    A report copies the figures its inputs link into report.md and report.pdf, so a link must not
    reach outside the input directory (``../../elsewhere/private.png``, an absolute path, or a
    symbolic link pointing out): such a link is an error naming it, not silently dropped
    (docs/safety.md).
    """
    base = root.resolve()
    target = (root / link).resolve()
    if not target.is_relative_to(base):
        raise ReportError(f"{where}: the figure link {link!r} points outside {root} (to {target}); refused")
    return target


def _identify_figures(d: Path) -> tuple[tuple[Path, str], ...]:
    """The identify report's figures: those ``identify.md`` links (so stale PNGs of logs no longer
    fitted are left out), captioned with their alt text; every PNG when there is no identify.md."""
    if not d.is_dir():
        raise ReportError(f"{d}: identify report directory not found")
    md = d / "identify.md"
    if md.is_file():
        links = [(m.group(2), m.group(1)) for m in _IMG.finditer(md.read_text(encoding="utf-8"))]
        found = [(confined(d, link, md), alt) for link, alt in links]
        missing = [str(p) for p, _ in found if not p.is_file()]
        if missing:
            raise ReportError(f"{md}: links figure(s) that do not exist: {', '.join(missing)}")
    else:
        found = [(confined(d, p.name, d), p.stem.replace("_", " ")) for p in sorted(d.glob("*.png"))]
    return tuple((p, f"Measured vs identified-model roll and the residual: {alt}.") for p, alt in found)


def scenario_edges(
    settings: Settings, trajectories: Mapping[tuple[str, str], Trajectory], model: RollModel | None = None
) -> dict[str, tuple[float, ...]]:
    """Disturbance edges of each scenario in the run: from its definition (``model``'s scenarios and the config's),
    else from jumps of τw."""
    try:
        known = known_scenarios(settings, model)
    except ConfigError:
        known = {}
    out: dict[str, tuple[float, ...]] = {}
    for (sc, _c), tr in trajectories.items():
        if sc in out:
            continue
        if sc in known:
            out[sc] = tuple(float(e) for e in known[sc].edges())
        else:
            jump = np.abs(np.diff(tr.tau_w))
            thr = 0.05 * max(float(np.max(np.abs(tr.tau_w))), 1e-9)
            out[sc] = tuple(float(tr.t[i + 1]) for i in np.flatnonzero(jump > thr))
    return out


def _verdict(design: DesignSummary, comp: Comparison, claims: tuple[Claim, ...], wing: bool = True) -> tuple[str, ...]:
    lines = []
    if design.stable is not None:
        rho = f" (closed-loop spectral radius {design.spectral_radius:.4f})" if design.spectral_radius else ""
        lines.append(("Stable" if design.stable else "**Unstable**") + f" at nominal{rho}.")
    if design.margins:
        lines.append("Margins: " + "; ".join(f"{k} {v}" for k, v in design.margins) + ".")
    if design.grid is not None and design.grid_stable_frac is not None:
        n = design.grid.radius.size
        k = int(np.count_nonzero(design.grid.radius < 1.0))
        lines.append(
            f"Robustness grid ({design.grid.span_text()}): {k} of {n} plants stable "
            f"({100 * design.grid_stable_frac:.1f} %)."
        )
    if design.warnings:
        lines.append(f"Design warnings: {len(design.warnings)} (listed in the design review).")
    step, what = (WING_STEP, "a 15 lb weight") if wing else (STEP, "a 0.5 τmax torque step")
    pid, mpc = comp.metric(step, role_name("baseline")), comp.metric(step, role_name("proposed"))
    if pid is not None and mpc is not None:
        if math.isfinite(pid.settling_time_s) and math.isfinite(mpc.settling_time_s):
            red = 100.0 * (1.0 - mpc.settling_time_s / pid.settling_time_s)
            lines.append(
                f"Settling after {what}: constrained MPC {_secs(mpc.settling_time_s)} vs PID "
                f"{_secs(pid.settling_time_s)} ({red:.0f} % shorter)."
            )
        else:
            lines.append(
                f"Settling after {what}: constrained MPC {_secs(mpc.settling_time_s)}; PID "
                + ("did not settle." if math.isinf(pid.settling_time_s) else f"{_secs(pid.settling_time_s)}.")
            )
    judged = [c for c in claims if c.met is not None]
    if judged and wing:  # no verdict on the paper from a run without its scenarios or on another plant
        n_met = sum(c.met is True for c in judged)
        missing = len(claims) - len(judged)
        lines.append(
            f"Paper claims met: {n_met} of {len(judged)} judged"
            + (f" ({missing} without data in this run)" if missing else "")
            + " (see the paper-claims table)."
        )
    return tuple(lines)


def _secs(x: float) -> str:
    """A settling time as the verdict writes it (``1 decimal s``; ``did not settle`` when infinite)."""
    return "did not settle" if math.isinf(x) else f"{x:.1f} s"


def assemble_report(
    model: Path,
    design_dir: Path,
    compare_dir: Path,
    identify_dir: Path | None = None,
    settings: Settings | None = None,
    criteria: ClaimCriteria | None = None,
    now: dt.datetime | None = None,
) -> Report:
    """Read the outputs of identify, design and compare into a :class:`Report`.

    Parameters
    ----------
    model : Path
        ``model.toml`` of ``cwstab identify``.
    design_dir : Path
        Output directory of ``cwstab design`` (``design.json`` and the exported files).
    compare_dir : Path
        Output directory of ``cwstab compare`` (``metrics.csv``, ``trajectories.csv``).
    identify_dir : Path, optional
        ``--report`` directory of ``cwstab identify`` (its PNG figures).
    settings : Settings, optional
        The settings of the run (scenario edges, τmax); defaults when omitted.
    criteria : ClaimCriteria, optional
        Tolerances of the paper-claims table.
    now : datetime, optional
        Report time (UTC now by default).
    """
    settings = settings or Settings()
    ident = read_identification(Path(model), identify_dir)
    design = read_design_dir(Path(design_dir))
    cdir = Path(compare_dir)
    rows = read_metrics(cdir / metrics_csv.FILE_NAME)
    trajs = read_trajectories(cdir / trajectories_csv.FILE_NAME)
    wing = is_paper_wing(ident.model)
    edges = scenario_edges(settings, trajs, ident.model)
    comp = Comparison(cdir, rows, trajs, edges, read_study(cdir / torque_study_csv.FILE_NAME))
    claims = compute_claims({(r.scenario, r.controller): r for r in rows}, trajs, edges, criteria)
    sensors = sensors_section(ident.noise, settings, cdir)
    best = sensor_peak_claim(sensors.records, criteria) if sensors is not None else None
    claims = claims if best is None else (*claims, best)
    when = (now or dt.datetime.now(dt.UTC)).strftime("%Y-%m-%d %H:%M UTC")
    return Report(
        title="Crosswind stabilisation: identified model, design review and comparison",
        generated_utc=when,
        version=__version__,
        settings_digest=design.settings_digest or settings.digest(),
        tau_max_Nm=design.tau_max_Nm or settings.wing.tau_max_Nm,
        ident=ident,
        design=design,
        compare=comp,
        claims=claims,
        verdict=_verdict(design, comp, claims, wing),
        paper_wing=wing,
        sensors=sensors,
    )


def file_digest(path: Path) -> str:
    """Short SHA-256 (16 hex digits) of a file, for the front page."""
    return sha256_file(path)[:16]

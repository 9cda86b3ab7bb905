"""``report.md``: the report as GitHub-flavoured Markdown (relative figure links, real tables).

The tables are built once here as :class:`~cwstab.compare.table.TextTable` (headers and rows of
strings) and used by both the Markdown and the PDF renderer, so the two show the same numbers; the
metrics table is the one of :mod:`cwstab.compare.table` (also in ``compare.md`` and the CLI).
"""

from __future__ import annotations

from cwstab import torque_study
from cwstab.compare import table
from cwstab.compare.table import TextTable as TextTable
from cwstab.compare.table import fmt
from cwstab.controllers.registry import role_name
from cwstab.report.assemble import Report
from cwstab.report.figures import FigureRef
from cwstab.report.sensors_section import section_lines
from cwstab.report.target_section import NOT_MEASURED, section_markdown, target_section

SECTIONS = ("Summary", "Identification", "Design review", "Comparison", "Paper claims")
"""Section titles, in order (the PDF uses the same)."""
FIT_NOTE = (
    "Fit per log (NRMSE fit %) and residual tests: portmanteau N·Σρ² of the residual autocorrelation "
    "(whiteness) and of its cross-correlation with the input (independence) vs the 99 % χ² quantile."
)
MAX_LOOP_EIGS = 8
"""Closed-loop eigenvalues listed (largest modulus first)."""


def fmt_complex(z: complex) -> str:
    """``a ± bj`` with 4 decimals."""
    if abs(z.imag) < 5e-5:
        return f"{z.real:.4f}"
    return f"{z.real:.4f} {'+' if z.imag > 0 else '−'} {abs(z.imag):.4f}j"


def front_table(r: Report) -> TextTable:
    """What, from which inputs, when, with which version and settings."""
    fitted = [p for p, _h, role in r.ident.sources if role != "validation"]
    held_out = [p for p, _h, role in r.ident.sources if role == "validation"]
    logs = ", ".join(fitted) or "—"
    if held_out:
        logs += "; validated on " + ", ".join(held_out)
    d = r.design
    what = ["estimation-based MPC"]
    if d.observer_method:
        what.append(f"observer by {d.observer_method}")
    if d.Np is not None:
        what.append(f"Np = {d.Np}")
    if d.Ts is not None:
        what.append(f"Ts = {d.Ts:g} s")
    what.append(f"τmax = {r.tau_max_Nm:g} N·m")
    rows = [
        ("Model", f"J, K, B{', Td' if r.ident.model.Td is not None else ''} identified from: {logs}"),
        ("Designed", ", ".join(what) + f"; {len(d.files)} files in the design directory"),
        ("Model file", str(r.ident.path)),
        ("Design", str(r.design.path)),
        ("Comparison", str(r.compare.path)),
        ("Generated", r.generated_utc),
        ("cwstab version", r.version),
        ("Settings hash", r.settings_digest),
    ]
    if r.design.design_hash:
        rows.append(("Design hash", r.design.design_hash))
    return TextTable(("item", "value"), tuple(rows), (1.0, 4.0))


def param_table(r: Report) -> TextTable:
    """Identified parameters with standard error and 95 % interval."""
    rows = tuple(
        (
            p.name,
            fmt(p.value, 6),
            fmt(p.stderr, 3),
            "—" if p.low is None or p.high is None else f"[{fmt(p.low, 6)}, {fmt(p.high, 6)}]",
            p.unit,
        )
        for p in r.ident.params
    )
    return TextTable(("parameter", "value", "std. error", "95 % interval", "unit"), rows, (1.0, 1.4, 1.2, 2.4, 1.3))


def _passed(v: bool | None, stat: tuple[float, float] | None) -> str:
    if v is None:
        return "n/a"
    word = "pass" if v else "FAIL"
    return word if stat is None else f"{word} ({stat[0]:.3g} vs {stat[1]:.3g})"


def sources_table(r: Report) -> TextTable:
    """The logs the model was fitted to, with their SHA-256."""
    rows = tuple((p, role or "—", h) for p, h, role in r.ident.sources)
    return TextTable(("log", "role", "sha256"), rows, (2.0, 1.0, 4.4))


def fit_table(r: Report) -> TextTable:
    """Fit % and residual tests per log."""
    rows = tuple(
        (
            f.name,
            f.role or "—",
            f"{f.fit_pct:.1f} % ({f.quantity})",
            "—" if f.samples is None else str(f.samples),
            "—" if f.Ts is None else f"{1.0 / f.Ts:.0f} Hz" if f.Ts else "—",
            _passed(f.whiteness_passed, f.whiteness_stat),
            _passed(f.independence_passed, f.independence_stat),
        )
        for f in r.ident.fits
    )
    heads = ("log", "role", "fit", "samples", "rate", "whiteness (99 %)", "input independence (99 %)")
    return TextTable(heads, rows, (2.2, 1.2, 1.4, 1.0, 0.9, 1.4, 1.8))


def eig_table(r: Report) -> TextTable:
    """Observer error eigenvalues and the largest closed-loop eigenvalues."""
    d = r.design
    rows = [("observer (A_a − L C_a)", fmt_complex(z), f"{abs(z):.4f}") for z in d.observer_eigenvalues]
    ordered = sorted(d.loop_eigenvalues, key=abs, reverse=True)
    nz = min(d.loop_zero_eigenvalues, len(ordered))
    loop = ordered[: len(ordered) - nz][:MAX_LOOP_EIGS]
    rows += [("closed loop", fmt_complex(z), f"{abs(z):.4f}") for z in loop]
    if nz:  # the delay chain's Jordan block: exactly 0, computed as a ring of rounding noise
        rows.append((f"closed loop (× {nz}, the delay chain)", "0", "0"))
    return TextTable(("", "eigenvalue", "|λ|"), tuple(rows), (2.0, 2.0, 1.0))


def loop_eig_caption(r: Report) -> str:
    """The line above :func:`eig_table`: how many closed-loop eigenvalues it shows, and the ones at 0."""
    d = r.design
    n, nz = len(d.loop_eigenvalues), min(d.loop_zero_eigenvalues, len(d.loop_eigenvalues))
    shown = min(n - nz, MAX_LOOP_EIGS)
    zeros = f"; {nz} at exactly 0 (the delay chain, cancelled by the prediction)" if nz else ""
    return f"Eigenvalues (closed loop: the {shown} largest non-zero of {n}{zeros}):"


def margin_table(r: Report) -> TextTable:
    """Stability verdict, margins, conditioning, robustness grid."""
    d = r.design
    rows = []
    if d.spectral_radius is not None:
        verdict = "stable" if d.stable else "UNSTABLE"
        rows.append(("nominal closed loop", f"{verdict} (spectral radius {d.spectral_radius:.4f})"))
    rows += list(d.margins)
    if d.cond_H is not None:
        rows.append(("cond(H)", f"{d.cond_H:.3g}"))
    if d.grid is not None and d.grid_stable_frac is not None:
        rows.append(
            (
                "robustness grid",
                (
                    f"{100 * d.grid_stable_frac:.0f} % of {d.grid.radius.size} points stable; "
                    f"worst spectral radius {float(d.grid.radius.max()):.4f}"
                ),
            )
        )
    return TextTable(("check", "result"), tuple(rows), (1.5, 4.0))


def files_table(r: Report) -> TextTable:
    """The design directory's files with their size and SHA-256."""
    rows = tuple((f.name, str(f.size), f.sha256) for f in r.design.files)
    return TextTable(("file", "bytes", "sha256"), rows, (1.6, 0.7, 4.4))


def metrics_table(r: Report) -> TextTable:
    """The metrics of every (scenario, controller), in the paper's order (:mod:`cwstab.compare.table`)."""
    return table.metrics_table(r.compare.rows)


def study_note(r: Report) -> str:
    """What the torque-limit study ran, for the plant at hand (:func:`cwstab.torque_study.study_note`)."""
    return torque_study.study_note(r.compare.study[0].scenario, r.tau_max_Nm)


FOOTPRINT_NOTE = (
    "MCU footprint (cross-compiled, -Os; flash = text + data, static RAM = data + bss, the whole controller state "
    "with DAQP's workspace included; heap 0 B when the image links no allocator): "
)
NO_FOOTPRINT = (
    "MCU footprint: not measured in this run (no arm-none-eabi-gcc on this machine; `make firmware` "
    "installs it, and `make report` then measures it)."
)


def study_table(r: Report) -> TextTable:
    """The torque-limit study (empty when the comparison did not run it)."""
    rows = []
    by_key = {(s.r_torque, s.controller): s for s in r.compare.study}
    for s in r.compare.study:
        gain = ""
        u = by_key.get((s.r_torque, role_name("clipped")))
        if s.controller == role_name("proposed") and u is not None and u.iae_m_s > 0:
            gain = f"{100 * (u.iae_m_s - s.iae_m_s) / u.iae_m_s:+.1f} %"
        rows.append(
            (
                s.scenario,
                f"{s.r_torque:g}",
                s.controller,
                fmt(s.settling_time_s, 3),
                fmt(s.iae_m_s, 4),
                f"{100 * s.saturated_frac:.1f} %",
                gain,
            )
        )
    heads = ("scenario", "r_torque", "controller", "settling (s)", "IAE (m·s)", "saturated", "IAE gain")
    return TextTable(heads, tuple(rows), (1.6, 1.0, 2.3, 1.2, 1.2, 1.1, 1.1))


def claims_table(r: Report) -> TextTable:
    """The paper-claims table."""
    rows = tuple((c.claim, c.where, c.scenario, c.measured, c.criterion, c.status) for c in r.claims)
    heads = ("paper claim", "where", "scenario", "measured by cwstab", "criterion", "verdict")
    return TextTable(heads, rows, (2.3, 1.1, 1.9, 3.1, 2.6, 0.9))


def md_table(t: TextTable) -> list[str]:
    """Markdown lines of a table and a blank line."""
    return [*table.md_table(t), ""]


def _figs(figs: tuple[FigureRef, ...], section: str) -> list[str]:
    out = []
    for i, f in enumerate((f for f in figs if f.section == section), start=1):
        out += [f"![{f.caption}]({f.file})", "", f"*Figure {section[0].upper()}{i}: {f.caption}*", ""]
    return out


def render_markdown(r: Report, figs: tuple[FigureRef, ...]) -> str:
    """The text of ``report.md``; figure links are relative to the report's directory."""
    out = [f"# {r.title}", ""]
    out += [f"## {SECTIONS[0]}", "", *md_table(front_table(r))]
    out += ["**Verdict.**", "", *(f"- {v}" for v in r.verdict), ""]
    out += [f"## {SECTIONS[1]}", "", *md_table(param_table(r))]
    if r.ident.fits:
        out += [FIT_NOTE, ""]
        out += md_table(fit_table(r))
    if r.ident.sources:
        out += ["Source logs:", "", *md_table(sources_table(r))]
    if r.ident.identifiability:
        out += ["Identifiability:", "", *(f"- **{k}**: {v}" for k, v in r.ident.identifiability), ""]
    ident_figs = _figs(figs, "identification")
    out += ident_figs or ["*No identify report directory was given (`--identify`): no measured-vs-model plots.*", ""]
    out += [f"## {SECTIONS[2]}", ""]
    d = r.design
    if d.observer_method:
        out += [f"Observer: `{d.observer_method}`.", ""]
    if d.observer_eigenvalues or d.loop_eigenvalues:
        out += [loop_eig_caption(r), ""]
        out += md_table(eig_table(r))
    else:
        out += ["*design.json holds no review (eigenvalues, margins).*", ""]
    mt = margin_table(r)
    if mt.rows:
        out += md_table(mt)
    out += [f"- warning: {w}" for w in d.warnings] + ([""] if d.warnings else [])
    out += _figs(figs, "design")
    out += ["Exported files:", "", *md_table(files_table(r))]
    if d.footprint:
        out += [FOOTPRINT_NOTE + "; ".join(f"{k}: {v}" for k, v in d.footprint) + ".", ""]
    else:
        out += [NO_FOOTPRINT, ""]
    if d.embedded is not None:
        out += section_markdown(target_section(d.embedded), level=3)
    else:
        out += [NOT_MEASURED, ""]
    out += [f"## {SECTIONS[3]}", "", *md_table(metrics_table(r))]
    if r.compare.study:
        out += [study_note(r), "", *md_table(study_table(r))]
    out += _figs(figs, "comparison")
    if r.shows_claims:
        out += [f"## {SECTIONS[4]}", ""]
        out += ["Each claim of the paper next to what this run measured; the verdict is computed from the data.", ""]
        out += md_table(claims_table(r))
    if r.sensors is not None:
        out += section_lines(r.sensors, _figs(figs, "sensors"))
    return "\n".join(out)

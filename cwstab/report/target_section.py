"""The "On the target" section: footprint, bounded solve, processor in the loop, from ``embedded.json``.

One builder (:func:`target_section`) for the three places that show it: design.md (the design step),
report.md and report.pdf; so all three state the same figures. Everything comes from the file
(:mod:`cwstab.artifacts.embedded_json`); nothing is recomputed here.
"""

from __future__ import annotations

from dataclasses import dataclass

from cwstab.artifacts.embedded_json import Embedded
from cwstab.compare.table import TextTable, md_table

TITLE = "On the target (Cortex-M4F, float32, -Os)"
NOT_MEASURED = (
    "On the target: not measured in this run (no arm-none-eabi-gcc on this machine; `make pil-tools` installs "
    "it and qemu-system-arm with apt-get, and `make report` then runs `cwstab design --target cortex-m4`, which "
    "measures the footprint, the DAQP iteration bound and the processor-in-the-loop run)."
)
"""What the report says when the design directory holds no embedded.json."""


@dataclass(frozen=True)
class TargetSection:
    """Paragraphs and tables in reading order."""

    title: str
    blocks: tuple[str | TextTable, ...]


def _g(v: float | None) -> str:
    return "—" if v is None else f"{v:g}"


def footprint_table(e: Embedded) -> TextTable:
    """Flash, static RAM, PIL stack and heap per build."""
    rows = []
    for s in e.sizes:
        stack = e.stack(s.name)
        linked = "ALLOCATOR: " + ", ".join(s.allocator)
        heap = "0 B (no allocator linked)" if s.heap == 0 and not s.allocator else linked
        st = "not measured" if stack is None else f"{stack} B"
        rows.append((s.name, f"{s.flash} B", f"{s.ram} B", st, heap, f"{s.state} B"))
    heads = ("build", "flash (text + data)", "static RAM (data + bss)", "peak stack (PIL)", "heap", "cwstab_state_t")
    return TextTable(heads, tuple(rows), (1.8, 1.3, 1.5, 1.2, 1.8, 1.2))


def iterations_table(e: Embedded) -> TextTable:
    """Cold-start DAQP iterations per source of states."""
    rows = tuple(
        (
            s.name,
            str(s.n_states),
            str(s.worst) if s.n_states else "—",
            _g(s.p99),
            _g(s.median),
            str(s.failed),
            s.note,
        )
        for s in e.sources
    )
    heads = ("states from", "states", "worst", "p99", "median", "failed", "what")
    return TextTable(heads, rows, (1.0, 0.8, 0.6, 0.6, 0.7, 0.6, 4.0))


def pil_table(e: Embedded) -> TextTable:
    """One row per PIL run: equivalence, instructions, µs estimate, iterations, rejections."""
    rows = tuple(
        (
            r.variant,
            r.scenario,
            f"{r.err_per_tau_max:.2e}",
            f"{r.insn_median} / {r.insn_max}",
            f"{r.us_max:.0f}",
            str(r.iterations_max),
            str(r.rejected),
            str(r.fallbacks),
        )
        for r in e.pil
    )
    heads = (
        "build",
        "scenario",
        "max |τ_target − τ_Python| / τmax",
        "instructions per step median / worst",
        "est. µs worst",
        "DAQP iterations max",
        "rejected",
        "QP fallbacks",
    )
    return TextTable(heads, rows, (1.6, 1.4, 1.5, 1.5, 0.8, 1.0, 0.8, 0.8))


def target_section(e: Embedded) -> TargetSection:
    """The section of one design's target figures."""
    blocks: list[str | TextTable] = [
        (
            f"Design {e.design_hash[:16] or '?'} ({e.model}), cross-compiled with {e.compiler} ({e.precision}; "
            f"{e.flags}; own start-up, --gc-sections). Flash = text + data, static RAM = data + bss: the whole "
            "controller state, DAQP's workspace included, is in `cwstab_state_t` (static); heap 0 B means "
            "arm-none-eabi-nm finds no malloc/free/_sbrk in the image; the stack is the peak the PIL run measured."
        ),
        footprint_table(e),
        (
            f"DAQP iterations from a cold start (empty working set) over {e.n_states} sampled states: worst "
            f"{e.worst_iterations}; exported cap {e.iteration_cap} "
            + (
                f"(≥ {e.cap_margin:g} × the worst)"
                if e.cap_ok
                else f"(does NOT cover the worst with the margin of {e.cap_margin:g})"
            )
            + ". A solve that reaches the cap is a counted fallback to the saturated explicit law."
        ),
        iterations_table(e),
    ]
    if e.pil:
        blocks += [
            (
                f"Processor in the loop ({e.pil_target}; cwstab's Python plant, the target's UART as the link): "
                f"the target's command against the Python controller's on the same float32 readings, and the "
                f"instructions each `cwstab_step` executed (QEMU instruction counting); µs estimated at "
                f"{e.clock_hz / 1e6:g} MHz and CPI {e.cpi:g} (QEMU does not model pipeline timing)."
            ),
            pil_table(e),
        ]
        if e.fit is not None:
            f = e.fit
            blocks.append(
                f"Constrained step ≈ {f['base']:.0f} + {f['per_iteration']:.0f} × iterations instructions (least "
                f"squares over the PIL steps); at the sampled worst {e.worst_iterations} iterations ≈ "
                f"{f['at_worst']:.0f} instructions (≈ {f['at_worst_us']:.0f} µs), at the cap ≈ {f['at_cap']:.0f} "
                f"(≈ {f['at_cap_us']:.0f} µs): extrapolations of the fit, not executions."
            )
    else:
        blocks.append(f"Processor in the loop: not measured in this run ({e.pil_not_measured or 'no PIL run'}).")
    return TargetSection(TITLE, tuple(blocks))


def section_markdown(sec: TargetSection, level: int = 2) -> list[str]:
    """Markdown lines of ``sec`` with a heading of ``level`` (#s)."""
    out = ["#" * level + " " + sec.title, ""]
    for b in sec.blocks:
        out += [*md_table(b), ""] if isinstance(b, TextTable) else [b, ""]
    return out

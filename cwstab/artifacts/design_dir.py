"""What a report shows of a design, read from the output directory of ``cwstab design``.

``design.json`` carries the review of :func:`cwstab.design.review.review_design` (its
``to_dict()``: observer and loop eigenvalues, spectral radius, gain and delay margins, the
J/K/B/Td robustness grid, warnings); the report finds that table wherever the file nests it
(it is the mapping that holds ``loop_eigenvalues``), so the report does not depend on the rest of
the file's layout (the strict reader of the whole file is :mod:`cwstab.artifacts.design_json`).
Every other file in the directory is listed with its size and SHA-256 (the exported C files that
go onto the MCU); the firmware build's ``footprint.json`` is read by :mod:`cwstab.artifacts.footprint_json`,
the target figures of ``cwstab design --target`` (``embedded.json``) by :mod:`cwstab.artifacts.embedded_json`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cwstab.artifacts.embedded_json import EMBEDDED_FILE, Embedded, read_embedded
from cwstab.artifacts.footprint_json import FOOTPRINT_FILE, read_footprint
from cwstab.design.review import RobustnessGrid
from cwstab.errors import ReportError
from cwstab.fileio import read_json, sha256_file


@dataclass(frozen=True)
class ExportedFile:
    """One file of the design directory."""

    name: str
    size: int
    """Bytes."""
    sha256: str


@dataclass(frozen=True, eq=False)
class DesignSummary:
    """What the report shows of a design directory (the review as stored, the files, the footprint)."""

    path: Path
    observer_method: str | None
    observer_eigenvalues: tuple[complex, ...]
    loop_eigenvalues: tuple[complex, ...]
    spectral_radius: float | None
    stable: bool | None
    margins: tuple[tuple[str, str], ...]
    """(label, formatted value) pairs."""
    cond_H: float | None
    grid: RobustnessGrid | None
    warnings: tuple[str, ...]
    files: tuple[ExportedFile, ...]
    footprint: tuple[tuple[str, str], ...]
    """MCU flash / RAM figures when design.json records them."""
    settings_digest: str | None
    design_hash: str | None
    tau_max_Nm: float | None
    Np: int | None = None
    """Prediction horizon, samples."""
    Ts: float | None = None
    """Sample time, s."""
    embedded: Embedded | None = None
    """The target figures (footprint, iteration bound, PIL) when ``cwstab design --target`` measured them."""
    observer_disturbance: str | None = None
    loop_zero_eigenvalues: int = 0
    """How many of ``loop_eigenvalues`` (the smallest) are exactly 0: the delay chain (0 in an older file)."""
    """Wind-torque model of the observer (``"constant"``, ``"ramp"``); None in a file that predates the choice."""

    @property
    def grid_stable_frac(self) -> float | None:
        """Fraction of robustness-grid points with a stable loop."""
        if self.grid is None or self.grid.radius.size == 0:
            return None
        return float(np.count_nonzero(self.grid.radius < 1.0) / self.grid.radius.size)


def _walk(obj: Any) -> Iterator[dict[str, Any]]:
    if isinstance(obj, dict):
        yield obj
        for v in obj.values():
            yield from _walk(v)
    elif isinstance(obj, list):
        for v in obj:
            if isinstance(v, dict | list):
                yield from _walk(v)


def _find_key(doc: Any, *names: str) -> Any:
    for d in _walk(doc):
        for n in names:
            if n in d and not isinstance(d[n], dict | list):
                return d[n]
    return None


def _complex_list(v: Any, where: str) -> tuple[complex, ...]:
    if v is None:
        return ()
    try:
        return tuple(complex(z[0], z[1]) if isinstance(z, list) else complex(z) for z in v)
    except (TypeError, ValueError, IndexError):
        raise ReportError(f"{where}: expected a list of [re, im] pairs") from None


def _grid(g: Any, where: str) -> RobustnessGrid | None:
    if not isinstance(g, dict) or "spectral_radius" not in g:
        return None
    try:
        radius = np.asarray(g["spectral_radius"], dtype=float)
        grid = RobustnessGrid(
            tuple(float(x) for x in g["J_factors"]),
            tuple(float(x) for x in g["K_factors"]),
            tuple(float(x) for x in g["B_factors"]),
            tuple(float(x) for x in g.get("Td_offsets_samples", g.get("Td_offsets")) or ()),
            radius,
        )
    except (KeyError, TypeError, ValueError):
        raise ReportError(f"{where}: grid: expected J/K/B factors, Td offsets and a spectral_radius array") from None
    shape = (len(grid.J_factors), len(grid.K_factors), len(grid.B_factors), len(grid.Td_offsets))
    if radius.shape != shape:
        raise ReportError(f"{where}: grid.spectral_radius: expected shape {shape}, got {radius.shape}")
    return grid


def _fmt_margin(v: Any, unit: str, inf_text: str) -> str:
    if v is None or (isinstance(v, float) and math.isinf(v)):
        return inf_text
    return f"{float(v):.3g}{unit}"


def _margins(rv: dict[str, Any]) -> tuple[tuple[str, str], ...]:
    out = []
    if "gain_margin_up" in rv:
        g = rv["gain_margin_up"]
        db = "" if g is None else f" ({20 * math.log10(float(g)):.1f} dB)"
        out.append(("gain margin (up)", _fmt_margin(g, "×", "none found (> 100×)") + db))
    if "gain_margin_down" in rv:
        g = rv["gain_margin_down"]
        txt = "none found (stable down to ×0.01)" if not g else f"{float(g):.3g}× ({20 * math.log10(float(g)):.1f} dB)"
        out.append(("gain margin (down)", txt))
    if "delay_margin_s" in rv:
        samples = rv.get("delay_margin_samples")
        extra = f" ({samples} whole samples)" if samples is not None else ""
        out.append(("delay margin", _fmt_margin(rv["delay_margin_s"], " s", "none found") + extra))
    return tuple(out)


def _zero_count(v: object, where: str) -> int:
    if v is None:
        return 0
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ReportError(f"{where}: expected a whole number >= 0, got {v!r}")
    return v


def read_design_dir(design_dir: Path) -> DesignSummary:
    """Read ``design.json`` and list the exported files of a ``cwstab design`` output directory."""
    path = Path(design_dir) / "design.json"
    doc = read_json(path, "design", ReportError)
    rv = next((d for d in _walk(doc) if "loop_eigenvalues" in d), {})
    where = str(path)
    rho = rv.get("spectral_radius")
    files = tuple(
        ExportedFile(p.name, p.stat().st_size, sha256_file(p))
        for p in sorted(Path(design_dir).iterdir())
        if p.is_file() and not p.name.startswith(".")
    )
    foot = read_footprint(Path(design_dir) / FOOTPRINT_FILE)
    tau = _find_key(doc, "tau_max_Nm", "tau_max")
    np_ = _find_key(doc, "Np")
    digest = _find_key(doc, "settings_digest")
    dhash = _find_key(doc, "content_hash", "design_hash", "hash", "sha256")
    return DesignSummary(
        path=path,
        observer_method=rv.get("observer_method"),
        observer_eigenvalues=_complex_list(rv.get("observer_eigenvalues"), f"{where}: observer_eigenvalues"),
        loop_eigenvalues=_complex_list(rv.get("loop_eigenvalues"), f"{where}: loop_eigenvalues"),
        loop_zero_eigenvalues=_zero_count(rv.get("loop_zero_eigenvalues"), f"{where}: loop_zero_eigenvalues"),
        spectral_radius=None if rho is None else float(rho),
        stable=rv.get("stable", None if rho is None else bool(float(rho) < 1.0)),
        margins=_margins(rv),
        cond_H=None if rv.get("cond_H") is None else float(rv["cond_H"]),
        grid=_grid(rv.get("grid"), where),
        warnings=tuple(str(w) for w in rv.get("warnings", ())),
        files=files,
        footprint=tuple(foot),
        settings_digest=None if digest is None else str(digest),
        design_hash=None if dhash is None else str(dhash),
        tau_max_Nm=_float_or_none(tau),
        Np=None if _float_or_none(np_) is None else int(np_),
        Ts=_float_or_none(_find_key(doc, "Ts")),
        embedded=read_embedded(Path(design_dir) / EMBEDDED_FILE),
        observer_disturbance=None if rv.get("observer_disturbance") is None else str(rv["observer_disturbance"]),
    )


def _float_or_none(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None

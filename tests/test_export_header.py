"""cwstab_gains.h: exact round trip of every number, reproducible bytes, a real C99 compile."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cwstab.artifacts.design_json import content_hash, design_to_json, dumps_design, read_design_json
from cwstab.config import ObserverSettings, Settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.design.review import review_design
from cwstab.errors import ExportError
from cwstab.export.c_header import format_real, render_gains_header
from cwstab.model import RollModel

CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wdouble-promotion", "-Wfloat-conversion"]

# header array name -> (design.json section, key, column slice of the stored matrix or None)
ARRAYS: dict[str, tuple[str, str]] = {
    "cwstab_A_a": ("augmented", "A_a"),
    "cwstab_B0_a": ("augmented", "B0_a"),
    "cwstab_B1_a": ("augmented", "B1_a"),
    "cwstab_L": ("observer", "L"),
    "cwstab_Hn": ("qp", "Hn"),
    "cwstab_Gn": ("qp", "Gn"),
    "cwstab_wind_alpha": ("controller", "wind_alpha"),
    "cwstab_tau_max": ("controller", "tau_max"),
    "cwstab_theta_max": ("qp", "theta_max"),
    "cwstab_rho": ("qp", "rho"),
}


def _phi_z(doc: dict[str, Any]) -> np.ndarray:
    """``[Φx | Φb | γ [| γ_r]]`` from design.json: the free response per unit of z = (θ̂, θ̂', buffer, τf[, ṙ̂])."""
    n = doc["mpc"]["Np"]
    px = np.asarray(doc["mpc"]["Phi_x"]["value"], dtype=float).reshape(n, 2)
    pb = np.asarray(doc["mpc"]["Phi_b"]["value"], dtype=float).reshape(n, -1)
    g = np.asarray(doc["mpc"]["gamma"]["value"], dtype=float).reshape(n, 1)
    cols = [px, pb, g]
    if doc["observer"].get("disturbance") == "ramp":  # the ramp wind model's rate column
        cols.append(np.asarray(doc["mpc"]["gamma_rate"]["value"], dtype=float).reshape(n, 1))
    return np.hstack(cols)


def _qp(doc: dict[str, Any], key: str) -> np.ndarray:
    return np.asarray(doc["qp"][key]["value"], dtype=float)


LOW_PARTS: dict[str, Callable[[EstimationMPCDesign], np.ndarray]] = {
    "cwstab_A_a": lambda d: d.aug.A,
    "cwstab_B0_a": lambda d: d.aug.B0,
    "cwstab_B1_a": lambda d: d.aug.B1,
    "cwstab_L": lambda d: d.observer.L,
}
"""Gains whose float32 rounding error the float header carries as ``<name>_lo`` (the double-float observer)."""
DERIVED: dict[str, Callable[[dict[str, Any]], np.ndarray]] = {
    "cwstab_u_map": lambda doc: np.asarray(doc["mpc"]["k_first"]["value"], dtype=float) @ _phi_z(doc),
    "cwstab_fn_map": lambda doc: _qp(doc, "f_map") @ _phi_z(doc),
    "cwstab_Fc_map": lambda doc: _phi_z(doc)[: _qp(doc, "Gn").shape[0]],
}
"""Header arrays that are products of design.json arrays (the maps of z the controller uses)."""
GATE_REALS = {
    "cwstab_gate_theta_bound": "theta_bound",
    "cwstab_gate_innov": "gate",
    "cwstab_gate_ramp_step": "ramp_step",
}
"""Header scalars of the sensor gate -> GateParams attribute."""
DECL = re.compile(r"static const cwstab_real_t (\w+)((?:\[\d+\])*) = (\{.*?\}|[^;{]+);", re.S)
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?f?")


RAMP = ObserverSettings(disturbance="ramp", poles=(0.7, 0.75, 0.8, 0.85), rate_tau_s=3.0)


def _design(model: RollModel, observer: ObserverSettings | None = None) -> tuple[EstimationMPCDesign, dict[str, Any]]:
    s = Settings() if observer is None else dataclasses.replace(Settings(), observer=observer)
    design = design_estimation_mpc(model, s)
    doc = json.loads(dumps_design(design_to_json(design, review_design(design, s), s, "test")))
    return design, doc


@pytest.fixture(scope="module", params=["constant", "ramp"])
def nominal(request: pytest.FixtureRequest) -> tuple[EstimationMPCDesign, dict[str, Any]]:
    return _design(RollModel(), RAMP if request.param == "ramp" else None)


def parse_header(text: str) -> dict[str, tuple[tuple[int, ...], list[str]]]:
    """Every ``static const cwstab_real_t`` declaration: name -> (dimensions, literal texts)."""
    out = {}
    for name, dims, body in DECL.findall(text):
        shape = tuple(int(d) for d in re.findall(r"\d+", dims))
        out[name] = (shape, NUMBER.findall(body))
    return out


def _expected(doc: dict[str, Any], section: str, key: str) -> np.ndarray:
    return np.asarray(doc[section][key]["value"], dtype=float)


@pytest.mark.parametrize("double", [False, True])
def test_header_parses_back_to_design_json(nominal: tuple[EstimationMPCDesign, dict[str, Any]], double: bool) -> None:
    design, doc = nominal
    text = render_gains_header(design, doc["content_hash"], double=double)
    decls = parse_header(text)
    low = set() if double else {f"{name}_lo" for name in LOW_PARTS}
    assert set(decls) == set(ARRAYS) | set(GATE_REALS) | set(DERIVED) | {"cwstab_v_scale"} | low
    for name in low:  # the float header's observer gains as float32 + float32: to ~2^-48 relative
        want = np.ravel(LOW_PARTS[name.removesuffix("_lo")](design))
        # as the C compiler reads them: each literal to the nearest float32
        hi = np.array([float(v.removesuffix("f")) for v in decls[name.removesuffix("_lo")][1]], dtype=np.float32)
        lo = np.array([float(v.removesuffix("f")) for v in decls[name][1]], dtype=np.float32)
        assert decls[name][0] == decls[name.removesuffix("_lo")][0], name
        np.testing.assert_allclose(hi.astype(float) + lo, want, rtol=2.0**-46, atol=0, err_msg=name)
        assert np.all(np.abs(lo) <= np.abs(want) * 2.0**-24), name
    for name, fn in DERIVED.items():
        want_d = fn(doc)
        shape, literals = decls[name]
        assert shape == want_d.shape, name
        got_d = np.array([float(v.removesuffix("f")) for v in literals])
        if double:
            np.testing.assert_array_equal(got_d, want_d.ravel(), err_msg=name)
        else:
            np.testing.assert_array_equal(got_d.astype(np.float32), want_d.ravel().astype(np.float32), err_msg=name)
    got_s = np.array([float(v.removesuffix("f")) for v in decls["cwstab_v_scale"][1]])
    np.testing.assert_allclose(got_s, design.qp.scale, rtol=0 if double else 1e-7)
    # the sensor gate's numbers come from the design (design.json does not carry them yet)
    for name, value in GATE_REALS.items():
        (lit,) = decls[name][1]
        got = float(lit.removesuffix("f"))
        want = float(getattr(design.gate, value))
        assert got == want if double else np.float32(got) == np.float32(want), name
    for name, (section, key) in ARRAYS.items():
        shape, literals = decls[name]
        want = _expected(doc, section, key)
        assert shape == want.shape, name
        assert all(v.endswith("f") != double for v in literals), name
        got = np.array([float(v.removesuffix("f")) for v in literals])
        if double:
            np.testing.assert_array_equal(got, want.ravel(), err_msg=name)
        else:
            np.testing.assert_array_equal(got.astype(np.float32), want.ravel().astype(np.float32), err_msg=name)
    defines = dict(re.findall(r"#define (CWSTAB_\w+) (\S+)", text))
    assert int(defines["CWSTAB_NP"]) == doc["mpc"]["Np"]
    assert int(defines["CWSTAB_NB"]) == doc["discrete"]["n_buffer"]
    assert int(defines["CWSTAB_KD"]) == doc["discrete"]["kd"]
    na = 4 if doc["observer"]["disturbance"] == "ramp" else 3
    assert int(defines["CWSTAB_NX_AUG"]) == na == design.aug.n
    assert int(defines["CWSTAB_NZ"]) == doc["discrete"]["n_buffer"] + na
    assert defines["CWSTAB_DESIGN_HASH"] == f'"{doc["content_hash"]}"'
    assert int(defines["CWSTAB_GATE_REACQUIRE"]) == design.gate.reacquire
    assert int(defines["CWSTAB_GATE_STALE"]) == design.gate.stale
    assert int(defines["CWSTAB_GATE_FAIL_SAMPLES"]) == design.gate.fail_samples
    assert int(defines["CWSTAB_QP_ITER_CAP"]) == design.qp.iter_cap
    assert doc["content_hash"] in text
    assert ("typedef double cwstab_real_t;" in text) == double


def test_header_is_byte_for_byte_reproducible() -> None:
    a, doc_a = _design(RollModel(Td=0.95))
    b, doc_b = _design(RollModel(Td=0.95))
    assert doc_a["content_hash"] == doc_b["content_hash"]
    for double in (False, True):
        assert render_gains_header(a, doc_a["content_hash"], double=double) == render_gains_header(
            b, doc_b["content_hash"], double=double
        )


def _compile_and_run(tmp: Path, header: str, double: bool, names: list[str], extra: list[str] | None = None) -> str:
    """Compile a C program that prints every array of the header, run it, return its output."""
    gcc = shutil.which("gcc")
    assert gcc is not None, "gcc is needed for the header tests"
    (tmp / "cwstab_gains.h").write_text(header, encoding="utf-8")
    fmt = "%.17g" if double else "%.9g"
    lines = [
        "#include <stdio.h>",
        '#include "cwstab_gains.h"',
        "static void dump(const char *n, const cwstab_real_t *p, unsigned len) {",
        '  unsigned i; printf("%s", n);',
        f'  for (i = 0; i < len; ++i) printf(" {fmt}", (double)p[i]);',
        '  printf("\\n");',
        "}",
        "int main(void) {",
    ]
    for n in names:
        lines.append(f'  dump("{n}", (const cwstab_real_t *)&{n}, (unsigned)(sizeof {n} / sizeof(cwstab_real_t)));')
    lines += ['  printf("NB_ALLOC %d NP %d\\n", CWSTAB_NB_ALLOC, CWSTAB_NP);', "  return 0;", "}"]
    (tmp / "dump.c").write_text("\n".join(lines) + "\n", encoding="utf-8")
    exe = tmp / "dump"
    proc = subprocess.run(
        [gcc, *CFLAGS, *(extra or []), "dump.c", "-o", str(exe)], cwd=tmp, capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    return subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout


@pytest.mark.parametrize(
    ("Td", "double", "ramp"), [(1.0, False, False), (0.95, True, False), (0.0, False, False), (0.95, False, True)]
)
def test_header_compiles_and_c_reads_the_same_numbers(tmp_path: Path, Td: float, double: bool, ramp: bool) -> None:
    design, doc = _design(RollModel(Td=Td), RAMP if ramp else None)
    out = _compile_and_run(
        tmp_path, render_gains_header(design, doc["content_hash"], double=double), double, [*ARRAYS, *DERIVED]
    )
    rows = dict(line.split(" ", 1) for line in out.strip().splitlines() if line.startswith("cwstab_"))
    expected = {name: _expected(doc, section, key).ravel() for name, (section, key) in ARRAYS.items()}
    expected |= {name: fn(doc).ravel() for name, fn in DERIVED.items()}
    for name, want in expected.items():
        got = np.array([float(v) for v in rows[name].split()])
        if double:
            np.testing.assert_array_equal(got, want, err_msg=name)
        else:
            np.testing.assert_array_equal(got.astype(np.float32), want.astype(np.float32), err_msg=name)
    assert f"NB_ALLOC {max(doc['discrete']['n_buffer'], 1)} NP {doc['mpc']['Np']}" in out


def test_float_header_refuses_a_double_build(
    tmp_path: Path, nominal: tuple[EstimationMPCDesign, dict[str, Any]]
) -> None:
    design, doc = nominal
    (tmp_path / "cwstab_gains.h").write_text(render_gains_header(design, doc["content_hash"]), encoding="utf-8")
    (tmp_path / "t.c").write_text('#include "cwstab_gains.h"\nint main(void) { return 0; }\n', encoding="utf-8")
    proc = subprocess.run(
        ["gcc", *CFLAGS, "-DCWSTAB_DOUBLE", "-c", "t.c", "-o", "t.o"], cwd=tmp_path, capture_output=True, text=True
    )
    assert proc.returncode != 0
    assert "regenerate with --double" in proc.stderr


@given(st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_format_real_round_trips(value: float) -> None:
    d = format_real(value, double=True)
    assert float(d) == value
    assert re.fullmatch(r"-?\d+(\.\d*)?(e[-+]\d+)?", d)
    if abs(value) < 3.4e38:
        f = format_real(value, double=False)
        assert f.endswith("f")
        assert np.float32(float(f[:-1])) == np.float32(value)
        assert "." in f or "e" in f


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 1e39])
def test_format_real_refuses_what_c_cannot_hold(bad: float) -> None:
    with pytest.raises(ExportError):
        format_real(bad, double=False)


def test_design_json_hash_and_tamper_check(tmp_path: Path, nominal: tuple[EstimationMPCDesign, dict[str, Any]]) -> None:
    _, doc = nominal
    assert doc["content_hash"] == content_hash(doc)
    p = tmp_path / "design.json"
    p.write_text(dumps_design(doc), encoding="utf-8")
    assert read_design_json(p)["content_hash"] == doc["content_hash"]
    doc["mpc"]["k_first"]["value"][0] *= 1.0 + 1e-12
    p.write_text(dumps_design(doc), encoding="utf-8")
    with pytest.raises(ExportError, match="content_hash"):
        read_design_json(p)

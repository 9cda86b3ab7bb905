"""Property: a re-hashed design.json or model.toml with any field mutated loads in range or fails cleanly.

A field of a real design.json (the nominal wing's) or model.toml is drawn — every leaf, matrix entries
included — and set to an extreme (±1e308, NaN, ±inf, a negative, 0, a string, a bool, null, a list), deleted
or nested deeply; the content hash is recomputed (anyone can). Loading either raises cwstab's one-line
:class:`~cwstab.errors.CwstabError` or gives a design inside the ranges: finite gains, a positive
τmax shared by the controller, the QP and the gate, a sensor gate in (0, 10] rad, a delay split of at
least 0 whole samples, a stable observer and a wind filter in [0, 1]. Issue 19's fuzz profile
(``make fuzz`` runs it at the long budget).
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from fuzz_support import EXTREME, assert_one_line, budget, record, toml_literal
from hypothesis import given
from hypothesis import strategies as st

from cwstab.artifacts.design_json import content_hash, design_to_json, load_design
from cwstab.artifacts.model_toml import SIGMA_MAX, read_model_file
from cwstab.config import Settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.review import review_design
from cwstab.errors import CwstabError
from cwstab.model import RollModel

_DOC: dict[str, Any] = {}


def _design_doc() -> dict[str, Any]:
    if not _DOC:
        s = Settings()
        d = design_estimation_mpc(RollModel.nominal(), s)
        _DOC.update(design_to_json(d, review_design(d, s), s, "nominal wing"))
    return _DOC


def _leaves(node: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path to a value (dict keys, list indices), containers included; the review's grid left out."""
    out = [path] if path else []
    if isinstance(node, dict):
        for k, v in node.items():
            if path == ("review",) and k == "grid":
                continue
            out += _leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node[:3]):  # a few entries of each row / matrix
            out += _leaves(v, (*path, i))
    return out


def _deep(depth: int) -> Any:
    v: Any = 1.0
    for _ in range(depth):
        v = [v]
    return v


replacement = st.one_of(
    st.sampled_from([*EXTREME, math.nan, math.inf, -math.inf, -1.0, -3, 0, 7.0, 1e6, 10**30]),
    st.floats(),
    st.integers(min_value=-(2**63), max_value=2**63),
    st.sampled_from(["", "0.5", "nan", "abc", True, False, None, [], {}, [1.0, 2.0], {"value": 1.0}]),
    st.integers(min_value=20, max_value=60).map(_deep),
)
mutation = st.tuples(st.sampled_from(["set", "set", "set", "scale", "delete"]), replacement, st.floats(-1e3, 1e3))


def _apply(doc: dict[str, Any], path: tuple[Any, ...], op: str, value: Any, factor: float) -> None:
    node: Any = doc
    for k in path[:-1]:
        node = node[k]
    key = path[-1]
    if op == "delete":
        if isinstance(node, dict):
            del node[key]
        else:
            node.pop(key)
    elif op == "scale" and isinstance(node[key], int | float) and not isinstance(node[key], bool):
        node[key] = node[key] * factor
    else:
        node[key] = copy.deepcopy(value)  # sampled_from shares its lists and dicts between examples


def _in_range(loaded: Any) -> None:
    """The invariants of a flyable design, checked independently of the loader."""
    d = loaded.design
    for a in (d.observer.L, d.mpc.k_first, d.mpc.K_full, d.qp.Hn, d.qp.Gn, d.dm.A, d.aug.A):
        assert np.all(np.isfinite(a))
    assert d.tau_max > 0
    assert d.tau_max == d.qp.tau_max == d.gate.tau_max
    assert 0 < d.gate.theta_bound <= 10
    assert d.gate.gate >= 0
    assert d.gate.fail_samples >= 1
    assert d.gate.reacquire >= 1
    assert d.gate.stale >= 0
    assert 0 < d.gate.ramp_step <= d.tau_max
    assert 0.0 <= d.wind_alpha <= 1.0
    assert d.dm.kd >= 0
    assert 0.0 <= d.dm.frac < d.dm.Ts
    assert d.mpc.Np == loaded.settings.mpc.Np
    eig = np.linalg.eigvals(d.aug.A - np.outer(d.observer.L, d.aug.C[0]))
    assert np.max(np.abs(eig)) < 1.0
    assert np.all(np.linalg.eigvalsh(0.5 * (d.qp.Hn + d.qp.Hn.T)) > 0)


@budget(40, 3000)
@given(data=st.data())
def test_a_mutated_resealed_design_json_loads_in_range_or_fails_cleanly(data: st.DataObject) -> None:
    base = _design_doc()
    doc = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(1, 3))):
        paths = [p for p in _leaves(doc) if p != ("content_hash",)]
        path = data.draw(st.sampled_from(paths))
        op, value, factor = data.draw(mutation)
        _apply(doc, path, op, value, factor)
    try:
        with contextlib.suppress(CwstabError):  # NaN/inf cannot be canonicalised: written as is
            doc["content_hash"] = content_hash(doc)
        text = json.dumps(doc, allow_nan=True)
        with tempfile.TemporaryDirectory() as tmp:
            path_ = Path(tmp) / "design.json"
            path_.write_text(text, encoding="utf-8")
            try:
                loaded = load_design(path_)
            except CwstabError as exc:
                assert_one_line(exc)
                assert str(exc).startswith(str(path_))  # noqa: PT017 - the message names the file
                record("design_json")
                return
        _in_range(loaded)
        record("design_json")
    except BaseException as exc:
        record("design_json", exc)
        raise


MODEL_TOML = {
    "model": {"J": 6374.5, "K": 25489.0, "B": 3000.0, "Td": 1.0},
    "stderr": {"J": 50.0, "K": 300.0, "B": 40.0, "Td": 0.01},
    "covariance": {
        "names": ["J", "K", "B", "Td"],
        "matrix": [
            [2500.0, 10.0, 0.0, 0.0],
            [10.0, 90000.0, 0.0, 0.0],
            [0.0, 0.0, 1600.0, 0.0],
            [0.0, 0.0, 0.0, 1e-4],
        ],
    },
    "identifiability": {"J": "identified", "K": "identified", "B": "identified", "Td": "identified"},
}


def _no_null(v: Any) -> Any:
    if v is None:
        return "null"
    if isinstance(v, list):
        return [_no_null(x) for x in v]
    if isinstance(v, dict):
        return {k: _no_null(x) for k, x in v.items()}
    return v


def _toml_text(doc: dict[str, Any]) -> str:
    doc = _no_null(doc)
    lines: list[str] = []
    for table, body in doc.items():
        if not isinstance(body, dict):
            lines.append(f"{table} = {toml_literal(body)}")
            continue
        lines.append(f"[{table}]")
        lines += [f"{k} = {toml_literal(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


@budget(40, 4000)
@given(data=st.data())
def test_a_mutated_model_toml_loads_in_range_or_fails_cleanly(data: st.DataObject) -> None:
    doc = copy.deepcopy(MODEL_TOML)
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(_leaves(doc)))
        op, value, factor = data.draw(mutation)
        _apply(doc, path, op, value, factor)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            path_ = Path(tmp) / "m.toml"
            path_.write_text(_toml_text(doc), encoding="utf-8")
            try:
                mf = read_model_file(path_)
            except CwstabError as exc:
                assert_one_line(exc)
                record("model_toml")
                return
        m = mf.model
        assert 0 < m.J <= 1e9
        assert 0 <= m.K <= 1e10
        assert 0 <= m.B <= 1e10
        assert m.Td is None or 0 <= m.Td <= 60
        assert np.all(np.isfinite(mf.cov))
        for i, name in enumerate(mf.cov_names):
            assert math.sqrt(max(mf.cov[i, i], 0.0)) <= SIGMA_MAX[name]
        record("model_toml")
    except BaseException as exc:
        record("model_toml", exc)
        raise

"""Inputs verified, not trusted (issue 19, item 2): a re-hashed design.json with nonsense, a header of
another design under ``compare --c``, and inputs nested or sized beyond the readers' limits.

Every case: the library raises a one-line :class:`~cwstab.errors.CwstabError` naming the file and the
field, and the CLI exits 2 with one ``cwstab: error:`` line and writes nothing.
"""

from __future__ import annotations

import copy
import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from cli_helpers import run_cli

from cwstab.artifacts.design_json import content_hash, design_to_json, load_design, write_design_json
from cwstab.config import Settings, load_settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.review import review_design
from cwstab.errors import ExportError, ModelError
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.fileio import MAX_INPUT_DEPTH, read_json, read_toml
from cwstab.model import RollModel
from cwstab.verify.ctypes_controller import check_exported_c

CFG = """
[mpc]
qp_backend = "daqp"

[scenarios.tiny]
kind = "weight_steps"
duration_s = 4.0
times_s = [1.0]
weights_lb = [30.0]
"""


def write_design_dir(out: Path, settings: Settings) -> dict[str, Any]:
    """What ``cwstab design --out`` writes for the nominal wing (design.json, header, C sources); the doc."""
    design = design_estimation_mpc(RollModel.nominal(), settings)
    doc = design_to_json(design, review_design(design, settings), settings, "nominal wing")
    out.mkdir(parents=True)
    write_design_json(out / "design.json", doc)
    (out / HEADER_NAME).write_text(render_gains_header(design, doc["content_hash"]), encoding="utf-8")
    write_controller_sources(out, double=False)
    return doc


@pytest.fixture(scope="module")
def designs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, Any]]:
    """Two design directories of different settings (A: the config, B: q_theta doubled) and A's doc."""
    root = tmp_path_factory.mktemp("designs")
    (root / "a.toml").write_text(CFG, encoding="utf-8")
    (root / "b.toml").write_text(CFG.replace('qp_backend = "daqp"', 'qp_backend = "daqp"\nq_theta = 2e4'), "utf-8")
    doc = write_design_dir(root / "A", load_settings(root / "a.toml"))
    write_design_dir(root / "B", load_settings(root / "b.toml"))
    return root / "A", root / "B", doc


def _set(path: tuple[Any, ...], value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(doc: dict[str, Any]) -> None:
        node = doc
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value

    return edit


def _resealed(doc: dict[str, Any], edit: Callable[[dict[str, Any]], None], out: Path) -> Path:
    """``doc`` edited and its content hash recomputed (what anyone can do), written as ``out/design.json``."""
    d = copy.deepcopy(doc)
    edit(d)
    d["content_hash"] = content_hash(d)
    out.mkdir(parents=True, exist_ok=True)
    (out / "design.json").write_text(json.dumps(d), encoding="utf-8")
    return out / "design.json"


NONSENSE = {
    "theta_bound_negative": (_set(("gate", "theta_bound", "value"), -1.0), "gate.theta_bound"),
    "k_first_1e300": (_set(("mpc", "k_first", "value", 0), 1e300), "mpc.k_first"),
    "L_1e6": (_set(("observer", "L", "value", 0), 1e6), "observer.L"),
    "kd_negative": (_set(("discrete", "kd"), -3), "discrete.kd"),
    "wind_alpha_7": (_set(("controller", "wind_alpha", "value"), 7.0), "controller.wind_alpha"),
    "wind_alpha_string": (_set(("controller", "wind_alpha", "value"), "0.5"), "controller.wind_alpha"),
    "tau_max_mismatch": (_set(("controller", "tau_max", "value"), 1e6), "tau_max"),
    "ramp_step_zero": (_set(("gate", "ramp_step", "value"), 0.0), "gate.ramp_step"),
    "fail_samples_zero": (_set(("gate", "fail_samples", "value"), 0), "gate.fail_samples"),
    "Np_huge": (_set(("mpc", "Np"), 10**9), "mpc.Np"),
    "plant_A_edited": (_set(("discrete", "A", "value", 0, 0), 0.5), "discrete.A"),
    "H_edited": (_set(("qp", "Hn", "value", 0, 0), -1.0), "qp.Hn"),
    "eigenvalues_deleted": (lambda d: d["observer"].pop("error_eigenvalues"), "error_eigenvalues"),
    "gate_string": (_set(("gate", "stale", "value"), "5"), "gate.stale"),
}


@pytest.mark.parametrize("case", sorted(NONSENSE))
def test_a_resealed_design_with_nonsense_is_refused_naming_the_field(
    designs: tuple[Path, Path, dict[str, Any]], tmp_path: Path, case: str
) -> None:
    edit, field = NONSENSE[case]
    path = _resealed(designs[2], edit, tmp_path / "D")
    with pytest.raises(ExportError) as exc:
        load_design(path)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(str(path)), msg
    assert field in msg, msg


def test_compare_refuses_a_resealed_zero_torque_design(
    designs: tuple[Path, Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """gate.theta_bound = -1 rejected every reading and flew zero torque with exit 0 before."""
    path = _resealed(designs[2], NONSENSE["theta_bound_negative"][0], tmp_path / "D")
    out = tmp_path / "out"
    code, _, err = run_cli(["compare", "--design", str(path.parent), "--scenario", "tiny", "--out", str(out)], capsys)
    assert code == 2
    assert err.count("\n") == 1
    assert err.startswith("cwstab: error: ")
    assert "gate.theta_bound" in err
    assert not out.exists()


def test_the_written_design_and_a_hand_scaled_gain_still_load(designs: tuple[Path, Path, dict[str, Any]]) -> None:
    """The checks refuse nonsense, not a design: the file as written, and k_first scaled by 0.9 (still stable)."""
    a, _, doc = designs
    assert load_design(a / "design.json").content_hash == doc["content_hash"]
    scaled = [0.9 * v for v in doc["mpc"]["k_first"]["value"]]
    path = _resealed(doc, _set(("mpc", "k_first", "value"), scaled), a.parent / "scaled")
    assert list(load_design(path).design.mpc.k_first) == scaled


def test_a_100000_deep_nesting_is_one_line_not_recursion_error(tmp_path: Path) -> None:
    path = tmp_path / "design.json"
    path.write_text('{"format": "cwstab-design", "x": ' + "[" * 100_000 + "]" * 100_000 + "}", encoding="utf-8")
    with pytest.raises(ExportError, match="nested too deep") as exc:
        load_design(path)
    assert str(exc.value).startswith(str(path))
    toml = tmp_path / "m.toml"
    toml.write_text("[model]\nJ = 1.0\nK = 1.0\nB = 1.0\nx = " + "[" * 100_000 + "]" * 100_000 + "\n", "utf-8")
    with pytest.raises(ModelError, match="nested too deep"):
        read_toml(toml, "model file", ModelError)


def test_readers_bound_depth_and_integer_size(tmp_path: Path) -> None:
    ok, deep, big = tmp_path / "ok.json", tmp_path / "deep.json", tmp_path / "big.json"
    ok.write_text("[" * MAX_INPUT_DEPTH + "]" * MAX_INPUT_DEPTH, encoding="utf-8")
    deep.write_text("[" * (MAX_INPUT_DEPTH + 1) + "]" * (MAX_INPUT_DEPTH + 1), encoding="utf-8")
    big.write_text("1" * 5000, encoding="utf-8")
    read_json(ok, "x", ModelError)
    with pytest.raises(ModelError, match=f"nested {MAX_INPUT_DEPTH + 1} deep"):
        read_json(deep, "x", ModelError)
    with pytest.raises(ModelError, match="not valid JSON"):
        read_json(big, "x", ModelError)
    t = tmp_path / "big.toml"
    t.write_text("a = " + "1" * 5000 + "\n", encoding="utf-8")
    with pytest.raises(ModelError, match="not a valid TOML"):
        read_toml(t, "x", ModelError)


def test_compare_c_refuses_the_header_of_another_design(
    designs: tuple[Path, Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A cwstab_gains.h copied from design B into A: ran B's gains (IAE 0.341 against 0.324) before."""
    a, b, _ = designs
    mixed = tmp_path / "mixed"
    shutil.copytree(a, mixed)
    shutil.copy2(b / HEADER_NAME, mixed / HEADER_NAME)
    out = tmp_path / "out"
    argv = ["compare", "--design", str(mixed), "--c", "--controller", "mpc_unconstrained", "--scenario", "tiny"]
    code, _, err = run_cli([*argv, "--out", str(out)], capsys)
    assert code == 2
    assert err.count("\n") == 1
    assert err.startswith("cwstab: error: ")
    assert "CWSTAB_DESIGN_HASH" in err
    assert not out.exists()


def test_exported_c_check_refuses_an_edited_header_or_source(
    designs: tuple[Path, Path, dict[str, Any]], tmp_path: Path
) -> None:
    a, _, doc = designs
    loaded = load_design(a / "design.json")
    check_exported_c(a, loaded.design, loaded.content_hash)  # the export itself passes
    d = tmp_path / "d"
    shutil.copytree(a, d)
    header = (d / HEADER_NAME).read_text(encoding="utf-8")
    # a gain edited, the hash line kept
    start = header.index("cwstab_u_map[")
    digit = next(i for i in range(header.index("{", start), len(header)) if header[i] in "123456789")
    edited = header[:digit] + ("2" if header[digit] != "2" else "3") + header[digit + 1 :]
    (d / HEADER_NAME).write_text(edited, encoding="utf-8")
    with pytest.raises(ExportError, match="edited after export"):
        check_exported_c(d, loaded.design, loaded.content_hash)
    (d / HEADER_NAME).write_text(header, encoding="utf-8")
    src = d / "cwstab_controller.c"
    src.write_text(src.read_text(encoding="utf-8") + "\n/* patched */\n", encoding="utf-8")
    with pytest.raises(ExportError, match=r"cwstab_controller\.c: SHA-256"):
        check_exported_c(d, loaded.design, loaded.content_hash)
    assert doc["content_hash"] == loaded.content_hash

"""design.md, report.md and report.pdf state the design's target figures (issue 13, item 5).

A real measurement: ``cwstab design --target cortex-m4`` on an identified-style model (with
[stderr], so a sweep ensemble exists) cross-compiles both builds, samples the DAQP iteration bound
(scenarios, ensemble, box) and runs the PIL suite in QEMU; then ``cwstab report`` renders the
"On the target" section from the design directory's embedded.json. Without embedded.json the
report says the target was not measured and how to get it; a malformed one is a one-line error.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from pypdf import PdfReader
from test_report import MODEL_TOML, write_compare_dir  # the report tests' synthetic comparison

from cwstab.artifacts.embedded_json import EMBEDDED_FILE, Embedded, read_embedded
from cwstab.artifacts.footprint_json import FOOTPRINT_FILE
from cwstab.cli import main
from cwstab.export.firmware import APT_PACKAGES
from cwstab.report.target_section import NOT_MEASURED
from cwstab.steps.design import design_step
from cwstab.verify.pil import QEMU

pytestmark = [pytest.mark.slow, pytest.mark.c, pytest.mark.pil]  # cross-compiles, 1e5 QPs, QEMU (≈ 20 s)

CONFIG = """\
[sweep]
samples = 12
scenarios = ["step_30lb"]
"""


@pytest.fixture(scope="module")
def measured(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    missing = [t for t in (QEMU, "arm-none-eabi-gcc") if shutil.which(t) is None]
    if missing:
        pytest.fail(f"{', '.join(missing)} not found: `apt-get install qemu-system-arm {' '.join(APT_PACKAGES)}`")
    root = tmp_path_factory.mktemp("target")
    (root / "model.toml").write_text(MODEL_TOML)
    (root / "config.toml").write_text(CONFIG)
    design_step(root / "model.toml", root / "config.toml", None, root / "design", target="cortex-m4")
    write_compare_dir(root / "compare")
    return {
        "model": root / "model.toml",
        "config": root / "config.toml",
        "design": root / "design",
        "compare": root / "compare",
    }


def _report(inputs: dict[str, Path], design: Path, out: Path) -> int:
    argv = ["report", "--model", str(inputs["model"]), "--design", str(design), "--compare", str(inputs["compare"])]
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--config", str(inputs["config"]), "--out", str(out)])
    return int(exc.value.code or 0)


def _emb(measured: dict[str, Path]) -> Embedded:
    e = read_embedded(measured["design"] / EMBEDDED_FILE)
    assert e is not None
    return e


def test_the_measurement_meets_the_issue(measured: dict[str, Path]) -> None:
    e = _emb(measured)
    sizes = {s.name: s for s in e.sizes}
    fp = json.loads((measured["design"] / FOOTPRINT_FILE).read_text())
    assert {v["name"]: v["flash_bytes"] for v in fp["variants"]} == {k: s.flash for k, s in sizes.items()}
    assert sizes["mpc_constrained"].flash <= 16384
    assert sizes["mpc_unconstrained"].flash <= 4096
    for s in e.sizes:
        assert s.heap == 0
        assert s.allocator == ()
    assert e.n_states >= 100_000
    by = {s.name: s for s in e.sources}
    assert by["ensemble"].n_states > 0  # the [stderr] of the model defines an ensemble
    assert "12 plants" in by["ensemble"].note
    assert e.worst_iterations == max(s.worst for s in e.sources)
    assert e.cap_ok
    assert e.iteration_cap >= 2 * e.worst_iterations
    assert {(r.variant, r.scenario) for r in e.pil} == {
        (v, sc)
        for v in ("mpc_unconstrained", "mpc_constrained")
        for sc in ("step_15lb", "step_30lb", "step_15lb_faults")
    }
    assert max(r.err_per_tau_max for r in e.pil) <= 1e-3
    assert e.fit is not None


def test_design_md_and_the_report_state_the_same_figures(measured: dict[str, Path], tmp_path: Path) -> None:
    e = _emb(measured)
    con = next(s for s in e.sizes if s.name == "mpc_constrained")
    stack = e.stack("mpc_constrained")
    row = f"| mpc_constrained | {con.flash} B | {con.ram} B | {stack} B | 0 B (no allocator linked) |"
    pil = next(r for r in e.pil if r.variant == "mpc_constrained" and r.scenario == "step_30lb")
    pil_row = f"| mpc_constrained | step_30lb | {pil.err_per_tau_max:.2e} | {pil.insn_median} / {pil.insn_max} |"
    worst = f"over {e.n_states} sampled states: worst {e.worst_iterations}; exported cap {e.iteration_cap}"
    design_md = (measured["design"] / "design.md").read_text()
    for text in (row, pil_row, worst, "| ensemble |"):
        assert text in design_md
    assert _report(measured, measured["design"], tmp_path / "out") == 0
    md = (tmp_path / "out" / "report.md").read_text()
    assert "### On the target (Cortex-M4F, float32, -Os)" in md
    for text in (row, pil_row, worst, "| ensemble |"):
        assert text in md
    assert "heap 0 B (no allocator linked)" in md  # the footprint note
    assert "excludes the DAQP heap" not in md
    pdf = " ".join(" ".join(p.extract_text().split()) for p in PdfReader(tmp_path / "out" / "report.pdf").pages)
    assert "On the target" in pdf
    for text in (f"{con.flash} B", f"{pil.insn_median} / {pil.insn_max}", f"{pil.err_per_tau_max:.2e}"):
        assert text in pdf


def test_without_embedded_json_the_report_says_not_measured(measured: dict[str, Path], tmp_path: Path) -> None:
    design = tmp_path / "design"
    shutil.copytree(measured["design"], design, ignore=shutil.ignore_patterns("firmware", "pil", "obj"))
    (design / EMBEDDED_FILE).unlink()
    assert _report(measured, design, tmp_path / "out") == 0
    assert NOT_MEASURED in (tmp_path / "out" / "report.md").read_text()
    pdf = " ".join(" ".join(p.extract_text().split()) for p in PdfReader(tmp_path / "out" / "report.pdf").pages)
    assert "On the target: not measured in this run" in pdf


def test_a_malformed_embedded_json_is_one_error_line(
    measured: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    design = tmp_path / "design"
    shutil.copytree(measured["design"], design, ignore=shutil.ignore_patterns("firmware", "pil", "obj"))
    doc = json.loads((design / EMBEDDED_FILE).read_text())
    del doc["qp_iterations"]["sources"]
    (design / EMBEDDED_FILE).write_text(json.dumps(doc))
    assert _report(measured, design, tmp_path / "out") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("cwstab: error: ")
    assert "embedded.json: qp_iterations" in err[0]
    assert not (tmp_path / "out").exists()


def test_a_design_without_target_leaves_no_stale_target_figures(measured: dict[str, Path], tmp_path: Path) -> None:
    design = tmp_path / "design"
    shutil.copytree(measured["design"], design)
    assert (design / EMBEDDED_FILE).is_file()
    design_step(measured["model"], measured["config"], None, design)
    left = {p.name for p in design.iterdir()}
    assert not left & {EMBEDDED_FILE, FOOTPRINT_FILE, "firmware", "pil"}, left
    assert "On the target" not in (design / "design.md").read_text()


def test_a_pil_beyond_the_tolerance_fails_design_target(
    measured: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    """``make pil`` is ``cwstab design --target``: exit 1 when the target differs from Python by > 1e-3 τmax."""
    from dataclasses import replace

    from cwstab.cli.design import print_design
    from cwstab.config import Settings
    from cwstab.design.bundle import design_estimation_mpc
    from cwstab.design.review import review_design
    from cwstab.model import RollModel
    from cwstab.steps.design import DesignRun
    from cwstab.steps.target import PIL_TOLERANCE, pil_line, target_failure
    from cwstab.verify.on_target import TargetRun

    e = _emb(measured)
    worst = max(r.err_per_tau_max for r in e.pil)
    run = TargetRun(e, ("footprint",), worst)
    assert target_failure(run) is None
    assert f"{worst:.2e} tau_max (required <= 0.001)" in str(pil_line(run))
    assert pil_line(replace(run, worst_pil_error=None)) is None
    bad = replace(run, worst_pil_error=2 * PIL_TOLERANCE)
    assert "2.00e-03 tau_max (> 0.001)" in str(target_failure(bad))
    s = Settings()
    design = design_estimation_mpc(RollModel.nominal(), s)
    ok = DesignRun(design, review_design(design, s), "0" * 64, (), "footprint", target_failure(run))
    print_design(ok, measured["design"])
    with pytest.raises(SystemExit) as exc:
        print_design(replace(ok, target_failure=target_failure(bad)), measured["design"])
    assert exc.value.code == 1
    assert "cwstab: error: on the target: the PIL differs from Python by 2.00e-03" in capsys.readouterr().err

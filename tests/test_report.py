"""`cwstab report`: the assembled Markdown + PDF, figures, atomicity and bad input.

The comparison outputs here are small synthetic files written by the test (so the test is fast
and controls every number); the design directory is a real design review of the nominal wing.
"""

from __future__ import annotations

import csv
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from pypdf import PdfReader

from cwstab.artifacts.metrics_csv import HEADER as METRICS_HEADER
from cwstab.artifacts.torque_study_csv import HEADER as STUDY_HEADER
from cwstab.artifacts.trajectories_csv import HEADER as TRAJ_HEADER
from cwstab.cli import main
from cwstab.config import Settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.review import review_design
from cwstab.model import RollModel
from cwstab.report.assemble import assemble_report
from cwstab.report.markdown import SECTIONS, metrics_table

SCEN = {"step_15lb": (60.0, [10.0], [367.0]), "square_gust_15lb": (115.0, [15.0, 40.0], [367.0, 0.0])}
SCEN["step_25lb"] = (60.0, [10.0], [612.0])
SETTLE = {"pid": 47.9, "mpc_unconstrained": 4.2, "mpc_constrained": 3.9}

MODEL_TOML = """\
[model]
J = 6379.57
K = 25503.3
B = 3019.33
Td = 1.0015

[stderr]
J = 16.9
K = 49.9
B = 17.1
Td = 0.00317

[ci95]
J = [6346.57, 6412.75]
K = [25405.6, 25601.1]
B = [2986.01, 3053.02]
Td = [0.995282, 1.00773]

[fit]
method = "output-error"

[fit.logs."weight.csv"]
role = "estimation"
quantity = "roll"
fit_pct = 81.25
samples = 4501
Ts = 0.02
whiteness_passed = true
whiteness_stat = 20.2
whiteness_threshold99 = 44.3
independence_passed = false
independence_stat = 55.4
independence_threshold99 = 45.6

[[source.logs]]
path = "data/weight.csv"
sha256 = "0123abcd"
role = "estimation"

[identifiability]
Td = "identified (motor command changes)"
"""


def _trajectory(scenario: str, controller: str, rng: np.random.Generator) -> list[list[str]]:
    dur, edges, levels = SCEN[scenario]
    t = np.arange(0.0, dur, 0.1)
    tw = np.zeros_like(t)
    tip = np.zeros_like(t)
    for e, lv in zip(edges, levels, strict=True):
        tw[t >= e] = lv
    ts = SETTLE[controller]
    for i, e in enumerate(edges):
        step = levels[i] - (levels[i - 1] if i else 0.0)
        after = t >= e
        tip[after] += 1e-4 * step * np.exp(-(t[after] - e) * 3.0 / ts) * np.cos(t[after] - e)
    est = "" if controller == "pid" else None
    rows = []
    for k in range(t.size):
        e_txt = est if est is not None else f"{tw[k] + rng.normal(0, 5.0):.6g}"
        rows.append([f"{t[k]:.3f}", scenario, controller, f"{tip[k] / 5.5:.6g}", f"{tip[k]:.6g}"])
        rows[-1] += [f"{-tw[k] * 0.9:.6g}", f"{tw[k]:.6g}", e_txt]
    return rows


def write_compare_dir(d: Path, settle: dict[str, float] | None = None) -> None:
    """Synthetic metrics.csv + trajectories.csv in the format `cwstab compare` writes."""
    settle = settle or SETTLE
    d.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1)
    with open(d / "metrics.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(METRICS_HEADER)
        for sc in SCEN:
            for c, ts in settle.items():
                iae = {"pid": 1.51, "mpc_unconstrained": 0.36, "mpc_constrained": 0.342}[c]
                w.writerow([sc, c, ts, 0.1337, iae, 0.0188, 697.25, 0.027, 0, 0.0071, 12.13, 0, 0])
    with open(d / "trajectories.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRAJ_HEADER)
        for sc in SCEN:
            for c in settle:
                w.writerows(_trajectory(sc, c, rng))


def write_report_inputs(root: Path) -> None:
    """``root``/model.toml, a design directory (design.json: the nominal design's real review) and a synthetic
    compare directory (:func:`write_compare_dir`)."""
    (root / "model.toml").write_text(MODEL_TOML)
    s = Settings()
    review = review_design(design_estimation_mpc(RollModel.nominal(), s), s)
    (root / "design").mkdir()
    doc = {"settings_digest": s.digest(), "content_hash": "feedbeef", "review": review.to_dict()}
    (root / "design" / "design.json").write_text(json.dumps(doc))
    write_compare_dir(root / "compare")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("report_inputs")
    write_report_inputs(root)
    (root / "design" / "cwstab_gains.h").write_text("#define CWSTAB_NP 30\n")
    return {"model": root / "model.toml", "design": root / "design", "compare": root / "compare"}


def _argv(inputs: dict[str, Path], out: Path) -> list[str]:
    return [
        "report",
        "--model",
        str(inputs["model"]),
        "--design",
        str(inputs["design"]),
        "--compare",
        str(inputs["compare"]),
        "--out",
        str(out),
    ]


@pytest.fixture(scope="module")
def built(inputs: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report_out")
    with pytest.raises(SystemExit) as exc:
        main([*_argv(inputs, out)])
    assert exc.value.code in (0, None)
    return out


def test_pdf_has_pages_sections_and_metric_numbers(built: Path, inputs: dict[str, Path]) -> None:
    reader = PdfReader(built / "report.pdf")
    n = len(reader.pages)
    texts = [p.extract_text() for p in reader.pages]
    assert 5 <= n <= 20
    for i, t in enumerate(texts, start=1):  # every page carries its number in the footer
        assert f"page {i} of {n}" in t
    text = "\n".join(texts)
    for title in SECTIONS:
        assert title in text
    table = metrics_table(assemble_report(inputs["model"], inputs["design"], inputs["compare"]))
    assert len(table.rows) == 9
    for row in table.rows:
        for cell in row:
            assert cell in text, cell
    assert "47.9" in text
    assert "0.342" in text
    assert "697" in text
    assert [o.title for o in reader.outline][: len(SECTIONS)] == list(SECTIONS)  # bookmarks


def test_markdown_links_exist_and_tables_are_tables(built: Path) -> None:
    md = (built / "report.md").read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    # stability map + 3 figures x 2 paper scenarios present + one figure of every other scenario of the run
    assert len(links) == 1 + 3 * 2 + (len(SCEN) - 2)
    for link in links:
        assert not Path(link).is_absolute()
        assert (built / link).is_file(), link
    for title in SECTIONS:
        assert f"## {title}" in md
    assert "| step_15lb | pid | 47.9 |" in md
    assert "FAIL (55.4 vs 45.6)" in md  # residual test shown as measured
    assert not list(built.glob(".cwstab-stage-*"))


def test_figures_have_labelled_axes(inputs: dict[str, Path]) -> None:
    from cwstab.report.assemble import assemble_report
    from cwstab.report.figures import stability_map, tip_figure, torque_figure, wind_figure

    rep = assemble_report(inputs["model"], inputs["design"], inputs["compare"])
    runs = [rep.compare.trajectories[("step_15lb", c)] for c in SETTLE]
    assert rep.design.grid is not None
    figs = [tip_figure(runs, (10.0,)), torque_figure(runs, (10.0,), 800.0), wind_figure(runs, (10.0,))]
    figs.append(stability_map(rep.design.grid))
    for fig in figs:
        for ax in fig.axes[:2]:
            assert re.search(r"\(.+\)", ax.get_ylabel()), ax.get_ylabel()
        assert any(re.search(r"\(.+\)", ax.get_xlabel()) for ax in fig.axes)
    for fig in figs[:3]:
        assert fig.axes[0].get_legend() is not None


@pytest.mark.slow
def test_bad_metrics_row_keeps_previous_report(
    built: Path, inputs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    shutil.copytree(built, out)  # the previous report: the module's, as `cwstab report` wrote it (manifest too)
    before = {p: p.read_bytes() for p in (out / "report.md", out / "report.pdf")}
    bad = tmp_path / "compare"
    write_compare_dir(bad)
    lines = (bad / "metrics.csv").read_text().splitlines()
    cells = lines[2].split(",")
    cells[METRICS_HEADER.index("iae_m_s")] = "zero"
    lines[2] = ",".join(cells)
    (bad / "metrics.csv").write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main([*_argv(inputs, out)[:5], "--compare", str(bad), "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert err.startswith("cwstab: error: ")
    assert "metrics.csv: row 3: column iae_m_s" in err
    assert {p: p.read_bytes() for p in before} == before
    assert not list(out.glob(".cwstab-stage-*"))


@pytest.mark.parametrize(
    ("what", "expect"),
    [
        ("config", "mpc.bogus: unknown setting"),
        ("other_config", "differs from the"),
        ("design", "design.json: not valid JSON"),
        ("trajectories", "trajectories.csv: missing column(s) tau_w_est_Nm"),
    ],
)
def test_bad_inputs_one_line_error(
    inputs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], what: str, expect: str
) -> None:
    args = dict(inputs)
    extra: list[str] = []
    if what == "config":
        (tmp_path / "bad.toml").write_text("[mpc]\nbogus = 1\n")
        extra = ["--config", str(tmp_path / "bad.toml")]
    elif what == "other_config":
        (tmp_path / "np20.toml").write_text("[mpc]\nNp = 20\n")
        extra = ["--config", str(tmp_path / "np20.toml")]
    elif what == "design":
        (tmp_path / "design").mkdir()
        (tmp_path / "design" / "design.json").write_text("{not json")
        args["design"] = tmp_path / "design"
    else:
        write_compare_dir(tmp_path / "cmp")
        text = (tmp_path / "cmp" / "trajectories.csv").read_text().replace(",tau_w_est_Nm", ",est", 1)
        (tmp_path / "cmp" / "trajectories.csv").write_text(text)
        args["compare"] = tmp_path / "cmp"
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main([*_argv(args, out), *extra])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert err.startswith("cwstab: error: ")
    assert expect in err
    assert not (out / "report.md").exists()
    assert not (out / "report.pdf").exists()


@pytest.mark.slow
def test_torque_study_is_reported_when_the_comparison_ran_it(inputs: dict[str, Path], tmp_path: Path) -> None:
    comp = tmp_path / "compare"
    shutil.copytree(inputs["compare"], comp)
    rows = [
        ("step_30lb", 1.0, "mpc_unconstrained", 3.8, 0.5649, 0.0, 793.0),
        ("step_30lb", 1.0, "mpc_constrained", 3.8, 0.5640, 0.002, 800.0),
        ("step_30lb", 0.03, "mpc_unconstrained", math.inf, 0.6520, 0.464, 800.0),
        ("step_30lb", 0.03, "mpc_constrained", 3.9, 0.5648, 0.361, 800.0),
    ]
    lines = [",".join(STUDY_HEADER), *(",".join(str(v) for v in r) for r in rows)]
    (comp / "torque_study.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main(_argv({**inputs, "compare": comp}, out))
    assert exc.value.code in (0, None)
    md = (out / "report.md").read_text()
    assert "Torque-limit study" in md
    assert "| step_30lb | 0.03 | mpc_constrained | 3.9 | 0.5648 | 36.1 % | +13.4 % |" in md
    assert "| step_30lb | 0.03 | mpc_unconstrained | not settled |" in md
    text = "\n".join(p.extract_text() for p in PdfReader(out / "report.pdf").pages)
    assert "+13.4 %" in text


@pytest.mark.slow
def test_mcu_footprint_is_reported_when_the_firmware_build_ran(inputs: dict[str, Path], tmp_path: Path) -> None:
    design = tmp_path / "design"
    shutil.copytree(inputs["design"], design)
    doc = {
        "target": "cortex-m4",
        "compiler": "arm-none-eabi-gcc 12.2.1",
        "precision": "float",
        "variants": [
            {"name": "mpc_unconstrained", "flash_bytes": 3656, "ram_bytes": 476},
            {"name": "mpc_constrained", "flash_bytes": 69456, "ram_bytes": 31920},
        ],
    }
    (design / "footprint.json").write_text(json.dumps(doc))
    out = tmp_path / "out"
    with_footprint = {**inputs, "design": design}
    with pytest.raises(SystemExit) as exc:
        main(_argv(with_footprint, out))
    assert exc.value.code in (0, None)
    md = (out / "report.md").read_text()
    assert "cortex-m4 mpc_constrained: flash 69456 B, static RAM 31920 B (float)" in md
    (design / "footprint.json").write_text("{}")
    with pytest.raises(SystemExit) as exc:
        main(_argv(with_footprint, tmp_path / "out2"))
    assert exc.value.code == 2


def test_delay_chain_zeros_are_one_row_not_rounding_noise(built: Path, inputs: dict[str, Path]) -> None:
    """The 10 eigenvalues of the delay chain (exactly 0) are one row, not a ring of 0.03 read as dynamics."""
    from cwstab.report.markdown import eig_table

    r = assemble_report(inputs["model"], inputs["design"], inputs["compare"])
    assert r.design.loop_zero_eigenvalues == 10
    rows = eig_table(r).rows
    assert ("closed loop (× 10, the delay chain)", "0", "0") in rows
    assert all(float(m) >= 0.5 for label, _, m in rows if label == "closed loop")  # only the real dynamics
    md = (built / "report.md").read_text()
    assert "10 at exactly 0 (the delay chain" in md
    assert "10 at exactly 0" in "\n".join(p.extract_text() for p in PdfReader(built / "report.pdf").pages)


def test_paper_claims_only_when_the_run_has_the_papers_scenarios(
    built: Path, inputs: dict[str, Path], tmp_path: Path
) -> None:
    """A run on a plant's own scenarios gets no paper-claims section and no "0 of 9" verdict (issue 22)."""
    md = (built / "report.md").read_text()
    assert f"## {SECTIONS[4]}" in md
    assert re.search(r"Paper claims met: \d+ of \d+ judged", md)
    own = dict(inputs)
    own["compare"] = tmp_path / "compare"
    own["compare"].mkdir()
    for name in ("metrics.csv", "trajectories.csv"):
        text = (inputs["compare"] / name).read_text()
        for sc in SCEN:
            text = text.replace(f"{sc},", f"rig_{sc},")
        (own["compare"] / name).write_text(text)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main([*_argv(own, out)])
    assert exc.value.code in (0, None)
    md = (out / "report.md").read_text()
    assert f"## {SECTIONS[4]}" not in md
    assert "Paper claims met" not in md
    assert "rig_" in md
    assert SECTIONS[4] not in "".join(p.extract_text() for p in PdfReader(out / "report.pdf").pages)


def test_no_paper_claims_on_another_plant_even_with_the_wings_scenarios(
    inputs: dict[str, Path], tmp_path: Path
) -> None:
    """The claims are the paper's wing's: a model that is not the wing gets none, whatever scenarios it ran
    (issue 22), and every scenario of its run gets the one-figure-per-scenario treatment."""
    other = dict(inputs)
    other["model"] = tmp_path / "model.toml"
    text = inputs["model"].read_text().replace("J = 6379.57", "J = 20000.0", 1)  # 3× the wing's inertia
    other["model"].write_text(text)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main([*_argv(other, out)])
    assert exc.value.code in (0, None)
    md = (out / "report.md").read_text()
    assert f"## {SECTIONS[4]}" not in md
    assert "Paper claims met" not in md
    for sc in SCEN:
        assert f"](figures/scenario_{sc}.png)" in md
    assert "_tip.png" not in md  # the paper's figures are the wing's too

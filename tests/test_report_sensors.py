"""The report's sensors section and the peak claim, from small fixture files written here (issue 21 item 7)."""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import pytest
from cli_helpers import run_cli
from test_report import write_report_inputs

from cwstab.artifacts.limit_csv import SENSOR_SETS_COLUMNS
from cwstab.artifacts.metrics_csv import MetricsRecord
from cwstab.compare.sensor_outputs import HEADER, SENSOR_FIGURE, SENSOR_METRICS_FILE
from cwstab.metrics import METRIC_COLUMNS
from cwstab.report.assemble import assemble_report
from cwstab.report.claims import ClaimCriteria, sensor_peak_claim
from cwstab.report.markdown import render_markdown
from cwstab.report.sensors_section import COMPARE_COMMAND, LIMIT_COMMAND

NOISE = """
[noise]
angle_sigma_rad = 0.0017
angle_ci95 = [0.0016, 0.0018]
angle_method = "residual"
rate_sigma_rad_s = 0.0005
rate_ci95 = [0.0004, 0.0006]
rate_Ts = 0.004
"""
CAUSAL = (
    ",".join(SENSOR_SETS_COLUMNS)
    + """
step_15lb,angle @ control rate,imu0.angle,34,3,200,40,3.1,12.7,0.001
step_15lb,angle + rate @ IMU rate,imu0.angle imu0.rate,34,3,200,40,1.95,30.1,0.001
"""
)
# (sensor set, controller, settle s, peak m)
RUNS = (
    ("angle", "pid", 47.9, 0.134),
    ("angle", "mpc_constrained", 3.6, 0.132),
    ("angle+gyro@100Hz", "pid", 47.0, 0.134),
    ("angle+gyro@100Hz", "mpc_constrained", 2.7, 0.100),
)


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sensors_in")
    write_report_inputs(root)  # the nominal design's real review, once
    return root


@pytest.fixture
def inputs(template: Path, tmp_path: Path) -> dict[str, Path]:
    root = tmp_path / "in"
    shutil.copytree(template, root)
    return {"model": root / "model.toml", "design": root / "design", "compare": root / "compare"}


def _sensor_metrics(path: Path, runs: tuple[tuple[str, str, float, float], ...] = RUNS) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(HEADER)
        for name, ctrl, settle, peak in runs:
            vals = dict.fromkeys(METRIC_COLUMNS, "0")
            vals.update(settling_time_s=f"{settle:g}", peak_tip_m=f"{peak:g}")
            w.writerow([name, "step_15lb", ctrl, *(vals[c] for c in METRIC_COLUMNS)])


def _report(inputs: dict[str, Path], out: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    argv = ["report", "--model", str(inputs["model"]), "--design", str(inputs["design"])]
    return run_cli([*argv, "--compare", str(inputs["compare"]), "--out", str(out)], capsys)


def test_no_section_without_its_inputs_but_the_peak_claim(inputs: dict[str, Path]) -> None:
    """The paper's default (no [noise], no sensor files): no sensors section; the 15 lb peak is judged anyway."""
    rep = assemble_report(inputs["model"], inputs["design"], inputs["compare"])
    assert rep.sensors is None
    (peak,) = [c for c in rep.claims if "peak" in c.claim]
    assert peak.scenario == "step_15lb"
    assert "13.4 cm (MPC) vs 13.4 cm (PID): 0 % lower" in peak.measured  # the fixture's equal peaks
    assert peak.status == "not met"


@pytest.mark.slow
def test_section_from_fixture_files(
    inputs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with open(inputs["model"], "a", encoding="utf-8") as fh:
        fh.write(NOISE)
    _sensor_metrics(inputs["compare"] / SENSOR_METRICS_FILE)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1))
    fig.add_subplot(1, 1, 1).plot([0, 1], [0, 1])
    fig.savefig(inputs["compare"] / SENSOR_FIGURE)
    limit = inputs["compare"].parent / "limit"
    limit.mkdir()
    (limit / "causal_sensor_sets.csv").write_text(CAUSAL, encoding="utf-8")
    out = tmp_path / "out"
    code, _, err = _report(inputs, out, capsys)
    assert code == 0, err
    md = (out / "report.md").read_text(encoding="utf-8")
    sec = md[md.index("## Sensors") :]
    assert "paper's configuration" in sec
    assert "| angle σ per sample | 0.0974° | [0.0917°, 0.103°] | 0.1° |" in sec  # 0.0017 rad, identified
    assert "| gyro σ (per sample of 0.004 s) | 0.0286 °/s |" in sec
    assert "| scenario | angle @ control rate | angle + rate @ IMU rate |" in sec
    assert "| step_15lb | 3.10 | 1.95 |" in sec
    assert "chatter cap of 34 N·m" in sec
    assert "| step_15lb | `angle+gyro@100Hz` | 2.70 | 10.0 | -25 % |" in sec
    assert "figures/sensors_compare.png" in sec
    assert (out / "figures" / "sensors_compare.png").is_file()
    # the peak claim re-judged with the set of the least constrained-MPC peak: 10.0 vs 13.4 cm, 25 % lower
    rows = [ln for ln in md.splitlines() if "significantly lower peak" in ln]
    assert len(rows) == 2
    assert "best sensor set `angle+gyro@100Hz`" in rows[1]
    assert "10.0 cm (MPC) vs 13.4 cm (PID): 25 % lower (of 2 sets)" in rows[1]
    assert rows[1].rstrip().endswith("| met |")
    assert rows[0].rstrip().endswith("| not met |")
    from pypdf import PdfReader

    text = "\n".join(p.extract_text() for p in PdfReader(out / "report.pdf").pages)
    assert "The causal limit per sensor set" in text
    assert "angle+gyro@100Hz" in text


def test_section_says_how_to_make_what_is_missing(inputs: dict[str, Path]) -> None:
    with open(inputs["model"], "a", encoding="utf-8") as fh:
        fh.write(NOISE)
    rep = assemble_report(inputs["model"], inputs["design"], inputs["compare"])
    assert rep.sensors is not None
    md = render_markdown(rep, ())
    assert "## Sensors" in md
    assert LIMIT_COMMAND in md
    assert COMPARE_COMMAND in md
    assert "best sensor set" not in md
    assert "figures/sensors_compare.png" not in md


def test_bad_sensor_metrics_one_line_error_nothing_written(
    inputs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = inputs["compare"] / SENSOR_METRICS_FILE
    bad.write_text("sensor_set,scenario,controller,settling_time_s\nangle,step_15lb,pid,3\n", encoding="utf-8")
    out = tmp_path / "out"
    code, _, err = _report(inputs, out, capsys)
    assert code == 2
    assert err.startswith("cwstab: error: "), err
    assert "sensor_metrics.csv: missing column(s) peak_tip_m" in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()
    _sensor_metrics(bad, (("angle", "mpc_constrained", 3.6, math.nan),))
    bad.write_text(bad.read_text(encoding="utf-8").replace(",nan,", ",many,"), encoding="utf-8")
    code, _, err = _report(inputs, out, capsys)
    assert code == 2
    assert "row 2: column peak_tip_m: expected a number, got 'many'" in err


def _rec(ctrl: str, peak: float) -> MetricsRecord:
    return MetricsRecord("step_15lb", ctrl, {"peak_tip_m": peak, "settling_time_s": 3.0})


def test_sensor_peak_claim_picks_the_least_peak_and_flips_at_the_criterion() -> None:
    recs = [("a", _rec("pid", 0.20)), ("a", _rec("mpc_constrained", 0.17)), ("b", _rec("mpc_constrained", 0.15))]
    claim = sensor_peak_claim(recs)
    assert claim is not None
    assert "`b`" in claim.claim  # b's peak is the least; its PID from the first set that ran one
    assert claim.met is True  # 1 − 0.15/0.20 = 25 % ≥ 20 %
    strict = sensor_peak_claim(recs, ClaimCriteria(peak_lower_min=0.3))
    assert strict is not None
    assert strict.met is False
    assert sensor_peak_claim([("a", _rec("pid", 0.2))]) is None
    no_pid = sensor_peak_claim([("a", _rec("mpc_constrained", 0.1))])
    assert no_pid is not None
    assert no_pid.status == "no data"

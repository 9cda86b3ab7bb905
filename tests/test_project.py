"""The project file (cwstab.toml) and ``make report PROJECT=...`` on the bundled simulated rig (issue 22 item 5)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
from make_helpers import REPO, copy_project, run_make

from cwstab.artifacts.metrics_csv import read_metrics
from cwstab.artifacts.project_toml import read_project
from cwstab.cli import main
from cwstab.errors import ConfigError
from cwstab.report import robustness
from cwstab.simulate.plant_scenarios import LIMIT_SET, PLANT_SET, SWEEP_SET
from cwstab.simulate.scenarios import BUILTIN_TABLES

RIG = REPO / "tests" / "data" / "rig"


@pytest.fixture
def rig(tmp_path: Path) -> Path:
    """A copy of the rig project (its logs, config and cwstab.toml)."""
    dst = tmp_path / "rig"
    shutil.copytree(RIG, dst)
    return dst


def test_the_bundled_project_reads() -> None:
    p = read_project(RIG / "cwstab.toml")
    assert p.name == "tabletop-rig"
    assert p.settings.wing.tau_max_Nm == 0.05
    assert [x.name for x in p.estimate] == ["steps.csv"]
    assert [x.name for x in p.validate] == ["validation.csv"]
    assert p.columns == {"time": "t", "roll_deg": "encoder_deg", "motor": "cmd_Nm"}
    assert p.ident.initial == "rest"
    assert p.default_out() == Path("reports/tabletop-rig")


def _edit(rig: Path, old: str, new: str) -> Path:
    f = rig / "cwstab.toml"
    text = f.read_text()
    assert old in text
    f.write_text(text.replace(old, new))
    return f


BAD = [
    (
        'estimate = ["steps.csv"]',
        'estimate = ["steps.csv", "gone.csv"]',
        r"logs\.estimate\[1\]: log gone\.csv not found",
    ),
    ("[identify]", "[identify]\nsmoothing = 3", r"identify\.smoothing: unknown key \(expected one of"),
    ("[compare]", "[compare]\nscenario = []", r"compare\.scenario: unknown key"),
    ('initial = "rest"', 'initial = "free"\noffset = "zero"', r"identify: --offset zero conflicts with --initial free"),
    ('validate = ["validation.csv"]', 'validate = ["steps.csv"]', r"logs\.validate\[0\]: log steps\.csv is also"),
    ("limit = true", 'scenarios = ["step_15pct"]', r"compare\.scenarios\[0\]: unknown scenario 'step_15pct'"),
    ("tau_max_Nm = 0.05", "tau_max_Nm = -1.0", r"project\.tau_max_Nm"),
    ('name = "tabletop-rig"', 'name = "../up"', r"project\.name: expected letters"),
]


@pytest.mark.parametrize(("old", "new", "message"), BAD, ids=[b[2].split(":")[0].replace("\\", "") for b in BAD])
def test_bad_project_is_one_line_exit_2_nothing_written(
    rig: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], old: str, new: str, message: str
) -> None:
    f = _edit(rig, old, new)
    with pytest.raises(ConfigError, match=message):
        read_project(f)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main(["run", str(f), "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"cwstab: error: {f}: "), err
    assert re.search(message, err[0])
    assert not out.exists()
    assert sorted(p.name for p in rig.iterdir()) == sorted(p.name for p in RIG.iterdir())  # nothing written there


def test_a_missing_project_file_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", str(tmp_path / "none.toml")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert str(tmp_path / "none.toml") in err[0]


@pytest.mark.slow
def test_make_report_project_on_the_rig_end_to_end(tmp_path: Path) -> None:
    """``make report PROJECT=...`` in a copy: identify → design → compare → report on the rig's own logs; the
    report has no wing-only section or claim, and every scenario run has its figure."""
    root = tmp_path / "clone"
    root.mkdir()
    copy_project(root)
    shutil.copytree(RIG, root / "rig")
    with (root / "rig" / "cwstab.toml").open("a") as f:  # + a small robustness sweep, in this process
        f.write("\n[report]\nsweep_samples = 2\n")
    with (root / "rig" / "rig_config.toml").open("a") as f:  # the flow, not the design: at the rig's default T/40
        # (docs/design.md "very quiet") the limit LPs alone took 180 s; Ts = T/10 keeps them small (the rule
        # itself: tests/test_design_defaults.py)
        f.write("\n[sweep]\nworkers = 1\ncontrollers = ['mpc_unconstrained']\n\n[mpc]\nTs = 0.05\n")
    r = run_make(root, "report", "PROJECT=rig/cwstab.toml", "PROJECT_OUT=out")
    assert r.returncode == 0, r.stderr[-3000:]
    out = root / "out"
    md = (out / "report.md").read_text()
    scenarios = list(dict.fromkeys(m.scenario for m in read_metrics(out / "compare" / "metrics.csv")))
    assert scenarios == list(PLANT_SET)  # the plant's own scenarios, none of the wing's
    rows_at = [md.index(f"| {sc} | ") for sc in PLANT_SET]
    assert rows_at == sorted(rows_at)  # the metrics table in the set's order, not alphabetical
    for sc in scenarios:
        link = f"figures/scenario_{sc}.png"
        assert f"]({link})" in md, sc
        assert (out / link).stat().st_size > 1000
    assert md.startswith("# tabletop-rig: identified model, design review and comparison (simulated tabletop")
    assert "## Paper claims" not in md
    assert "Paper claims met" not in md
    assert not [n for n in BUILTIN_TABLES if re.search(rf"\b{n}\b", md)]  # no wing scenario (cosine_gust_50pct is not)
    assert " lb" not in md
    assert "0.5 τmax torque step" in md  # the verdict speaks of the plant's step
    assert ".cwstab-tx-" not in md
    assert "| Model file | out/model.toml |" in md  # the final path (PROJECT_OUT=out), not the stage's
    made = root / "build"  # a project run writes only its own output directory (what it made, if it did not)
    assert not made.exists(), sorted(str(p.relative_to(root)) for p in made.rglob("*"))[:20]
    assert not (root / "reports").exists()
    for sub in ("model.toml", "identify", "design/design.json", "compare/limit.csv", "report.pdf"):
        assert (out / sub).exists(), sub
    # the studies on the identified rig model take the plant's scenarios too, not the wing's lb steps
    cfg = str(root / "rig" / "rig_config.toml")
    with pytest.raises(SystemExit) as exc:
        main(
            [
                "limit",
                "--model",
                str(out / "model.toml"),
                "--config",
                cfg,
                "--reaction",
                "0",
                "--out",
                str(tmp_path / "lim"),
            ]
        )
    assert exc.value.code == 0
    assert [r.split(",")[0] for r in (tmp_path / "lim" / "limit.csv").read_text().splitlines()[1:]] == list(LIMIT_SET)
    summary = (out / "sweep" / "summary.csv").read_text()  # the sweep ran the plant's sweep set
    assert all(sc in summary for sc in SWEEP_SET)
    assert "step_15lb" not in summary
    assert f"## {robustness.TITLE}" in md

"""`cwstab report` copies only figures inside its input directories (links resolved, confined)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pytest
from cli_helpers import run_cli
from test_report import write_report_inputs


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("links")
    write_report_inputs(root)
    secret = root / "elsewhere" / "private.png"
    secret.parent.mkdir()
    fig = plt.figure(figsize=(1, 1))
    fig.savefig(secret)
    plt.close(fig)
    return {"root": root, "secret": secret}


def _report(inputs: dict[str, Path], ident: Path, out: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    root = inputs["root"]
    argv = ["report", "--model", str(root / "model.toml"), "--design", str(root / "design")]
    argv += ["--compare", str(root / "compare"), "--identify", str(ident), "--out", str(out)]
    code, _, err = run_cli(argv, capsys)
    return code, err


@pytest.mark.parametrize("kind", ["dotdot", "absolute", "symlink", "symlink_no_md"])
def test_a_link_outside_the_inputs_is_refused(
    inputs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    """Issue 8: `../../elsewhere/private.png` in identify.md was copied into report.md and report.pdf."""
    ident = inputs["root"] / f"identify_{kind}" / "sub"
    ident.mkdir(parents=True)
    if kind == "dotdot":
        (ident / "identify.md").write_text("# fit\n\n![fit](../../elsewhere/private.png)\n")
    elif kind == "absolute":
        (ident / "identify.md").write_text(f"# fit\n\n![fit]({inputs['secret']})\n")
    else:
        (ident / "fit.png").symlink_to(inputs["secret"])
        if kind == "symlink":
            (ident / "identify.md").write_text("# fit\n\n![fit](fit.png)\n")
    out = tmp_path / "out"
    code, err = _report(inputs, ident, out, capsys)
    assert code == 2
    assert err.count("\n") == 1
    assert err.startswith("cwstab: error: ")
    assert "points outside" in err
    assert not out.exists()

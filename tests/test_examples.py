"""The example notebooks (examples/*.ipynb) are committed without outputs; ``make test`` runs them (nbmake).

A notebook saved after a run carries its outputs (figures as base64, numbers of one machine) and execution
counts into the repository; this test fails on any, naming the notebook and the cell. Strip them with
``jupyter nbconvert --clear-output --inplace examples/NAME.ipynb``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
NOTEBOOKS = sorted(EXAMPLES.glob("*.ipynb"))


def committed_outputs(nb: dict[str, object]) -> list[str]:
    """One line per code cell of notebook ``nb`` (parsed JSON) that has outputs or an execution count."""
    cells = nb.get("cells")
    assert isinstance(cells, list)
    bad = []
    for i, cell in enumerate(cells):
        if cell.get("cell_type") != "code":
            continue
        if cell.get("outputs"):
            bad.append(f"cell {i}: {len(cell['outputs'])} output(s)")
        if cell.get("execution_count") is not None:
            bad.append(f"cell {i}: execution count {cell['execution_count']}")
    return bad


def test_the_quickstart_is_there() -> None:
    assert EXAMPLES / "quickstart.ipynb" in NOTEBOOKS


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_has_no_outputs(path: Path) -> None:
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert nb.get("nbformat") == 4
    bad = committed_outputs(nb)
    assert not bad, f"{path.name}: outputs committed ({'; '.join(bad)}); clear them before committing"


def test_the_check_sees_outputs() -> None:
    """An executed cell (output and count) is reported; the stripped one is not."""
    nb = json.loads((EXAMPLES / "quickstart.ipynb").read_text(encoding="utf-8"))
    code = next(c for c in nb["cells"] if c["cell_type"] == "code")
    code["outputs"] = [{"output_type": "stream", "name": "stdout", "text": ["1\n"]}]
    code["execution_count"] = 1
    assert len(committed_outputs(nb)) == 2

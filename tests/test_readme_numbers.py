"""The README's recomputable figures (comparison table, identified model, test count) equal a fresh run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from readme_numbers import README, README_COUNT, ROOT, TEST_COUNT, readme_block, render, run_pipeline


@pytest.mark.slow
def test_readme_table_and_model_equal_a_fresh_run(tmp_path: Path) -> None:
    expected = render(*run_pipeline(tmp_path))
    assert readme_block(README.read_text()) == expected, "run `python tests/readme_numbers.py --update`"


def test_readme_test_count_is_the_collected_count() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:xdist", "-p", "no:cacheprovider"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    found = TEST_COUNT.search(proc.stdout)
    assert found, proc.stdout[-2000:]
    said = README_COUNT.search(README.read_text())
    assert said, "README: the make test line states no test count"
    assert int(said.group(1)) == int(found.group(1))


def test_render_refuses_a_readme_without_the_block() -> None:
    with pytest.raises(ValueError, match="no block"):
        readme_block("# a README without generated numbers\n")

"""The README's recomputable figures (comparison table, identified model, test count) equal a fresh run."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from readme_numbers import README, README_COUNT, readme_block, render, run_pipeline


@pytest.mark.slow
def test_readme_table_and_model_equal_a_fresh_run(tmp_path: Path) -> None:
    expected = render(*run_pipeline(tmp_path))
    assert readme_block(README.read_text()) == expected, "run `python tests/readme_numbers.py --update`"


def test_readme_test_count_is_the_collected_count(request: pytest.FixtureRequest) -> None:
    """The README's count is this session's: every xdist worker collects the whole suite, so the session's
    items are all the tests (when nothing was selected away: a -m or -k run counts fewer)."""
    cfg = request.config
    if cfg.getoption("markexpr") or cfg.getoption("keyword") or cfg.args != cfg.getini("testpaths"):
        pytest.skip("a selected subset (-m, -k or paths) is not the whole suite the README counts")
    said = README_COUNT.search(README.read_text())
    assert said, "README: the make test line states no test count"
    assert int(said.group(1)) == len(request.session.items)


def test_render_refuses_a_readme_without_the_block() -> None:
    with pytest.raises(ValueError, match="no block"):
        readme_block("# a README without generated numbers\n")

"""Shared pieces of the fuzz suite (tests/test_fuzz_*.py): budgets, the outcome log, value strategies.

Two profiles: the quick one runs in ``make test`` (a few examples per property); the long one
(``CWSTAB_FUZZ=long``, run by ``make fuzz`` and by ``bench/bench_fuzz.py`` in ``make bench``)
runs every property with its long budget, at least 20 000 examples in total. With
``CWSTAB_FUZZ_LOG=path`` each example appends one line to that file: ``ok TEST`` or
``foreign TEST TYPE`` (an exception that is not cwstab's own one-line error), which the bench
script counts.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from collections.abc import Callable
from typing import Any, TypeVar

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

LONG = os.environ.get("CWSTAB_FUZZ") == "long"
F = TypeVar("F", bound=Callable[..., Any])


def budget(quick: int, long: int) -> Callable[[F], F]:
    """Hypothesis settings: ``quick`` examples in make test, ``long`` under CWSTAB_FUZZ=long."""
    return settings(
        max_examples=long if LONG else quick,
        deadline=None,
        derandomize=not LONG,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture, HealthCheck.data_too_large],
        database=None,
    )


def record(test: str, foreign: BaseException | None = None) -> None:
    """Append this example's outcome to ``$CWSTAB_FUZZ_LOG`` (when set)."""
    path = os.environ.get("CWSTAB_FUZZ_LOG")
    if not path:
        return
    line = f"ok {test}\n" if foreign is None else f"foreign {test} {type(foreign).__name__}\n"
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(line)


def run_main(argv: list[str]) -> tuple[int, str, str]:
    """Run ``cwstab.cli.main(argv)`` in-process: (exit code, stdout, stderr). Foreign exceptions propagate."""
    from cwstab.cli import main

    out, err = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return code, out.getvalue(), err.getvalue()


def check_cli(test: str, argv: list[str]) -> tuple[int, str]:
    """Run the CLI; assert success (0) or exactly cwstab's one-line error (2). Returns (code, stderr)."""
    try:
        code, _out, err = run_main(argv)
    except BaseException as exc:  # a traceback: what the suite exists to find
        record(test, exc)
        raise
    one_error_line = err.count("\n") == 1 and err.startswith("cwstab: error: ") and err.endswith("\n")
    ok = (code == 0 and "Traceback" not in err) or (code == 2 and one_error_line)
    if not ok:
        exc = AssertionError(f"{argv}: exit {code}, stderr {err!r}")
        record(test, exc)
        raise exc
    record(test)
    return code, err


def assert_one_line(exc: BaseException) -> None:
    """A cwstab error message must fit the CLI's one line."""
    assert "\n" not in str(exc), repr(exc)


EXTREME = [0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e308, -1e308, 1.7976931348623157e308, 1e30, 1e-30, 1e15, 3.4e38]
"""Finite values that broke cwstab before issue 8 (and their neighbours)."""

finite = st.one_of(
    st.sampled_from(EXTREME),
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(min_value=-1e4, max_value=1e4, allow_nan=False),
)
any_float = st.one_of(finite, st.sampled_from([math.nan, math.inf, -math.inf]))
toml_scalar = st.one_of(
    any_float,
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.booleans(),
    st.sampled_from(["", "abc", "nan", "CLARABEL", "daqp", "place", "kalman", "motors"]),
)
toml_value = st.one_of(toml_scalar, st.lists(toml_scalar, max_size=4))


def toml_literal(v: Any) -> str:
    """``v`` as a TOML value (floats keep their bits: inf/nan/exponent forms)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_literal(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_literal(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)  # pragma: no cover

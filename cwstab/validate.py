"""The one validation helper: every user-supplied number or matrix goes through here.

Each check names the parameter and says what was expected, and raises the cwstab error
class the caller chooses (``ConfigError`` by default), so that the CLI can print it as one line.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cwstab.errors import ConfigError, CwstabError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def check_scalar(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    integer: bool = False,
    error: type[CwstabError] = ConfigError,
) -> float:
    """Return ``value`` as a finite float, checked against optional bounds.

    Parameters
    ----------
    name : str
        Parameter name used in the error message (e.g. ``"J"`` or ``"mpc.Np"``).
    value : object
        The value to check; bools are rejected.
    low, high : float, optional
        Bounds; inclusive unless ``low_open`` / ``high_open``.
    integer : bool
        Require an integral value.
    error : type of CwstabError
        Error class to raise.
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise error(f"{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise error(f"{name}: expected a finite number, got {value!r}")
    if integer and v != int(v):
        raise error(f"{name}: expected an integer, got {value!r}")
    rng = ""
    if low is not None and high is not None:
        rng = f" (accepted range {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'})"
    if low is not None and (v < low or (low_open and v == low)):
        op = ">" if low_open else ">="
        raise error(f"{name}: expected {op} {low:g}, got {v:g}{rng}")
    if high is not None and (v > high or (high_open and v == high)):
        op = "<" if high_open else "<="
        raise error(f"{name}: expected {op} {high:g}, got {v:g}{rng}")
    return v


def check_int(
    name: str,
    value: Any,
    *,
    low: int | None = None,
    high: int | None = None,
    error: type[CwstabError] = ConfigError,
) -> int:
    """Return ``value`` as an int within ``[low, high]`` (see :func:`check_scalar`)."""
    return int(check_scalar(name, value, low=low, high=high, integer=True, error=error))


def check_choice(name: str, value: Any, choices: Sequence[str], *, error: type[CwstabError] = ConfigError) -> str:
    """Return ``value`` if it is one of ``choices``, else raise naming the allowed values."""
    if not isinstance(value, str) or value not in choices:
        raise error(f"{name}: expected one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def check_array(
    name: str,
    value: Any,
    shape: tuple[int | None, ...],
    *,
    error: type[CwstabError] = ConfigError,
) -> FloatArray:
    """Return ``value`` as a finite float array of the given shape (``None`` = any length)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise error(f"{name}: expected a numeric array of shape {_fmt_shape(shape)}, got {value!r}") from None
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)):
        raise error(f"{name}: expected shape {_fmt_shape(shape)}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name}: expected finite values, got {value!r}")
    return arr


def check_psd(name: str, value: Any, n: int, *, error: type[CwstabError] = ConfigError) -> FloatArray:
    """Return a symmetric positive semidefinite ``n x n`` matrix (a vector means its diagonal)."""
    arr = np.array(value, dtype=float) if not isinstance(value, np.ndarray) else value.astype(float)
    if arr.ndim == 1:
        arr = np.diag(check_array(name, arr, (n,), error=error))
    arr = check_array(name, arr, (n, n), error=error)
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=0.0):
        raise error(f"{name}: expected a symmetric matrix")
    eig = np.linalg.eigvalsh(arr)
    if eig.min() < -1e-12 * max(1.0, float(np.abs(eig).max())):
        raise error(f"{name}: expected a positive semidefinite matrix, smallest eigenvalue {eig.min():.3g}")
    return arr


def _fmt_shape(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("n" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"

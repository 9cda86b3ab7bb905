"""Atomic file output: nothing half-written is ever left behind.

Single files are written to a temporary sibling and renamed; a set of outputs is staged and
committed by :func:`staged_dir` (:mod:`cwstab.staging`: only the files cwstab owns are replaced);
output paths are checked by :func:`check_output_path` (:mod:`cwstab.outpath`) (docs/safety.md).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from cwstab.errors import CwstabError, ExportError
from cwstab.outpath import check_output_path as check_output_path
from cwstab.outpath import os_failure
from cwstab.staging import MANIFEST as MANIFEST
from cwstab.staging import STAGE_PREFIX as STAGE_PREFIX
from cwstab.staging import staged_dir as staged_dir
from cwstab.staging import sweep_stale_stages as sweep_stale_stages


def ensure_writable_dir(path: Path) -> Path:
    """Create ``path`` if needed and check it is a writable directory, else raise ExportError."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ExportError(f"{path}: cannot create output directory ({exc.strerror or exc})") from None
    if not path.is_dir():
        raise ExportError(f"{path}: expected a directory")
    if not os.access(path, os.W_OK | os.X_OK):
        raise ExportError(f"{path}: output directory is not writable")
    return path


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    ensure_writable_dir(path.parent if str(path.parent) else Path("."))
    try:
        # a short fixed prefix: any legal name of ``path`` (up to NAME_MAX) still works
        fd, tmp = tempfile.mkstemp(prefix=".cwstab-tmp-", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise os_failure(path, exc, "cannot write") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, CwstabError):
            raise os_failure(path, exc, "cannot write (left unchanged)") from None
        raise


def _umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


MAX_INPUT_BYTES = 512 * 1024 * 1024
"""Largest TOML or JSON input cwstab parses, bytes (the arrays of a design.json at mpc.Np = 2000: 135 MiB)."""
MAX_INPUT_DEPTH = 32
"""Deepest nesting of tables and arrays accepted in a TOML or JSON input (cwstab writes at most 8)."""


def _read_bytes(path: Path, what: str, error: type[CwstabError]) -> bytes:
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_INPUT_BYTES + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    if len(raw) > MAX_INPUT_BYTES:
        raise error(f"{path}: {what} larger than {MAX_INPUT_BYTES >> 20} MiB; not a cwstab input")
    return raw


def nesting_depth(doc: Any) -> int:
    """Deepest nesting of dicts and lists in ``doc`` (a scalar: 0), computed without recursion."""
    deepest, stack = 0, [(doc, 1)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict):
            children: Iterable[Any] = node.values()
        elif isinstance(node, list):
            children = node
        else:
            continue
        deepest = max(deepest, depth)
        stack.extend((c, depth + 1) for c in children if isinstance(c, dict | list))
    return deepest


def _check_depth(path: Path, doc: Any, error: type[CwstabError]) -> None:
    depth = nesting_depth(doc)
    if depth > MAX_INPUT_DEPTH:
        raise error(f"{path}: tables and arrays nested {depth} deep; at most {MAX_INPUT_DEPTH} accepted")


def read_toml(path: Path, what: str, error: type[CwstabError]) -> dict[str, Any]:
    """The TOML document at ``path``; ``error`` naming the file (``what``: "model file", ...) when it cannot
    be read, is not UTF-8 TOML, is larger than :data:`MAX_INPUT_BYTES` or nested deeper than
    :data:`MAX_INPUT_DEPTH`."""
    raw = _read_bytes(path, what, error)
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except ValueError as exc:  # UnicodeDecodeError, TOMLDecodeError, an integer of more than 4300 digits
        raise error(f"{path}: not a valid TOML file ({exc})") from None
    except RecursionError:
        raise error(f"{path}: tables and arrays nested too deep; at most {MAX_INPUT_DEPTH} accepted") from None
    _check_depth(path, doc, error)
    return doc


def read_json(path: Path, what: str, error: type[CwstabError]) -> Any:
    """The JSON document at ``path``; ``error`` naming the file when it cannot be read, is not UTF-8 JSON,
    is larger than :data:`MAX_INPUT_BYTES` or nested deeper than :data:`MAX_INPUT_DEPTH`."""
    raw = _read_bytes(path, what, error)
    try:
        doc = json.loads(raw.decode("utf-8"))
    except ValueError as exc:  # UnicodeDecodeError, JSONDecodeError, an integer of more than 4300 digits
        raise error(f"{path}: not valid JSON ({exc})") from None
    except RecursionError:
        raise error(f"{path}: objects and arrays nested too deep; at most {MAX_INPUT_DEPTH} accepted") from None
    _check_depth(path, doc, error)
    return doc

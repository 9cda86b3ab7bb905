"""Output paths chosen and checked in one place: resolved without loops, never an input, errors on one line.

Every command that writes (``--out``, identify's ``--report``, simulate-log's OUT) goes through
:func:`check_output_path` with its inputs, and the writers in :mod:`cwstab.fileio` and
:mod:`cwstab.staging` resolve the path with :func:`resolve_output` and turn an operating-system
failure (full disk, read-only file system, a name too long) into :func:`os_failure`'s one line
(docs/safety.md, "Outputs as a set").
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterable
from pathlib import Path

from cwstab.errors import CwstabError, ExportError


def os_failure(path: Path | str, exc: OSError, what: str = "cannot write outputs") -> ExportError:
    """The one-line ExportError for an OSError met while writing ``path``: what failed, where and why."""
    reason = exc.strerror or type(exc).__name__
    where = f" ({exc.filename})" if exc.filename and str(exc.filename) != str(path) else ""
    return ExportError(f"{path}: {what}: {reason}{where}")


def _stat_error(path: Path, name: str, exc: OSError, error: type[CwstabError]) -> CwstabError:
    if exc.errno == errno.ELOOP:
        return error(f"{path}: {name} is a symlink loop ({exc.strerror})")
    if exc.errno == errno.ENAMETOOLONG:
        return error(f"{path}: {name} is too long a path ({exc.strerror})")
    if exc.errno == errno.ENOTDIR:
        return error(f"{path}: {name} lies under a file, not a directory")
    return error(f"{path}: {name} cannot be used ({exc.strerror or exc})")


def resolve_output(out: Path | str, name: str = "--out", error: type[CwstabError] = ExportError) -> Path:
    """The absolute, symlink-free path ``out`` names (it need not exist yet).

    ``.``, ``..`` and a symlink to a directory are resolved to the directory itself, so a stage is
    never made inside what it replaces. A symlink loop, a dangling symlink or a path under a file
    raise ``error`` naming ``out``.
    """
    p = Path(out)
    try:
        os.stat(p)
    except FileNotFoundError:
        for q in (p, *p.parents):
            if os.path.islink(q) and not os.path.exists(q):
                raise error(f"{p}: {name} is or lies under a dangling symlink ({q} -> {os.readlink(q)})") from None
        return Path(os.path.realpath(p))
    except OSError as exc:
        raise _stat_error(p, name, exc, error) from None
    return Path(os.path.realpath(p))


def _within(a: Path, b: Path) -> bool:
    """``a`` is ``b`` or lies below it (both resolved)."""
    return a == b or b in a.parents


def check_output_path(
    name: str,
    out: Path,
    inputs: Iterable[Path | str | None],
    *,
    directory: bool,
    error: type[CwstabError] = ExportError,
) -> Path:
    """Refuse an output path that would destroy an input or cannot be what it must be.

    Parameters
    ----------
    name : str
        The option, e.g. ``"--out"`` (named in the error).
    out : Path
        The output path.
    inputs : iterable of Path or None
        The command's input files and directories (None entries are skipped).
    directory : bool
        ``out`` must be a directory (True) or a file (False).
    error : type
        The CwstabError raised (ExportError unless the command has its own).

    Returns
    -------
    Path
        ``out`` as given.

    Raises
    ------
    CwstabError
        ``out`` is an existing directory where a file is expected (or the reverse), a symlink loop,
        the same file as an input, or lies inside an input directory; the message names both paths.
    """
    target = resolve_output(out, name, error)
    if directory and target.exists() and not target.is_dir():
        raise error(f"{out}: {name} must be a directory (it is a file)")
    if not directory and target.is_dir():
        raise error(f"{out}: {name} must be a file name (it is an existing directory)")
    for inp in inputs:
        if inp is None:
            continue
        try:
            src = resolve_output(inp, "input", error)
        except CwstabError:
            continue  # an unusable input is the input reader's error to report
        same = src == target or (target.exists() and src.exists() and os.path.samefile(src, target))
        if same:
            raise error(
                f"{out}: {name} is also an input of this command (the same path as an input: {inp}); "
                "choose another path"
            )
        if src.is_dir() and _within(target, src):
            raise error(f"{out}: {name} is inside an input of this command (the directory {inp}); choose another path")
    return out

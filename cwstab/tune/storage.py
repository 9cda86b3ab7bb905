"""The study's SQLite storage, checked before any trial runs: a file, writable, intact, values that make sense.

* ``sqlite:///:memory:`` is refused: every process (and every step of a run: the study, its workers, the final
  read) opens its own connection, and an in-memory database is one per connection — the trials would vanish.
* A read-only location (a read-only mount, an immutable file, a directory the user may not write) is refused
  before work starts: SQLite needs to write the file and a journal beside it. Checked by ``statvfs``'s
  ``ST_RDONLY``, ``os.access`` and a write transaction opened and rolled back (which also holds for root, whom
  permission bits do not stop).
* An existing file is checked by SQLite's ``PRAGMA quick_check`` (a damaged page is refused at open), and its
  finished trials by :func:`check_trials` (a COMPLETE trial whose objectives are not two finite numbers cannot
  come from cwstab — optuna itself fails a trial that returns NaN — so the storage was altered).
"""

from __future__ import annotations

import math
import os
import sqlite3
from pathlib import Path
from typing import Any

from cwstab.errors import ConfigError

SQLITE_MAGIC = b"SQLite format 3\x00"
_MEMORY = (":memory:", "file::memory:")


def one_line(exc: BaseException) -> str:
    """The first line of a library error (sqlalchemy's carry the SQL and a link on further lines)."""
    inner = getattr(exc, "orig", None) or exc
    text = str(inner).strip().splitlines()
    return f"{type(inner).__name__}: {text[0] if text else ''}"


def sqlite_path(url: str) -> Path | None:
    """The file of a ``sqlite:///PATH`` URL (None for another URL)."""
    return Path(url[len("sqlite:///") :]) if url.startswith("sqlite:///") else None


def _read_only(path: Path) -> str:
    """Why ``path`` (an existing file or directory) cannot be written, or ""."""
    try:
        if os.statvfs(path).f_flag & os.ST_RDONLY:
            return "on a read-only file system"
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    if not os.access(path, os.W_OK):  # EROFS, EACCES, or EPERM for an immutable file (root included)
        return "not writable"
    return ""


def _check_writable(path: Path) -> None:
    """Refuse a study file (or its directory) that SQLite could not write."""
    where = path.parent if str(path.parent) else Path(".")
    why = _read_only(where)
    if why:
        raise ConfigError(f"--storage {path}: directory {where} is {why} (the study database needs to write there)")
    if not path.exists():
        return
    why = _read_only(path)
    if why:
        raise ConfigError(f"--storage {path}: the study database is {why}")
    try:
        con = sqlite3.connect(f"file:{path}?mode=rw", uri=True, timeout=120)
        try:
            con.execute("BEGIN IMMEDIATE")  # takes the write lock: fails on a file SQLite opened read-only
            con.execute("ROLLBACK")
            bad = [r[0] for r in con.execute("PRAGMA quick_check(3)")]
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise ConfigError(f"--storage {path}: cannot open the study database for writing ({one_line(exc)})") from None
    if bad != ["ok"]:
        raise ConfigError(f"--storage {path}: the study database is damaged (SQLite integrity check: {bad[0]})")


def open_storage(url: str, *, write: bool = True) -> Any:
    """An optuna RDB storage for ``url``; ConfigError (one line) for a bad URL or a file that is not a study DB.

    ``write``: also refuse a location SQLite could not write (before any work); reading a finished study
    back needs no write access.
    """
    import optuna

    if not url.startswith("sqlite:///"):
        raise ConfigError(f"--storage: expected sqlite:///PATH, got {url!r}")
    path = sqlite_path(url)
    assert path is not None
    name = str(path)
    if name.startswith(_MEMORY) or "mode=memory" in name:
        raise ConfigError(
            f"--storage {url}: an in-memory database is not shared by the study's processes and steps; "
            "give a file, sqlite:///PATH"
        )
    if path.exists():
        if path.is_dir():
            raise ConfigError(f"--storage {path}: is a directory, expected an SQLite file")
        with open(path, "rb") as fh:
            head = fh.read(16)
        if head and head != SQLITE_MAGIC:
            raise ConfigError(f"--storage {path}: not an SQLite database (corrupt or another file)")
    elif not (path.parent if str(path.parent) else Path(".")).is_dir():
        raise ConfigError(f"--storage {path}: directory {path.parent} does not exist")
    if write:
        _check_writable(path)
    try:
        return optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 120}})
    except Exception as exc:  # sqlalchemy / optuna errors on a damaged database
        raise ConfigError(f"--storage {path}: cannot open the study database ({one_line(exc)})") from None


def check_trials(study: Any, url: str, n_constraints: int) -> None:
    """Refuse a study whose finished trials cwstab cannot have written (tampered or corrupt storage).

    A COMPLETE trial must hold two finite objective values and, when present, ``n_constraints``
    constraint values that are numbers (not NaN).
    """
    from optuna.trial import TrialState

    try:
        trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    except Exception as exc:  # optuna asserts on a NULL value, sqlalchemy on a bad row
        raise ConfigError(
            f"--storage {url}: study {study.study_name!r}: the trials cannot be read ({one_line(exc)}): "
            "the storage was altered or is corrupt; use another --storage or --study"
        ) from None
    for t in trials:
        vals = t.values or []
        ok = len(vals) == 2 and all(isinstance(v, int | float) and math.isfinite(v) for v in vals)
        cons = t.user_attrs.get("constraints")
        if cons is not None:
            ok = ok and (
                isinstance(cons, list)
                and len(cons) == n_constraints
                and all(isinstance(c, int | float) and not math.isnan(c) for c in cons)
            )
        if not ok:
            raise ConfigError(
                f"--storage {url}: study {study.study_name!r} trial {t.number} holds values cwstab never writes "
                f"(objectives {vals}, constraints {cons}): the storage was altered or is corrupt; "
                "use another --storage or --study"
            )

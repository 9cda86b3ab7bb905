"""Outputs as a set that touch only their own files (``staged_dir``; docs/safety.md, "Outputs as a set").

A command's files are written into a stage, a directory ``.cwstab-tx-PID-RANDOM`` inside the
output directory DIR (beside it when DIR is new), and enter DIR only when every one is complete.
A new DIR is the stage renamed (it gets the umask's mode). An existing DIR is never replaced: it
keeps its inode, mode, sticky/setgid bits and owner; only the entries cwstab owns are replaced, as
recorded in DIR's manifest ``.cwstab-manifest.json`` (per set kind — ``compare``, ``design``, ...
— each entry with the SHA-256 of every file it holds). A name of the new set that DIR already
holds and the manifest does not record unchanged is refused before anything moves. The commit
(renames only, signals blocked) follows a journal written into the complete stage, so a process
killed during it is completed by the next run into DIR.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import hashlib
import json
import os
import re
import secrets
import shutil
import signal
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cwstab.errors import CwstabError, ExportError
from cwstab.outpath import os_failure, resolve_output

MANIFEST = ".cwstab-manifest.json"
"""The manifest of the entries cwstab owns in an output directory."""
TX_PREFIX = ".cwstab-tx-"
"""Prefix of a stage: ``.cwstab-tx-PID-RANDOM`` (short: any legal DIR name leaves it under NAME_MAX)."""
JOURNAL = ".cwstab-commit.json"
"""Inside a stage: what the commit places and removes; present only once the stage is complete."""
STAGE_PREFIX = ".cwstab-stage-"
"""Prefix of the in-directory stages of earlier cwstab versions (swept when found)."""
_TRASH = ".cwstab-trash"
_TX = re.compile(r"^\.cwstab-tx-(?P<proc>\d+)-[0-9a-f]{8}$")
_SIBLING = re.compile(r"^\.(?P<name>.+)\.(?P<what>stage|old)-(?P<proc>\d+)-[0-9a-f]+$")  # earlier versions
_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
_FATAL = tuple(
    getattr(signal, n)
    for n in (
        "SIGQUIT",
        "SIGUSR1",
        "SIGUSR2",
        "SIGALRM",
        "SIGVTALRM",
        "SIGPROF",
        "SIGXCPU",
        "SIGXFSZ",
        "SIGIO",
        "SIGPWR",
    )
    if hasattr(signal, n)
)
"""Asynchronous signals whose default action ends the process: cleaned up after too while they keep it."""
_RESERVED = (MANIFEST, JOURNAL, _TRASH)


class _Interrupted(BaseException):
    """Raised by the staging signal handler: a signal arrived while outputs were staged."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif os.path.lexists(path):
        os.unlink(path)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _tree(top: Path, name: str) -> dict[str, str]:
    """Every path under ``top/name`` (``name`` itself included) → ``sha256:…``, ``dir`` or ``link:TARGET``."""
    out: dict[str, str] = {}
    p = top / name
    if p.is_symlink():
        out[name] = "link:" + os.readlink(p)
    elif p.is_dir():
        out[name] = "dir"
        for child in sorted(p.iterdir()):
            out.update(_tree(top, f"{name}/{child.name}"))
    elif p.is_file():
        out[name] = "sha256:" + _sha256(p)
    else:
        out[name] = "other"
    return out


def _entries(d: Path) -> list[str]:
    return sorted(e.name for e in d.iterdir() if e.name not in _RESERVED)


def read_manifest(out: Path) -> dict[str, dict[str, str]]:
    """The sets recorded in ``out``'s manifest: kind → {path: digest}; empty without one.

    Raises
    ------
    ExportError
        The manifest exists but is not one cwstab wrote (then nothing in ``out`` is taken as cwstab's).
    """
    path = out / MANIFEST
    if not os.path.lexists(path):
        return {}
    try:
        if path.is_symlink() or not path.is_file():
            raise ValueError("not a regular file")
        doc = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(doc, dict) or doc.get("format") != "cwstab-manifest" or not isinstance(doc.get("sets"), dict):
            raise ValueError("not a cwstab manifest")
        sets = doc["sets"]
        for files in sets.values():
            if not isinstance(files, dict) or not all(isinstance(v, str) for v in files.values()):
                raise ValueError("malformed set")
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ExportError(
            f"{path}: not a manifest cwstab can trust ({exc}); move it away or choose another --out"
        ) from None
    return {str(k): {str(p): v for p, v in files.items()} for k, files in sets.items()}


def _owned(out: Path, name: str, sets: dict[str, dict[str, str]]) -> bool:
    """``out/name`` is exactly what a recorded set holds under ``name`` (nothing changed, nothing added)."""
    for files in sets.values():
        if name in files:
            recorded = {p: v for p, v in files.items() if p == name or p.startswith(name + "/")}
            return _tree(out, name) == recorded
    return False


def _plan(out: Path, stage: Path, kind: str) -> dict[str, Any]:
    """What the commit of ``stage`` into ``out`` places and removes, and the new manifest (ExportError on a clash)."""
    sets = read_manifest(out)
    new_names = _entries(stage)
    for name in new_names:
        if os.path.lexists(out / name) and not _owned(out, name, sets):
            raise ExportError(
                f"{out / name}: exists and is not a file cwstab wrote there (not in {MANIFEST} as it is now); "
                "cwstab replaces only its own files: move it away or choose another --out"
            )
    old = sets.get(kind, {})
    stale = sorted({p.split("/")[0] for p in old} - set(new_names))
    remove = [n for n in stale if os.path.lexists(out / n) and _owned(out, n, sets)]
    new_set: dict[str, str] = {}
    for name in new_names:
        new_set.update(_tree(stage, name))
    taken = set(new_names) | set(stale)
    kept = {k: {p: v for p, v in f.items() if p.split("/")[0] not in taken} for k, f in sets.items() if k != kind}
    manifest = {
        "format": "cwstab-manifest",
        "version": 1,
        "sets": {**{k: f for k, f in kept.items() if f}, kind: new_set},
    }
    st = out.stat()
    return {
        "target": str(out),
        "dev": st.st_dev,
        "ino": st.st_ino,
        "place": new_names,
        "remove": remove,
        "manifest": manifest,
    }


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _roll_forward(stage: Path, out: Path, journal: dict[str, Any]) -> None:
    """Carry out a complete stage's journal (idempotent: a killed commit is finished by running it again)."""
    trash = stage / _TRASH
    for name in journal["place"]:
        src, dst = stage / name, out / name
        if not os.path.lexists(src):
            continue  # placed before
        if os.path.lexists(dst) and (src.is_dir() or (dst.is_dir() and not dst.is_symlink())):
            trash.mkdir(exist_ok=True)
            _remove(trash / name)
            os.rename(dst, trash / name)  # a directory is not renamed over; move the old one aside first
        os.rename(src, dst)  # a file replaces the old one in one step
    for name in journal["remove"]:
        _remove(out / name)
    if os.path.lexists(stage / MANIFEST):
        os.replace(stage / MANIFEST, out / MANIFEST)
    shutil.rmtree(stage, ignore_errors=True)


def _journal(stage: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads((stage / JOURNAL).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and {"dev", "ino", "place", "remove"} <= doc.keys() else None


def sweep_stale_stages(out: Path) -> list[Path]:
    """Finish or remove what dead cwstab processes left beside or inside ``out``; returns what was handled.

    A dead process's stage with a journal for ``out`` (killed while committing) is committed; one
    without a journal (killed while writing) is removed. The sibling stages ``.NAME.stage-PID-*``
    and old sets ``.NAME.old-PID-*`` of earlier versions are removed (an old set is renamed back to
    ``out`` when ``out`` is missing), and so are their ``.cwstab-stage-*`` stages inside ``out``.
    """
    out = Path(os.path.realpath(out))
    done: list[Path] = []
    here = os.stat(out) if out.is_dir() else None
    for d in (out.parent, out) if here is not None else (out.parent,):
        try:
            entries = sorted(d.iterdir())
        except OSError:
            continue
        for entry in entries:
            m = _TX.match(entry.name)
            if m is None or _alive(int(m["proc"])):
                continue
            j = _journal(entry)
            if j is None:
                shutil.rmtree(entry, ignore_errors=True)
            elif here is not None and (j["dev"], j["ino"]) == (here.st_dev, here.st_ino):
                _roll_forward(entry, out, j)
            else:
                continue  # a complete stage of another directory: its own next run commits it
            done.append(entry)
    for entry in sorted(out.parent.iterdir()) if out.parent.is_dir() else ():
        m = _SIBLING.match(entry.name)
        if m is None or m["name"] != out.name or _alive(int(m["proc"])):
            continue
        if m["what"] == "old" and not os.path.lexists(out):
            with contextlib.suppress(OSError):
                os.rename(entry, out)
                done.append(entry)
                continue
        shutil.rmtree(entry, ignore_errors=True)
        done.append(entry)
    if out.is_dir() and not out.is_symlink():
        for legacy in out.glob(STAGE_PREFIX + "*"):
            shutil.rmtree(legacy, ignore_errors=True)
            done.append(legacy)
    return done


_AT_FDCWD = -100
_RENAME_NOREPLACE = 1


def _rename_noreplace(a: Path, b: Path) -> None:
    """Rename ``a`` to ``b``; FileExistsError when ``b`` exists (renameat2 NOREPLACE where available)."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        fn = None
    if fn is not None:
        fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
        fn.restype = ctypes.c_int
        if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_NOREPLACE) == 0:
            return
        err = ctypes.get_errno()
        if err not in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
            raise OSError(err, os.strerror(err), str(b))
    if os.path.lexists(b):
        raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(b))
    os.rename(a, b)


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """An exclusive flock on the directory ``out`` (commits into one directory never interleave)."""
    fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


@contextlib.contextmanager
def _signals_raise() -> Iterator[None]:
    """While staging, SIGINT/SIGTERM/SIGHUP (and the other fatal ones left at their default) raise
    :class:`_Interrupted` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, _frame: object) -> None:
        raise _Interrupted(signum)

    fatal = [s for s in _FATAL if signal.getsignal(s) == signal.SIG_DFL]  # a program's own handlers stay
    previous = {s: signal.signal(s, handler) for s in (*_SIGNALS, *fatal)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@contextlib.contextmanager
def _signals_blocked() -> Iterator[None]:
    """Every signal that can be blocked waits (SIGQUIT, SIGUSR1, ... too): a commit is never cut by one."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, signal.valid_signals())
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _prepare(out: Path) -> tuple[Path, bool]:
    """Check ``out`` and create its parents; returns the stage's directory and whether ``out`` exists."""
    if os.path.lexists(out) and not out.is_dir():
        raise ExportError(f"{out}: expected a directory (it is a file)")
    exists = out.is_dir()
    if exists:
        if not os.access(out, os.W_OK | os.X_OK):
            raise ExportError(f"{out}: output directory is not writable")
        # inside: its files get DIR's group (setgid) and default ACL, and no rename crosses a device
        return out, True
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ExportError(f"{out}: cannot create output directory ({exc.strerror or exc})") from None
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise ExportError(f"{out}: cannot create output directory ({out.parent} is not writable)")
    return out.parent, False


def _commit(stage: Path, out: Path, kind: str, new_dir: bool) -> bool:
    """Move the complete ``stage`` into ``out``; False when a new ``out`` appeared meanwhile (commit as existing)."""
    if new_dir:
        files: dict[str, str] = {}
        for name in _entries(stage):
            files.update(_tree(stage, name))
        _write_json(stage / MANIFEST, {"format": "cwstab-manifest", "version": 1, "sets": {kind: files}})
        with _signals_blocked():
            try:
                _rename_noreplace(stage, out)
            except FileExistsError:
                os.unlink(stage / MANIFEST)
                return False
        return True
    with _locked(out):
        sweep_stale_stages(out)
        plan = _plan(out, stage, kind)
        _write_json(stage / MANIFEST, plan.pop("manifest"))
        _write_json(stage / JOURNAL, plan)  # from here the stage is complete: a killed commit is finished later
        with _signals_blocked():
            try:
                _roll_forward(stage, out, plan)
            except OSError:
                try:
                    _roll_forward(stage, out, plan)  # once more (e.g. a transient full disk)
                except OSError as exc:
                    raise ExportError(
                        f"{out}: the commit of the new outputs was interrupted ({exc.strerror or exc}); "
                        f"the next cwstab run into {out} completes it from {stage}"
                    ) from None
    return True


@contextlib.contextmanager
def staged_dir(out: Path | str, kind: str = "outputs") -> Iterator[Path]:
    """Yield a stage directory whose entries replace, when the body succeeds, cwstab's set ``kind`` in ``out``.

    Parameters
    ----------
    out : Path
        The output directory (created when missing; a symlink to a directory writes into that directory).
    kind : str
        The set's name in the manifest (``"compare"``, ``"design"``, ...): the entries a run of the same
        kind wrote before and does not write now are removed; other kinds' entries are left.

    Raises
    ------
    ExportError
        ``out`` is a file, a symlink loop or not writable; a name of the new set is already in ``out``
        and not cwstab's; or writing failed (full disk, read-only, ...): ``out`` is then unchanged.
    """
    target = resolve_output(out)
    where, exists = _prepare(target)
    if exists:
        with _locked(target), _signals_blocked():
            sweep_stale_stages(target)
    stage = where / f"{TX_PREFIX}{os.getpid()}-{secrets.token_hex(4)}"
    committed = False
    try:
        with _signals_raise():
            stage.mkdir(mode=0o777 if not exists else 0o700)
            yield stage
            if not _commit(stage, target, kind, new_dir=not exists):
                _commit(stage, target, kind, new_dir=False)
        committed = True
    except _Interrupted as exc:
        shutil.rmtree(stage, ignore_errors=True)
        if exc.signum == signal.SIGINT:
            raise KeyboardInterrupt from None
        signal.signal(exc.signum, signal.SIG_DFL)
        os.kill(os.getpid(), exc.signum)
        raise SystemExit(128 + exc.signum) from None  # pragma: no cover - the signal ends the process
    except OSError as exc:
        if isinstance(exc, CwstabError):
            raise
        raise os_failure(target, exc, "outputs not written, the directory is unchanged") from None
    finally:
        if not committed and os.path.lexists(stage) and _journal(stage) is None:
            shutil.rmtree(stage, ignore_errors=True)

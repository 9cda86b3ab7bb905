"""Atomic file output: nothing half-written is ever left behind.

Single files are written to a temporary sibling and renamed; a set of outputs is staged in a
sibling directory and swapped in with one rename when every file is complete, so the directory
holds the complete old set or the complete new one, never a mix (docs/safety.md).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import json
import os
import re
import secrets
import shutil
import signal
import tempfile
import threading
import tomllib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from cwstab.errors import CwstabError, ExportError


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
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


STAGE_PREFIX = ".cwstab-stage-"
"""Prefix of the in-directory stages of earlier cwstab versions (swept when found)."""
_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
_SIBLING = re.compile(r"^\.(?P<name>.+)\.(?P<what>stage|old)-(?P<pid>\d+)-[0-9a-f]+$")


class _Interrupted(BaseException):
    """Raised by the staging signal handler: a signal arrived while outputs were staged."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _sibling(out: Path, what: str) -> Path:
    return out.parent / f".{out.name}.{what}-{os.getpid()}-{secrets.token_hex(4)}"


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


def sweep_stale_stages(out: Path) -> list[Path]:
    """Remove the stages (and old sets) that dead cwstab processes left next to ``out``.

    A stage ``.NAME.stage-PID-*`` or an old set ``.NAME.old-PID-*`` whose PID is not alive is
    removed; an old set is renamed back to ``out`` instead when ``out`` is missing (a crash
    between the two renames of the fallback swap). Stages of earlier versions inside ``out``
    (``.cwstab-stage-*``) are removed too. Returns what was removed or restored.
    """
    done: list[Path] = []
    parent = out.parent
    try:
        entries = list(parent.iterdir())
    except OSError:
        return done
    for entry in sorted(entries):
        m = _SIBLING.match(entry.name)
        if m is None or m["name"] != out.name or _alive(int(m["pid"])):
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


def _link_tree(src: Path, dst: Path) -> None:
    """Hard-link ``src`` (file, symlink or directory tree) to ``dst``; copy where links fail."""
    if src.is_symlink():
        os.symlink(os.readlink(src), dst)
    elif src.is_dir():
        dst.mkdir()
        shutil.copystat(src, dst)
        for child in src.iterdir():
            _link_tree(child, dst / child.name)
    else:
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)


_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically with Linux renameat2(RENAME_EXCHANGE); False where unsupported."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _swap_in(stage: Path, out: Path) -> Path | None:
    """Make ``stage`` the new ``out`` in one step; returns where the old set now is (to delete)."""
    if not os.path.lexists(out):
        os.rename(stage, out)
        return None
    for entry in out.iterdir():  # what this command does not replace stays (as hard links)
        if entry.name.startswith(STAGE_PREFIX) or os.path.lexists(stage / entry.name):
            continue
        _link_tree(entry, stage / entry.name)
    if _exchange(stage, out):
        return stage
    old = _sibling(out, "old")
    os.rename(out, old)  # crash window: out missing, old complete (the next run's sweep restores it)
    os.rename(stage, out)
    return old


@contextlib.contextmanager
def _remove_stage_on_signals() -> Iterator[None]:
    """While staging, SIGINT/SIGTERM/SIGHUP raise :class:`_Interrupted` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, _frame: object) -> None:
        raise _Interrupted(signum)

    previous = {s: signal.signal(s, handler) for s in _SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@contextlib.contextmanager
def staged_dir(out: Path) -> Iterator[Path]:
    """Yield a stage directory; on success it becomes ``out`` in one rename, else it is deleted.

    The stage is a sibling of ``out`` (``.NAME.stage-PID-RANDOM``). On success the entries of
    ``out`` the stage does not replace are hard-linked into it, and stage and ``out`` are swapped
    atomically (``renameat2(RENAME_EXCHANGE)``; elsewhere two renames), so a reader sees either
    the complete old set or the complete new one (docs/safety.md, "Outputs as a set"). SIGINT,
    SIGTERM and SIGHUP while staging remove the stage, then end the process as the signal would.
    Stale stages of dead processes are swept first.

    Raises
    ------
    ExportError
        ``out`` exists and is not a directory, or its parent cannot be written.
    """
    out = Path(out)
    if out.is_symlink():
        out = out.resolve()
    if os.path.lexists(out) and not out.is_dir():
        raise ExportError(f"{out}: expected a directory (it is a file)")
    try:
        ensure_writable_dir(out.parent if str(out.parent) else Path("."))
    except ExportError as exc:
        raise ExportError(f"{out}: cannot create output directory ({exc})") from None
    sweep_stale_stages(out)
    stage = _sibling(out, "stage")
    old: Path | None = None
    try:
        with _remove_stage_on_signals():
            stage.mkdir(mode=0o777)
            yield stage
            blocked = set(_SIGNALS)
            signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
            try:
                old = _swap_in(stage, out)
            finally:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, blocked)
    except _Interrupted as exc:
        shutil.rmtree(stage, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        if exc.signum == signal.SIGINT:
            raise KeyboardInterrupt from None
        signal.signal(exc.signum, signal.SIG_DFL)
        os.kill(os.getpid(), exc.signum)
        raise SystemExit(128 + exc.signum) from None  # pragma: no cover - the signal ends the process
    finally:
        if os.path.lexists(stage):
            shutil.rmtree(stage, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def check_output_path(name: str, out: Path, inputs: Iterable[Path | None], *, directory: bool) -> Path:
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

    Raises
    ------
    ExportError
        ``out`` is an existing directory where a file is expected (or the reverse), or it is the
        same path as an input, or (a directory) it lies inside an input file's path.
    """
    if directory and out.exists() and not out.is_dir():
        raise ExportError(f"{out}: {name} must be a directory (it is a file)")
    if not directory and out.is_dir():
        raise ExportError(f"{out}: {name} must be a file name (it is an existing directory)")
    target = out.resolve()
    for inp in inputs:
        if inp is None:
            continue
        src = Path(inp).resolve()
        if src == target or (os.path.exists(out) and os.path.exists(src) and os.path.samefile(src, out)):
            raise ExportError(f"{out}: {name} is also an input of this command; choose another path")
    return out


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

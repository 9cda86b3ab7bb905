"""Connect to a Dask scheduler, or say in one line why not, within a stated time.

``distributed.Client(address, timeout=...)`` alone is not enough for a command line: a ``tls://`` address
without certificates raises a ``TypeError``; a malformed address gives the right error and then, when the
half-built client is collected, an ``Exception ignored in Client.__del__`` traceback; a listener that accepts
and never answers (an HTTP server, a raw socket) can hold it far beyond its timeout; a scheduler without
workers only fails at the first ``gather``. So :func:`connect` checks, in order and each within
``timeout_s``: the address (scheme, host, port, nothing after the port), a TCP connection to it, a Dask
handshake answered by a scheduler (its ``identity``), and at least one worker. Only then is the Client built.
Every failure is a :class:`~cwstab.errors.ConfigError` naming the address.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import logging
import math
import socket
import urllib.parse
from collections.abc import Iterator
from typing import Any

from cwstab.errors import ConfigError

CONNECT_TIMEOUT_S = 5.0
"""Default of ``--connect-timeout``: the longest each connection step may take, s."""
SCHEMES = ("tcp", "tls")
"""The schemes accepted; ``tls`` needs Dask's TLS configuration (``distributed.comm.tls.*``)."""
DEFAULT_PORT = 8786
"""Dask's port when the address names none."""


def check_timeout(value: float) -> float:
    """``--connect-timeout``: a finite number of seconds in (0, 3600]."""
    if not isinstance(value, int | float) or not math.isfinite(value) or not 0 < value <= 3600:
        raise ConfigError(f"--connect-timeout: expected seconds in (0, 3600], got {value!r}")
    return float(value)


def parse_address(address: str) -> tuple[str, str, int]:
    """(scheme, host, port) of ``scheme://host:port``; ConfigError for anything else."""
    what = f"--scheduler {address!r}"
    if "://" not in address:
        raise ConfigError(f"{what}: expected an address like tcp://host:8786")
    scheme = address.split("://", 1)[0]
    if scheme not in SCHEMES:
        raise ConfigError(f"{what}: scheme {scheme}:// not supported (expected tcp://host:port or tls://host:port)")
    try:
        parts = urllib.parse.urlsplit(address)
        port = parts.port
    except ValueError as exc:
        raise ConfigError(f"{what}: expected tcp://host:port ({exc})") from None
    host = parts.hostname
    if not host:
        raise ConfigError(f"{what}: no host (expected tcp://host:port)")
    if parts.path or parts.query or parts.fragment or parts.username or parts.password:
        raise ConfigError(f"{what}: expected tcp://host:port with nothing after the port")
    if port == 0:
        raise ConfigError(f"{what}: port 0 is not a scheduler's port")
    return scheme, host, DEFAULT_PORT if port is None else port


def check_address(address: str) -> None:
    """Refuse a malformed or unsupported address, or ``tls://`` without certificates (no connection made)."""
    _security(parse_address(address)[0], address)


def _security(scheme: str, address: str) -> Any:
    if scheme != "tls":
        return None
    from distributed.security import Security

    sec = Security()  # reads distributed.comm.tls.* from Dask's configuration
    if not (getattr(sec, "tls_ca_file", None) and getattr(sec, "tls_client_cert", None)):
        raise ConfigError(
            f"--scheduler {address}: tls:// needs a CA and a client certificate in Dask's configuration "
            "(distributed.comm.tls.ca-file, distributed.comm.tls.client.cert); none is set"
        )
    return sec


async def _identity(address: str, timeout_s: float, security: Any) -> Any:
    from distributed.comm.core import connect as dask_connect

    args = security.get_connection_args("client") if security is not None else {}
    comm = await asyncio.wait_for(dask_connect(address, timeout=timeout_s, **args), timeout_s)
    try:
        await asyncio.wait_for(comm.write({"op": "identity", "reply": True}), timeout_s)
        return await asyncio.wait_for(comm.read(), timeout_s)
    finally:
        comm.abort()


def probe(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> int:
    """Check that a Dask scheduler answers at ``address`` (each step within ``timeout_s``); its worker count."""
    scheme, host, port = parse_address(address)
    security = _security(scheme, address)
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        why = f"no answer within {timeout_s:g} s" if isinstance(exc, TimeoutError) else exc.strerror
        raise ConfigError(f"--scheduler {address}: cannot connect to {host}:{port} ({why or exc})") from None
    # the handshake runs in a thread of its own (its own event loop, whatever the caller runs)
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        fut = ex.submit(asyncio.run, _identity(address, timeout_s, security))
        try:
            reply = fut.result(timeout=3 * timeout_s + 1)
        except TimeoutError:
            reply = None
        except Exception as exc:
            raise ConfigError(
                f"--scheduler {address}: no Dask scheduler answered ({type(exc).__name__}: {str(exc)[:120]})"
            ) from None
    if not isinstance(reply, dict):
        raise ConfigError(
            f"--scheduler {address}: no Dask scheduler answered within {timeout_s:g} s "
            "(something listens there, but does not speak Dask)"
        )
    if reply.get("type") != "Scheduler":
        raise ConfigError(f"--scheduler {address}: answered as a Dask {reply.get('type')!r}, not a scheduler")
    return len(reply.get("workers") or {})


def connect(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> Any:
    """A ``distributed.Client`` on the scheduler at ``address`` with at least one worker (see the module doc).

    Raises
    ------
    ConfigError
        A malformed or unsupported address, nothing listening, no Dask scheduler answering, no worker
        joining within ``timeout_s`` — one line naming the address.
    """
    from distributed import Client

    timeout_s = check_timeout(timeout_s)
    n_workers = probe(address, timeout_s)
    security = _security(parse_address(address)[0], address)
    try:
        client = Client(address, timeout=timeout_s, set_as_default=False, security=security)
    except Exception as exc:
        raise ConfigError(f"--scheduler {address}: cannot connect ({type(exc).__name__}: {str(exc)[:120]})") from None
    if n_workers == 0:
        try:
            client.wait_for_workers(1, timeout=timeout_s)
        except Exception:
            close(client, timeout_s)
            raise ConfigError(
                f"--scheduler {address}: the scheduler has no workers (none joined within {timeout_s:g} s)"
            ) from None
    return client


def close(client: Any, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Close ``client`` quietly (a lost scheduler must not turn the close into a traceback)."""
    with contextlib.suppress(Exception):  # the scheduler is gone: nothing is left to close
        client.close(timeout=timeout_s)


_LOGGERS = ("distributed", "tornado")


@contextlib.contextmanager
def quiet_logs() -> Iterator[None]:
    """Silence Dask's loggers in this process meanwhile: a lost scheduler is reported in one line, not a log."""
    saved = {name: logging.getLogger(name).level for name in _LOGGERS}
    for name in _LOGGERS:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for name, level in saved.items():
            logging.getLogger(name).setLevel(level)

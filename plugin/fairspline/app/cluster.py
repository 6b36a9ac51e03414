# SPDX-License-Identifier: GPL-3.0-or-later
"""The connection to a ``dask.distributed`` scheduler, for every job that runs on a cluster: a batch of
scans (:mod:`fairspline.doors.batch`) and the tiles of one grid bigger than a machine
(:mod:`fairspline.app.tiled`).

A malformed address, one where nothing listens and a scheduler without workers are refused in seconds,
before any output is made, as one line saying what to do; a missing ``[dask]`` extra too.
"""

from __future__ import annotations

import socket

from ..core.errors import FairsplineError, MissingExtraError
from ..core.errors import one_line as _one_line

__all__ = ["check_scheduler", "dask_client", "DASK_HINT"]

DASK_HINT = "pip install fairspline[dask]"


def check_scheduler(scheduler, timeout=5.0):
    """Refuse a malformed scheduler address, or one where nothing listens, in seconds and before any
    Client exists (a Client that fails to start hangs for 40 s in its finaliser and prints a traceback).

    Parameters
    ----------
    scheduler : str
        ``tcp://HOST:PORT`` (or tls, ws, wss).
    timeout : float
        Seconds to wait for the socket.
    """
    try:
        from distributed.comm.addressing import get_address_host_port, parse_address
    except ImportError:
        raise MissingExtraError(
            f"--scheduler needs dask.distributed, which is not installed here; "
            f"{DASK_HINT} (or pip install 'dask[distributed]')"
        ) from None
    try:
        scheme, _ = parse_address(str(scheduler))
        host, port = get_address_host_port(str(scheduler))
    except (ValueError, TypeError) as e:
        raise FairsplineError(
            f"--scheduler {scheduler}: not a Dask scheduler address ({_one_line(e)}); give "
            "one like tcp://127.0.0.1:8786"
        ) from None
    if scheme not in ("tcp", "tls", "ws", "wss"):
        return  # not a socket we can probe; the Client says what is wrong
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as e:
        raise FairsplineError(
            f"cannot reach the Dask scheduler at {scheduler} ({e.strerror or _one_line(e)}); "
            "start one with `dask scheduler` and check the address"
        ) from None


def dask_client(scheduler):
    """A ``distributed.Client`` on ``scheduler`` with at least one worker (checked first:
    :func:`check_scheduler`).

    Parameters
    ----------
    scheduler : str
        ``tcp://HOST:PORT``.

    Returns
    -------
    (module, Client)
        ``distributed`` and the client; close the client when done.
    """
    check_scheduler(scheduler)
    import distributed

    try:
        client = distributed.Client(scheduler, timeout="20s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        raise FairsplineError(
            f"cannot reach the Dask scheduler at {scheduler} ({_one_line(e)}); start one "
            "with `dask scheduler` and check the address"
        ) from None
    try:
        client.wait_for_workers(1, timeout=60)
    except (TimeoutError, OSError) as e:
        client.close()
        raise FairsplineError(
            f"the Dask scheduler at {scheduler} has no workers ({_one_line(e)}); start some "
            f"with `dask worker {scheduler}`"
        ) from None
    return distributed, client

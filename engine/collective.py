"""I/O steps of a multi-rank run as collective steps: an error on one rank becomes the same
IOFailure, with the same one-line message, on every rank, so that no rank is left waiting in
a collective for one that raised.

    on_rank0(comm, what, fn, *args)   fn on rank 0 only (summary, JSON, lock, checkpoint meta)
    agree(comm, what, fn, *args)      fn on every rank (collective writes: HDF5, ADIOS2)
"""
from __future__ import annotations

import errno
import re
import sys
import time

from engine.errors import IOFailure


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def describe(e: BaseException) -> str:
    """One line: what failed; 'disk full' first when the device is out of space."""
    if isinstance(e, OSError) and e.strerror:
        text = e.strerror + (f": {e.filename}" if e.filename else "")
        full = e.errno in (errno.ENOSPC, errno.EDQUOT)
    else:
        text = " ".join(_ANSI.sub("", str(e)).split()) or type(e).__name__
        text = re.sub(r"^\[[^]]*\] ", "", text)   # the timestamp ADIOS2 puts first
        full = "No space left on device" in text or "errno = 28" in text
    return ("disk full: " if full else "") + text


def _fail(what: str, err: str):
    raise IOFailure(f"{what}: {err}" if what else err)


def on_rank0(comm, what: str, fn, *args, **kw):
    """fn(*args, **kw) on rank 0 (on the caller if comm is None); its result on rank 0, None
    elsewhere. Any exception there is raised as IOFailure(what: ...) on every rank."""
    value = err = None
    if comm is None or comm.rank == 0:
        try:
            value = fn(*args, **kw)
        except Exception as e:   # any error: the other ranks must hear of it
            err = describe(e)
    if comm is not None and comm.size > 1:
        err = comm.bcast(err, root=0)
    if err:
        _fail(what, err)
    return value


#: how long a rank whose part of a collective write failed waits for the other ranks: a library
#: (ADIOS2's aggregator) can leave them waiting for the failed rank for ever
STUCK_SECONDS = 30.0
#: called with the reason before such a rank ends the job (the run's last summary), or None
on_abort = None


def _others_arrive(comm, seconds: float | None) -> bool:
    """Every rank reaches this point (an Ibarrier); False if they did not within seconds."""
    req = comm.Ibarrier()
    if seconds is None:
        req.Wait()
        return True
    deadline = time.monotonic() + seconds
    while not req.Test():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def agree(comm, what: str, fn, *args, **kw):
    """fn(*args, **kw) on every rank; if it raised on any rank, IOFailure on every rank (with
    the message of the lowest rank that failed). If the other ranks do not come out of fn within
    STUCK_SECONDS of the failure, the failed rank calls on_abort, says why in one line and
    ends the job (MPI Abort) rather than hang."""
    value = err = None
    try:
        value = fn(*args, **kw)
    except Exception as e:
        err = describe(e)
    if comm is not None and comm.size > 1:
        if not _others_arrive(comm, STUCK_SECONDS if err else None):
            reason = f"{what}: {err}; the other ranks did not come out of the write: job aborted"
            try:
                if on_abort:
                    on_abort(reason)
            finally:
                print(f"error: {reason}", file=sys.stderr, flush=True)
                comm.Abort(1)
        err = next((x for x in comm.allgather(err) if x), None)
    if err:
        _fail(what, err)
    return value

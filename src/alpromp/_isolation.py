"""Run one call in a child process with a time limit: for libraries that a hostile file can make
loop forever or crash (the HDF5 C library), where a thread cannot be stopped.

The child is forked from a fork server (``multiprocessing``'s ``forkserver`` context, started on
first use with :data:`PRELOAD` imported), so a call costs a fork, not a Python start-up, and the
caller's threads (a web server's) are not copied into it. The function and its arguments must
be picklable; so must its result or exception.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

__all__ = ["IsolatedCallError", "PRELOAD", "call_isolated"]

#: Modules the fork server imports once, so that its children start with them loaded.
PRELOAD = ["numpy", "h5py", "alpromp.formats"]


class IsolatedCallError(RuntimeError):
    """The child ran past its time limit, or died without an answer (a crash)."""


def _answer(conn: Connection, fn: Callable[..., Any], args: tuple, kwargs: dict) -> None:
    try:
        result = ("ok", fn(*args, **kwargs))
    except Exception as exc:  # the caller re-raises it
        result = ("error", exc)
    conn.send(result)
    conn.close()


def call_isolated(fn: Callable[..., Any], *args: Any, timeout: float, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` computed in a child process, within ``timeout`` seconds.

    Returns
    -------
    The call's result; an exception it raises is raised here.

    Raises
    ------
    IsolatedCallError
        If the child did not answer within ``timeout`` seconds (it is killed) or died
        without answering.
    """
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    receive, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_answer, args=(send, fn, args, kwargs), daemon=True)
    child.start()
    send.close()
    try:
        if not receive.poll(timeout):
            raise IsolatedCallError(f"no answer within {timeout:g} s")
        try:
            status, value = receive.recv()
        except EOFError:
            raise IsolatedCallError("the child process died without an answer") from None
    finally:
        receive.close()
        if child.is_alive():
            child.kill()
        child.join()
    if status == "error":
        raise value
    return value

"""The session's file lock: one writer at a time.

Opening a session for writing takes an exclusive, non-blocking ``fcntl.flock`` on
``session.lock`` for as long as the session is open; a second opener (another process or the
same one) gets :class:`~alpromp.errors.SessionLockedError` naming the holder's pid. The kernel
releases the lock when the holder dies, so a crashed session can be reopened at once.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
from pathlib import Path

from alpromp.errors import SessionLockedError

__all__ = ["LOCK_NAME", "SessionLock"]

LOCK_NAME = "session.lock"


class SessionLock:
    """An exclusive, non-blocking ``flock`` on a session's lock file.

    Parameters
    ----------
    path : Path
        The lock file (created if missing); its folder is the session's.
    """

    def __init__(self, path: Path):
        self.path = path
        self.fd: int | None = None

    def acquire(self) -> None:
        """Take the lock and write this process's pid into the file.

        Raises
        ------
        SessionLockedError
            If another holder has it (naming its pid, where the file tells).
        """
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = ""
            with contextlib.suppress(OSError, ValueError):
                holder = os.pread(fd, 64, 0).decode().strip()
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                who = f" (pid {holder})" if holder else ""
                raise SessionLockedError(
                    f"session {self.path.parent} is already open in another process{who}; "
                    f"close it there first"
                ) from None
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd

    def release(self) -> None:
        """Give the lock back (idempotent)."""
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, 0)
                fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None

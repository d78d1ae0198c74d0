"""The errors and warnings of teaching sessions (:mod:`alpromp.store`, :mod:`alpromp.config`)."""

from __future__ import annotations

__all__ = ["ReplayWarning", "SchemaVersionError", "SessionError", "SessionLockedError"]


class SessionError(RuntimeError):
    """A session cannot be created, opened or used."""


class SessionLockedError(SessionError):
    """The session is already open (for writing) elsewhere."""


class SchemaVersionError(SessionError):
    """The session database has a newer or unknown schema version."""


class ReplayWarning(UserWarning):
    """Replaying the event log did not reproduce a logged proposal."""

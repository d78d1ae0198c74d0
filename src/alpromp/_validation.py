"""Input checks shared by the public API: clear ``ValueError`` messages, never deep numpy errors."""

from __future__ import annotations

import math
import re

import numpy as np

_PI_RE = re.compile(r"^\s*([+-]?)\s*(\d*\.?\d*)\s*\*?\s*pi\s*(?:/\s*(\d+\.?\d*))?\s*$")


def as_finite_array(x: object, name: str, ndim: int | None = None) -> np.ndarray:
    """Convert ``x`` to a float array, checking dimensionality and finiteness.

    Raises
    ------
    ValueError
        If ``x`` is not numeric, has the wrong number of dimensions, or holds NaN or inf.
    """
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array: {exc}") from None
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-dimensional, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def check_times(times: object, n_samples: int, name: str = "times") -> np.ndarray:
    """Validate a time vector of length ``n_samples``: finite and strictly increasing."""
    t = as_finite_array(times, name, ndim=1)
    if t.shape[0] != n_samples:
        raise ValueError(f"{name} has {t.shape[0]} entries but the trajectory has {n_samples}")
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise ValueError(f"{name} must be strictly increasing (at index {i + 1})")
    return t


def check_contexts(
    contexts: object, name: str = "contexts", dim: int | None = 3, dimensions: tuple[str, ...] | None = None
) -> np.ndarray:
    """Validate contexts; returns an array of shape ``(C, dim)`` (a single context is promoted).

    ``dim`` 3 (default): planar ``(x, y, yaw)``; None: contexts of any one dimension ``D``
    (the code that maps them, a context type's, checks ``D``). ``dimensions``: their names, for
    the message (default ``x, y, yaw`` for 3).
    """
    c = as_finite_array(contexts, name)
    if c.ndim == 1:
        c = c[None, :]
    if dim is None:
        if c.ndim != 2 or c.shape[1] < 1:
            raise ValueError(f"{name} must have shape (C, D), got {np.shape(contexts)}")
    elif c.ndim != 2 or c.shape[1] != dim:
        names = dimensions or (("x", "y", "yaw") if dim == 3 else ())
        what = f" for ({', '.join(names)})" if names else ""
        raise ValueError(f"{name} must have shape (C, {dim}){what}, got {np.shape(contexts)}")
    return c


def check_context(context: object, name: str = "context") -> np.ndarray:
    """Validate one planar context; returns a float array of shape ``(3,)`` (a copy)."""
    c = np.array(as_finite_array(context, name), dtype=float)
    if c.shape != (3,):
        raise ValueError(f"{name} must have shape (3,) for (x, y, yaw), got shape {c.shape}")
    return c


def parse_number(text: str) -> float:
    """A float from text, as :func:`float` but refusing digit separators (``0_0.25`` is a typo).

    Raises
    ------
    ValueError
        If ``text`` is not a number or contains ``_``.
    """
    if "_" in text:
        raise ValueError(f"{text!r} is not a number (it contains '_')")
    return float(text)


def parse_angle(text: str) -> float:
    """An angle (radians) from text: a number as :func:`parse_number` reads it, or a multiple of
    pi such as ``pi``, ``-pi``, ``pi/2``, ``2*pi``, ``-0.5pi``.

    Raises
    ------
    ValueError
        If ``text`` is neither.
    """
    try:
        return parse_number(text)
    except ValueError:
        m = _PI_RE.match(text.lower())
        if m is None:
            raise ValueError(f"{text!r} is not a number (nor a multiple of pi such as 'pi/2')") from None
    sign, factor, divisor = m.groups()
    out = (float(factor) if factor else 1.0) * math.pi / float(divisor or 1.0)
    return -out if sign == "-" else out


def _shape(x: object) -> tuple[int, ...] | None:
    try:
        return np.shape(x)
    except (TypeError, ValueError):  # ragged nested lists
        return None


def check_trajectory_order(times: object, poses: object, context: object, where: str) -> None:
    """Refuse one demonstration passed in the order of earlier versions, ``(context, poses,
    times)``, with a ``ValueError`` naming today's ``(times, poses, context)``: a first argument
    of shape ``(3,)`` beside poses of another length, and a last argument of one dimension that
    is not a context. Arguments that cannot be told apart (three samples) pass on to the usual
    checks."""
    t, p, c = _shape(times), _shape(poses), _shape(context)
    other_length = p is not None and len(p) >= 1 and p[0] != 3
    if t == (3,) and other_length and c is not None and len(c) == 1 and c != (3,):
        raise ValueError(
            f"{where} takes (times, poses, context): the first argument has shape (3,) like a "
            f"context and the last shape {c} like times (the order of earlier versions was "
            "(context, poses, times))"
        )


def check_trajectories_order(times: object, poses: object, contexts: object, where: str) -> None:
    """Refuse demonstrations passed in the order of earlier versions, ``(contexts, times,
    poses)``, with a ``ValueError`` naming today's ``(times, poses, contexts)``: a first
    argument of shape ``(N, 3)`` and a last that is not (a list of time vectors, or of
    trajectories)."""
    t, c = _shape(times), _shape(contexts)
    looks_old = t is not None and len(t) == 2 and t[1] == 3
    if looks_old and (c is None or len(c) != 2 or c[1] != 3):
        raise ValueError(
            f"{where} takes (times, poses, contexts): the first argument has shape {t} like the "
            "contexts (the order of earlier versions was (contexts, times, poses))"
        )

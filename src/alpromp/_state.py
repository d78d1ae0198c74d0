"""Serialised state of the estimators: one tree, two encodings (JSON text and binary arrays).

Each estimator's ``to_state()`` returns a tree of dicts, lists, scalars, strings and NumPy
arrays; ``to_dict()`` is that tree made JSON-safe (:func:`json_safe`), and ``from_dict``
accepts either, since it reads every array with ``np.asarray``. The session store keeps a
learner's snapshot as :func:`pack` bytes: the arrays in NumPy's ``.npz`` format, the rest as a
JSON skeleton, which reads back (:func:`unpack`, ``allow_pickle=False``) without parsing text
numbers, so restoring a large learner costs milliseconds instead of seconds. Arrays that are
bitwise equal are stored once (a library's prior covariances are one matrix, or each ProMP's
own covariance), and read back as separate copies.
"""

from __future__ import annotations

import hashlib
import io
import json
from typing import Any

import numpy as np

__all__ = ["json_safe", "pack", "unpack"]

_ARRAY = "__ndarray__"
_SKELETON = "__skeleton__"


def json_safe(tree: Any) -> Any:
    """``tree`` with every array (and NumPy scalar) replaced by plain Python lists and numbers."""
    if isinstance(tree, np.ndarray | np.generic):
        return tree.tolist()
    if isinstance(tree, dict):
        return {k: json_safe(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return [json_safe(v) for v in tree]
    return tree


def pack(tree: Any) -> bytes:
    """Bytes of ``tree``: its arrays as ``.npz`` members (bitwise-equal arrays once), everything
    else as a JSON skeleton."""
    arrays: dict[str, np.ndarray] = {}
    stored: dict[tuple, str] = {}  # (dtype, shape, digest of the bytes) -> member name

    def walk(node: Any) -> Any:
        if isinstance(node, np.ndarray):
            data = node.tobytes()
            identity = (node.dtype.str, node.shape, hashlib.blake2b(data).digest())
            key = stored.get(identity)
            if key is None or arrays[key].tobytes() != data:
                key = stored[identity] = f"a{len(arrays)}"
                arrays[key] = node
            return {_ARRAY: key}
        if isinstance(node, np.generic):
            return node.item()
        if isinstance(node, dict):
            if _ARRAY in node:
                raise ValueError(f"a state may not use the key {_ARRAY!r}")
            return {k: walk(v) for k, v in node.items()}
        if isinstance(node, list | tuple):
            return [walk(v) for v in node]
        return node

    skeleton = json.dumps(walk(tree), allow_nan=True).encode()
    buf = io.BytesIO()
    np.savez(buf, **{_SKELETON: np.frombuffer(skeleton, dtype=np.uint8)}, **arrays)
    return buf.getvalue()


def unpack(blob: bytes) -> Any:
    """Inverse of :func:`pack`.

    Raises
    ------
    ValueError
        If ``blob`` is not a packed state (any damage: truncation, a flipped byte, ...).
    """
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as archive:
            arrays = {k: archive[k] for k in archive.files}
        skeleton = json.loads(arrays.pop(_SKELETON).tobytes().decode())
    except Exception as exc:  # zipfile, zlib, numpy header and JSON errors alike
        raise ValueError(f"not a packed state ({type(exc).__name__}: {exc})") from None

    handed_out: set[str] = set()

    def walk(node: Any) -> Any:
        if isinstance(node, dict):
            if set(node) == {_ARRAY}:
                key = node[_ARRAY]
                array = arrays[key] if key not in handed_out else arrays[key].copy()
                handed_out.add(key)  # a member stored once for equal arrays: one copy each
                return array
            return {k: walk(v) for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v) for v in node]
        return node

    try:
        return walk(skeleton)
    except KeyError as exc:
        raise ValueError(f"not a packed state (missing array {exc})") from None

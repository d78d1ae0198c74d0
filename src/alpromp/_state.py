"""Serialised state of the estimators: one tree, two encodings (JSON text, and a JSON skeleton
with its arrays stored apart by content).

Each estimator's ``to_state()`` returns a tree of dicts, lists, scalars, strings and NumPy
arrays; ``to_dict()`` is that tree made JSON-safe (:func:`json_safe`), and ``from_dict``
accepts either, since it reads every array with ``np.asarray``. The session store keeps a
learner's snapshot as :func:`pack` makes it: a JSON skeleton in which each array is a reference
to its content digest, and the arrays themselves in NumPy's ``.npy`` format, one record per
distinct digest. Arrays that are bitwise equal are stored once (a library's prior covariances
are one matrix, or each ProMP's own covariance), and an array that did not change since the
previous snapshot (every ProMP but the one a demonstration joined) need not be written again.
:func:`resolve` reads them back (``allow_pickle=False``), checking every digest, as separate
copies.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = [
    "array_digest",
    "from_npy",
    "json_safe",
    "pack",
    "read_npy_header",
    "references",
    "resolve",
    "to_npy",
]

_ARRAY = "__ndarray__"


def json_safe(tree: Any) -> Any:
    """``tree`` with every array (and NumPy scalar) replaced by plain Python lists and numbers."""
    if isinstance(tree, np.ndarray | np.generic):
        return tree.tolist()
    if isinstance(tree, dict):
        return {k: json_safe(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return [json_safe(v) for v in tree]
    return tree


def array_digest(array: np.ndarray) -> str:
    """Hex BLAKE2b digest (128 bits) of an array's dtype, shape and bytes."""
    array = np.ascontiguousarray(array)
    h = hashlib.blake2b(f"{array.dtype.str}{array.shape}".encode(), digest_size=16)
    h.update(array.reshape(-1).view(np.uint8))  # the bytes, without a copy
    return h.hexdigest()


def to_npy(array: np.ndarray) -> bytes:
    """The array in NumPy's ``.npy`` format."""
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    return buf.getvalue()


def read_npy_header(stream: Any) -> tuple[tuple[int, ...], np.dtype]:
    """The shape and type an ``.npy`` stream declares, read from its header (version 1 or 2, as
    NumPy writes numeric arrays); the stream is left at the start of the data.

    Raises
    ------
    ValueError
        If the stream does not start with such a header.
    """
    fmt = np.lib.format
    try:
        version = fmt.read_magic(stream)
        read_header = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}[version]
        shape, _, dtype = read_header(stream)
    except (ValueError, KeyError, EOFError, SyntaxError, TypeError):
        raise ValueError("not an .npy array of format version 1 or 2") from None
    return shape, dtype


def from_npy(data: bytes) -> np.ndarray:
    """Inverse of :func:`to_npy`; raises ``ValueError`` for bytes that are not one, and, before
    allocating anything, for a header that declares objects or more data than the bytes hold."""
    stream = io.BytesIO(data)
    shape, dtype = read_npy_header(stream)
    if dtype.hasobject or math.prod(shape) * dtype.itemsize > len(data) - stream.tell():
        raise ValueError("not an .npy array (objects, or a header that declares more data than it holds)")
    try:
        return np.load(io.BytesIO(data), allow_pickle=False)
    except Exception as exc:  # numpy header, pickle refusal and truncation errors alike
        raise ValueError(f"not an .npy array ({type(exc).__name__}: {exc})") from None


def pack(tree: Any) -> tuple[str, dict[str, np.ndarray]]:
    """``tree`` as a JSON skeleton (text) and its arrays by digest (bitwise-equal arrays once).

    Raises
    ------
    ValueError
        If a dict of the tree uses the reserved key ``"__ndarray__"``.
    """
    arrays: dict[str, np.ndarray] = {}

    def walk(node: Any) -> Any:
        if isinstance(node, np.ndarray):
            digest = array_digest(node)
            arrays.setdefault(digest, node)
            return {_ARRAY: digest}
        if isinstance(node, np.generic):
            return node.item()
        if isinstance(node, dict):
            if _ARRAY in node:
                raise ValueError(f"a state may not use the key {_ARRAY!r}")
            return {k: walk(v) for k, v in node.items()}
        if isinstance(node, list | tuple):
            return [walk(v) for v in node]
        return node

    return json.dumps(walk(tree), allow_nan=True), arrays


def references(skeleton: Any) -> set[str]:
    """The digests a (parsed) skeleton refers to."""
    if isinstance(skeleton, dict):
        if set(skeleton) == {_ARRAY}:
            return {skeleton[_ARRAY]}
        return set().union(*map(references, skeleton.values()))
    if isinstance(skeleton, list):
        return set().union(*map(references, skeleton))
    return set()


def resolve(skeleton: Any, stored: Mapping[str, bytes]) -> Any:
    """The tree of a parsed skeleton, its references read from ``stored`` (``.npy`` bytes by
    digest); each reference gets its own copy. A skeleton without references (a JSON-text
    state) comes back as it is.

    Raises
    ------
    ValueError
        If an array is missing, is not ``.npy`` bytes, or does not match its digest.
    """
    loaded: dict[str, np.ndarray] = {}

    def array(digest: str) -> np.ndarray:
        if digest in loaded:
            return loaded[digest].copy()  # a record stored once for equal arrays: one copy each
        if digest not in stored:
            raise ValueError(f"the array {digest} is missing")
        value = from_npy(stored[digest])
        if array_digest(value) != digest:
            raise ValueError(f"the array {digest} is damaged (its digest differs)")
        loaded[digest] = value
        return value

    def walk(node: Any) -> Any:
        if isinstance(node, dict):
            if set(node) == {_ARRAY}:
                return array(node[_ARRAY])
            return {k: walk(v) for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v) for v in node]
        return node

    return walk(skeleton)

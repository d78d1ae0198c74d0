"""alpromp._state: the estimators' state in JSON text, and as a skeleton with arrays by content."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from alpromp._state import array_digest, from_npy, json_safe, pack, references, resolve, to_npy


def round_trip(tree):
    """``tree`` packed, its arrays stored as ``.npy`` bytes, and read back."""
    skeleton, arrays = pack(tree)
    return resolve(json.loads(skeleton), {d: to_npy(a) for d, a in arrays.items()})


def test_pack_round_trips_arrays_exactly_and_keeps_the_rest():
    rng = np.random.default_rng(0)
    tree = {
        "params": {"seed": 3, "name": "x", "none": None, "flag": True, "gamma": 0.01},
        "mats": [rng.normal(size=(4, 4)), rng.normal(size=(0, 7)), rng.normal(size=(3, 5)).T],
        "ints": np.arange(5),
        "bools": np.array([True, False]),
        "scalar": np.array(2.0),
        "nested": [{"v": np.float64(2.5), "w": [1, 2.0, "three"]}],
        "nan": float("nan"),
    }
    back = round_trip(tree)
    assert back["params"] == tree["params"]
    for a, b in zip(back["mats"], tree["mats"], strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    assert back["ints"].dtype == tree["ints"].dtype and np.array_equal(back["ints"], tree["ints"])
    assert back["bools"].dtype == bool and back["bools"].tolist() == [True, False]
    assert back["scalar"].shape == () and back["scalar"] == 2.0
    assert back["nested"] == [{"v": 2.5, "w": [1, 2.0, "three"]}] and np.isnan(back["nan"])
    assert json.loads(json.dumps(json_safe(back), allow_nan=True))["mats"][0] == tree["mats"][0].tolist()
    plain = {"a": [1.0, 2.0], "b": {"c": None}}  # a JSON-text state: nothing to resolve
    assert references(plain) == set() and resolve(plain, {}) == plain


def test_damaged_or_missing_arrays_are_a_value_error():
    skeleton, arrays = pack({"a": np.ones(100), "b": [np.zeros(3)]})
    parsed = json.loads(skeleton)
    stored = {d: to_npy(a) for d, a in arrays.items()}
    (big,) = (d for d, a in arrays.items() if a.size == 100)
    rng = np.random.default_rng(1)
    data = stored[big]
    flipped = bytearray(data)
    flipped[-1] ^= 0x40
    for damaged, match in (
        (bytes(flipped), "damaged"),
        (data[: len(data) // 2], "not an .npy array"),
        (b"", "not an .npy array"),
        (bytes(rng.integers(0, 256, len(data), dtype=np.uint8)), "not an .npy array"),
        (to_npy(np.ones(101)), "damaged"),  # another array under this digest
    ):
        with pytest.raises(ValueError, match=match):
            resolve(parsed, {**stored, big: damaged})
    with pytest.raises(ValueError, match="missing"):
        resolve(parsed, {d: v for d, v in stored.items() if d != big})
    with pytest.raises(ValueError, match="may not use the key"):
        pack({"__ndarray__": 1})
    buf = io.BytesIO()
    np.save(buf, np.array([{"x": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="not an .npy array"):
        from_npy(buf.getvalue())  # pickled objects are refused


def test_equal_arrays_are_stored_once_and_read_back_as_separate_copies():
    """A library's prior covariances are one matrix: stored once, they halve a snapshot."""
    rng = np.random.default_rng(2)
    big = rng.normal(size=(50, 50))
    distinct = [rng.normal(size=(50, 50)) for _ in range(3)]
    tree = {"priors": [big.copy() for _ in range(6)], "covs": distinct, "same_object": [big, big]}
    skeleton, arrays = pack(tree)
    assert len(arrays) == 4  # 6 + 2 equal matrices and 3 others
    assert references(json.loads(skeleton)) == set(arrays) == {array_digest(a) for a in [big, *distinct]}
    back = round_trip(tree)
    restored = [*back["priors"], *back["same_object"]]
    assert all(np.array_equal(a, big) for a in restored)
    assert len({id(a) for a in restored}) == len(restored)  # no aliasing: each its own array
    restored[0][0, 0] = 1e9
    assert restored[1][0, 0] == big[0, 0]
    assert all(np.array_equal(a, b) for a, b in zip(back["covs"], distinct, strict=True))
    # equal bytes of another dtype or shape are different arrays
    back = round_trip({"a": np.zeros(4), "b": np.zeros((2, 2)), "c": np.zeros(4, dtype=np.float32)})
    assert [(v.shape, v.dtype) for v in back.values()] == [
        ((4,), "float64"),
        ((2, 2), "float64"),
        ((4,), "float32"),
    ]
    assert len({array_digest(np.zeros(4)), array_digest(np.zeros((2, 2))), array_digest(np.zeros(2))}) == 3

"""alpromp._state: the estimators' state in JSON text and in binary arrays."""

from __future__ import annotations

import json

import numpy as np
import pytest

from alpromp._state import json_safe, pack, unpack


def test_pack_round_trips_arrays_exactly_and_keeps_the_rest():
    rng = np.random.default_rng(0)
    tree = {
        "params": {"seed": 3, "name": "x", "none": None, "flag": True, "gamma": 0.01},
        "mats": [rng.normal(size=(4, 4)), rng.normal(size=(0, 7))],
        "ints": np.arange(5),
        "bools": np.array([True, False]),
        "nested": [{"v": np.float64(2.5), "w": [1, 2.0, "three"]}],
        "nan": float("nan"),
    }
    back = unpack(pack(tree))
    assert back["params"] == tree["params"]
    for a, b in zip(back["mats"], tree["mats"], strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    assert back["ints"].dtype == tree["ints"].dtype and np.array_equal(back["ints"], tree["ints"])
    assert back["bools"].dtype == bool and back["bools"].tolist() == [True, False]
    assert back["nested"] == [{"v": 2.5, "w": [1, 2.0, "three"]}] and np.isnan(back["nan"])
    assert json.loads(json.dumps(json_safe(back), allow_nan=True))["mats"][0] == tree["mats"][0].tolist()


def test_damaged_packs_are_a_value_error():
    blob = pack({"a": np.ones(100)})
    rng = np.random.default_rng(1)
    for damaged in (
        blob[: len(blob) // 2],
        b"",
        b"not a zip",
        bytes(rng.integers(0, 256, len(blob), dtype=np.uint8)),
    ):
        with pytest.raises(ValueError, match="not a packed state"):
            unpack(damaged)
    with pytest.raises(ValueError, match="may not use the key"):
        pack({"__ndarray__": 1})


def test_equal_arrays_are_stored_once_and_read_back_as_separate_copies():
    """A library's prior covariances are one matrix: stored once, they halve a snapshot."""
    rng = np.random.default_rng(2)
    big = rng.normal(size=(50, 50))
    distinct = [rng.normal(size=(50, 50)) for _ in range(3)]
    tree = {"priors": [big.copy() for _ in range(6)], "covs": distinct, "same_object": [big, big]}
    blob = pack(tree)
    assert len(blob) < 6 * big.nbytes  # 6 + 2 equal matrices and 3 others: 4 members, not 11
    back = unpack(blob)
    restored = [*back["priors"], *back["same_object"]]
    assert all(np.array_equal(a, big) for a in restored)
    assert len({id(a) for a in restored}) == len(restored)  # no aliasing: each its own array
    restored[0][0, 0] = 1e9
    assert restored[1][0, 0] == big[0, 0]
    assert all(np.array_equal(a, b) for a, b in zip(back["covs"], distinct, strict=True))
    # equal values of another dtype or shape are different arrays
    back = unpack(pack({"a": np.zeros(4), "b": np.zeros((2, 2)), "c": np.zeros(4, dtype=np.float32)}))
    assert [(v.shape, v.dtype) for v in back.values()] == [
        ((4,), "float64"),
        ((2, 2), "float64"),
        ((4,), "float32"),
    ]

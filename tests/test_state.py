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

"""Tests of alpromp.formats: round trips of every format and validation of bad files."""

from __future__ import annotations

import json
import math
import zipfile
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest

from alpromp import formats as F
from alpromp.formats import DemoFormatError, Demonstration


def make_demo(seed: int = 0, n: int = 12, context: bool = True) -> Demonstration:
    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(0.01, 0.1, n))
    poses = np.empty((n, 7))
    # a plausible motion: a random walk of centimetre steps from a random start
    poses[:, :3] = rng.normal(scale=0.3, size=3) + np.cumsum(rng.normal(scale=0.01, size=(n, 3)), axis=0)
    q = rng.normal(size=(n, 4))
    poses[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    ctx = np.array([0.5, -0.1, rng.uniform(-math.pi, math.pi)]) if context else None
    return Demonstration(times, poses, ctx, {"operator": "alice", "trial": seed})


# ------------------------------------------------------------------------------ round trips


@pytest.mark.parametrize("quat_order", F.QUAT_ORDERS)
def test_csv_round_trip(tmp_path, quat_order):
    d = make_demo()
    path = F.write_csv(tmp_path / "d.csv", d, quat_order=quat_order)
    header = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")][0]
    assert header == ",".join(F._CSV_COLUMNS[quat_order])
    back = F.read_csv(path)
    assert back.equals(d)
    np.testing.assert_array_equal(back.poses, d.poses)  # exact


def test_csv_without_context_or_metadata(tmp_path):
    d = make_demo(context=False)
    d.metadata = {}
    back = F.read_csv(F.write_csv(tmp_path / "d.csv", d))
    assert back.context is None and back.metadata == {}
    assert back.equals(d)


def test_csv_xyzw_file_is_converted_to_wxyz(tmp_path):
    path = tmp_path / "ros.csv"
    path.write_text("# context: 0.5,0.0,0.0\nt,x,y,z,qx,qy,qz,qw\n0,1,2,3,0,0,0,1\n1,1,2,3,1,0,0,0\n")
    d = F.read_csv(path)
    np.testing.assert_array_equal(d.poses[0], [1, 2, 3, 1, 0, 0, 0])
    np.testing.assert_array_equal(d.poses[1], [1, 2, 3, 0, 1, 0, 0])


def test_csv_column_order_from_header(tmp_path):
    path = tmp_path / "perm.csv"
    path.write_text("qw,qx,qy,qz,time,z,y,x\n1,0,0,0,0,3,2,1\n1,0,0,0,1,3,2,1\n")
    d = F.read_csv(path)
    np.testing.assert_array_equal(d.times, [0, 1])
    np.testing.assert_array_equal(d.poses[0], [1, 2, 3, 1, 0, 0, 0])


def test_csv_headerless_needs_quat_order(tmp_path):
    path = tmp_path / "raw.csv"
    path.write_text("0,1,2,3,0,0,0,1\n1,1,2,3,0,0,0,1\n")
    with pytest.raises(DemoFormatError, match="ambiguous"):
        F.read_csv(path)
    d = F.read_csv(path, quat_order="xyzw")
    np.testing.assert_array_equal(d.poses[0], [1, 2, 3, 1, 0, 0, 0])


def test_csv_header_conflicting_quat_order(tmp_path):
    path = F.write_csv(tmp_path / "d.csv", make_demo(), quat_order="xyzw")
    with pytest.raises(DemoFormatError, match="xyzw.*quat_order=wxyz"):
        F.read_csv(path, quat_order="wxyz")
    F.read_csv(path, quat_order="xyzw")


@pytest.mark.parametrize("quat_order", F.QUAT_ORDERS)
def test_npz_round_trip_single_and_many(tmp_path, quat_order):
    d = make_demo()
    path = F.write_npz(tmp_path / "one.npz", d, quat_order=quat_order)
    with np.load(path) as archive:  # one layout: a single demonstration is a sequence of one
        assert sorted(archive.files) == [
            "demo_0000/context",
            "demo_0000/metadata",
            "demo_0000/poses",
            "demo_0000/quat_order",
            "demo_0000/times",
            "format_version",
        ]
        assert str(archive["demo_0000/quat_order"]) == quat_order
    (back,) = F.read_npz(path)
    assert back.equals(d)
    demos = [make_demo(i) for i in range(3)]
    demos[1].context = None
    back = F.read_npz(F.write_npz(tmp_path / "many.npz", demos, quat_order=quat_order))
    assert len(back) == 3 and all(a.equals(b) for a, b in zip(back, demos, strict=True))


@pytest.mark.parametrize("quat_order", F.QUAT_ORDERS)
def test_npz_flat_layout_of_earlier_versions_is_still_read(tmp_path, quat_order):
    """Earlier versions wrote one demonstration without the ``demo_0000/`` prefix; such files
    (in users' folders, added to sessions) still read, quaternion order and all."""
    d = make_demo()
    path = tmp_path / "old.npz"
    np.savez(
        path,
        times=d.times,
        poses=F._from_wxyz(d.poses, quat_order),
        quat_order=np.array(quat_order),
        context=d.context,
        metadata=np.array(json.dumps(d.metadata)),
    )
    (back,) = F.read_npz(path)
    assert back.equals(d)
    assert F.read_demo(path).equals(back)
    assert F.read_infeasible_contexts(path).shape == (0, 3)


@pytest.mark.parametrize("quat_order", F.QUAT_ORDERS)
def test_hdf5_round_trip_and_layout(tmp_path, quat_order):
    demos = [make_demo(i) for i in range(3)]
    demos[2].context = None
    path = F.write_hdf5(tmp_path / "d.h5", demos, quat_order=quat_order, infeasible_contexts=[[1, 2, 0]])
    with h5py.File(path, "r") as f:
        assert sorted(f) == ["demo_0000", "demo_0001", "demo_0002", "infeasible_contexts"]
        np.testing.assert_array_equal(f["infeasible_contexts"][()], [[1.0, 2.0, 0.0]])
        g = f["demo_0001"]
        assert g["time"].shape == (12,) and g["poses"].shape == (12, 7)
        assert g["poses"].attrs["quat_order"] == quat_order
        np.testing.assert_array_equal(g.attrs["context"], demos[1].context)
        assert json.loads(g.attrs["metadata"]) == demos[1].metadata
        assert "context" not in f["demo_0002"].attrs
        assert f.attrs["format"] == "alpromp-demos"
    back = F.read_hdf5(path)
    assert all(a.equals(b) for a, b in zip(back, demos, strict=True))


def test_hdf5_foreign_layout_under_data_group(tmp_path):
    path = tmp_path / "foreign.hdf5"
    d = make_demo()
    with h5py.File(path, "w") as f:
        g = f.create_group("data/demo_0")
        g["time"] = d.times
        g["poses"] = F._from_wxyz(d.poses, "xyzw")
    with pytest.raises(DemoFormatError, match="quaternion order is not recorded"):
        F.read_hdf5(path)
    (back,) = F.read_hdf5(path, quat_order="xyzw")
    np.testing.assert_allclose(back.poses, d.poses)


@pytest.mark.parametrize("quat_order", F.QUAT_ORDERS)
@pytest.mark.parametrize("fmt", ["csv", "npz", "hdf5"])
def test_export_then_import_keeps_everything(tmp_path, fmt, quat_order):
    """Every format: times and poses exactly, contexts (one unknown), metadata (one empty) and
    the infeasible labels, in order."""
    demos = [make_demo(i) for i in range(3)]
    demos[1].context = None
    demos[2].metadata = {}
    infeasible = np.array([[0.4, 0.0, 1.0], [0.7, -0.2, -math.pi]])
    out = tmp_path / {"csv": "dir", "npz": "d.npz", "hdf5": "d.h5"}[fmt]
    F.write_demos(out, demos, fmt=fmt, quat_order=quat_order, infeasible_contexts=infeasible)
    back = F.read_demos(out)
    assert len(back) == 3 and all(a.equals(b) for a, b in zip(back, demos, strict=True))
    if quat_order == "wxyz":  # no conversion: bit for bit
        assert all(np.array_equal(a.poses, b.poses) for a, b in zip(back, demos, strict=True))
    assert back[1].context is None and back[2].metadata == {}
    np.testing.assert_array_equal(F.read_infeasible_contexts(out), infeasible)


def teacher_like(seed: int = 0) -> Demonstration:
    """A demonstration with the simulated teacher's fields (no outcome: that is never written)."""
    d = make_demo(seed)
    d.joint_positions = np.random.default_rng(seed).normal(size=(d.n_samples, 7))
    d.grasp_family = "side"
    return d


@pytest.mark.parametrize("fmt", ["npz", "hdf5"])
def test_joint_positions_and_grasp_family_round_trip(tmp_path, fmt):
    demos = [teacher_like(0), make_demo(1)]
    out = tmp_path / {"npz": "d.npz", "hdf5": "d.h5"}[fmt]
    F.write_demos(out, demos)
    back = F.read_demos(out)
    np.testing.assert_array_equal(back[0].joint_positions, demos[0].joint_positions)
    assert back[0].grasp_family == "side" and back[0].equals(demos[0])
    assert back[1].joint_positions is None and back[1].grasp_family is None


def test_csv_keeps_no_simulator_fields(tmp_path):
    d = teacher_like()
    back = F.read_csv(F.write_csv(tmp_path / "d.csv", d))
    assert back.joint_positions is None and back.grasp_family is None
    assert not back.equals(d)  # equals compares them
    back.joint_positions, back.grasp_family = d.joint_positions, d.grasp_family
    assert back.equals(d)


def test_bad_joint_positions_in_a_file(tmp_path):
    d = make_demo()
    path = tmp_path / "bad.npz"
    arrays = {f"demo_0000/{k}": v for k, v in (("times", d.times), ("poses", d.poses))}
    arrays["demo_0000/quat_order"] = np.array("wxyz")
    np.savez(path, **arrays, **{"demo_0000/joint_positions": np.zeros((d.n_samples - 1, 7))})
    with pytest.raises(DemoFormatError, match=r"bad\.npz, demo_0000: joint positions must have shape \(12,"):
        F.read_npz(path)
    q = np.zeros((d.n_samples, 7))
    q[2, 3] = np.nan
    np.savez(path, **arrays, **{"demo_0000/joint_positions": q})
    with pytest.raises(DemoFormatError, match="joint positions have non-finite values"):
        F.read_npz(path)


def test_hdf5_extra_file_attributes(tmp_path):
    path = F.write_hdf5(tmp_path / "d.h5", [make_demo()], attrs={"producer": "a test", "n": 3})
    with h5py.File(path, "r") as f:
        assert f.attrs["producer"] == "a test" and f.attrs["n"] == 3
    assert len(F.read_hdf5(path)) == 1
    with pytest.raises(ValueError, match="layout's own attributes"):
        F.write_hdf5(tmp_path / "e.h5", [make_demo()], attrs={"infeasible_contexts": np.zeros((1, 3))})


def test_written_names_sort_in_written_order():
    """Readers take demonstrations in name order: beyond 10 000 the names get more digits."""
    names = [name for name, _ in F._named_demos([make_demo(n=2)] * 10_001)]
    assert names[:2] == ["demo_00000", "demo_00001"] and sorted(names) == names
    assert [name for name, _ in F._named_demos(make_demo())] == ["demo_0000"]


def test_read_demo_requires_exactly_one(tmp_path):
    path = F.write_npz(tmp_path / "m.npz", [make_demo(0), make_demo(1)])
    with pytest.raises(DemoFormatError, match="expected one demonstration, found 2"):
        F.read_demo(path)


def test_small_quaternion_drift_is_renormalised(tmp_path):
    d = make_demo()
    d.poses[3, 3:] *= 1.005
    back = F.read_csv(F.write_csv(tmp_path / "d.csv", d))
    np.testing.assert_allclose(np.linalg.norm(back.poses[:, 3:], axis=1), 1.0, atol=1e-12)


def test_yaw_is_wrapped():
    ctx = F.parse_context("0.1, 0.2, 4.0")
    assert -math.pi <= ctx[2] < math.pi
    np.testing.assert_allclose(ctx[2], 4.0 - 2 * math.pi)
    assert F.parse_context([0, 0, math.pi])[2] == -math.pi


# -------------------------------------------------------------------------------- bad files

GOOD_ROWS = ["0.0,0.4,0.0,0.5,1,0,0,0", "0.1,0.41,0.0,0.5,1,0,0,0", "0.2,0.42,0.0,0.5,1,0,0,0"]
HEADER = "t,x,y,z,qw,qx,qy,qz"


def _csv(tmp_path, rows, header=HEADER, name="bad.csv"):
    path = tmp_path / name
    path.write_text("\n".join(([header] if header else []) + rows) + "\n")
    return path


@pytest.mark.parametrize(
    "rows, pattern",
    [
        ([GOOD_ROWS[0], "0.1,0.41,0.0,0.5,1,0,0"], r"bad\.csv, line 3: expected 8 columns, got 7"),
        ([GOOD_ROWS[0], "0.1,abc,0.0,0.5,1,0,0,0"], r"line 3, column 2: not a number"),
        ([GOOD_ROWS[0], "0.1,nan,0.0,0.5,1,0,0,0"], r"line 3: non-finite value in column x"),
        ([GOOD_ROWS[0], "inf,0.4,0.0,0.5,1,0,0,0"], r"line 3: the time is not a finite number"),
        (
            [GOOD_ROWS[0], GOOD_ROWS[1], "0.1,0.4,0.0,0.5,1,0,0,0"],
            r"line 4: the time is not greater than the previous sample's",
        ),
        ([GOOD_ROWS[1], GOOD_ROWS[0]], r"line 3: the time is not greater than the previous sample's"),
        ([GOOD_ROWS[0], "0.1,0.4,0.0,0.5,0,0,0,0"], r"line 3: zero quaternion"),
        ([GOOD_ROWS[0], "0.1,0.4,0.0,0.5,1.5,0,0,0"], "line 3: the quaternion is not a unit quaternion"),
        ([GOOD_ROWS[0]], r"bad\.csv: too few samples: 1 \(at least 2 required\)"),
        ([], r"bad\.csv: too few samples: 0"),
    ],
)
def test_bad_csv_rows(tmp_path, rows, pattern):
    with pytest.raises(DemoFormatError, match=pattern):
        F.read_csv(_csv(tmp_path, rows))


def test_bad_csv_headers_and_comments(tmp_path):
    with pytest.raises(DemoFormatError, match=r"line 1: header has 7 columns"):
        F.read_csv(_csv(tmp_path, GOOD_ROWS, header="t,x,y,z,qw,qx,qy"))
    with pytest.raises(DemoFormatError, match=r"unknown names in column 4"):
        F.read_csv(_csv(tmp_path, GOOD_ROWS, header="t,x,y,foo,qw,qx,qy,qz"))
    with pytest.raises(DemoFormatError, match=r"quaternion columns must appear"):
        F.read_csv(_csv(tmp_path, GOOD_ROWS, header="t,x,y,z,qx,qw,qy,qz"))
    path = tmp_path / "ctx.csv"
    path.write_text("# context: 1,2\n" + HEADER + "\n" + "\n".join(GOOD_ROWS))
    with pytest.raises(DemoFormatError, match=r"ctx\.csv, line 1.*3 values"):
        F.read_csv(path)
    path.write_text("# metadata: {oops\n" + HEADER + "\n" + "\n".join(GOOD_ROWS))
    with pytest.raises(DemoFormatError, match=r"line 1: metadata is not valid JSON"):
        F.read_csv(path)


@pytest.mark.parametrize(
    "reader, name, pattern",
    [
        (F.read_csv, "junk.csv", "not a UTF-8"),
        (F.read_npz, "junk.npz", "not a readable .npz"),
        (F.read_hdf5, "junk.h5", "not a readable HDF5"),
    ],
)
def test_missing_and_unreadable_files(tmp_path, reader, name, pattern):
    with pytest.raises(DemoFormatError, match=rf"missing{name}: no such file"):
        reader(tmp_path / f"missing{name}")
    (tmp_path / name).write_bytes(b"\xff\xfe\x00\x81 not a demonstration file")
    with pytest.raises(DemoFormatError, match=pattern):
        reader(tmp_path / name)


def test_min_length_configurable(tmp_path):
    path = _csv(tmp_path, GOOD_ROWS)
    with pytest.raises(DemoFormatError, match="at least 5 required"):
        F.read_csv(path, min_length=5)


def test_bad_npz(tmp_path):
    d = make_demo()
    path = tmp_path / "bad.npz"
    np.savez(path, times=d.times, poses=d.poses[:, :6], quat_order="wxyz")
    with pytest.raises(DemoFormatError, match=r"bad\.npz: poses must have shape \(T, 7\)"):
        F.read_npz(path)
    np.savez(path, times=d.times, poses=d.poses)
    with pytest.raises(DemoFormatError, match="quaternion order is not recorded"):
        F.read_npz(path)
    t = d.times.copy()
    t[5] = t[4]
    np.savez(
        path,
        **{
            "demo_0000/times": d.times,
            "demo_0000/poses": d.poses,
            "demo_0001/times": t,
            "demo_0001/poses": d.poses,
        },
        **{"demo_0000/quat_order": "wxyz", "demo_0001/quat_order": "wxyz"},
    )
    with pytest.raises(DemoFormatError, match=r"bad\.npz, demo_0001, sample 5: the time"):
        F.read_npz(path)
    np.savez(path, something=np.zeros(3))
    with pytest.raises(DemoFormatError, match="no demonstrations found"):
        F.read_npz(path)


def test_bad_hdf5(tmp_path):
    d = make_demo()
    path = tmp_path / "bad.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("demo_0000")
        g["time"] = d.times
        poses = d.poses.copy()
        poses[2, 3:] = [2, 0, 0, 0]
        g["poses"] = poses
        g["poses"].attrs["quat_order"] = "wxyz"
    with pytest.raises(DemoFormatError, match=r"bad\.h5, group /demo_0000, sample 2: the quaternion"):
        F.read_hdf5(path)
    with h5py.File(path, "w") as f:
        f["x"] = np.zeros(3)
    with pytest.raises(DemoFormatError, match="no demonstration groups"):
        F.read_hdf5(path)


def test_unknown_extension(tmp_path):
    with pytest.raises(DemoFormatError, match="unknown demonstration file type '.mat'"):
        F.read_demos(tmp_path / "x.mat")  # (.bag is a ROS bag: tests/test_rosbag.py)


def test_demonstration_from_any_duck_typing():
    class Obj:
        times = np.arange(3.0)
        poses = np.tile([0, 0, 0, 1.0, 0, 0, 0], (3, 1))
        context = np.zeros(3)

    d = Demonstration.from_any(Obj())
    assert d.n_samples == 3 and d.metadata == {}
    with pytest.raises(TypeError):
        Demonstration.from_any(object())


def test_truncated_complex_far_and_malformed_files_get_clear_errors(tmp_path):
    """Each of these went through or ended in a bare traceback."""
    d = make_demo()
    good = tmp_path / "good.npz"
    F.write_npz(good, d)
    data = good.read_bytes()
    for name, cut in (("head.npz", len(data) // 2), ("tail.npz", len(data) - 30)):
        (tmp_path / name).write_bytes(data[:cut])
        with pytest.raises(DemoFormatError, match=name.replace(".", r"\.") + ".*truncated or corrupt"):
            F.read_npz(tmp_path / name)
    np.savez(tmp_path / "complex.npz", times=d.times, poses=d.poses + 1e-3j, quat_order="wxyz")
    with pytest.raises(DemoFormatError, match="poses are complex numbers"):
        F.read_npz(tmp_path / "complex.npz")
    far = d.poses.copy()
    far[3, 1] = 1e200
    with pytest.raises(DemoFormatError, match=r"sample 3: the position is more than 100 m .*metres"):
        F.validate_demonstration(d.times, far, source="far")
    F.write_hdf5(tmp_path / "arr.h5", [d])
    with h5py.File(tmp_path / "arr.h5", "a") as f:
        f["demo_0000/poses"].attrs["quat_order"] = np.array([b"wxyz", b"xyzw"])
    with pytest.raises(DemoFormatError, match=r"quat_order must be one string, got an array of shape \(2,\)"):
        F.read_hdf5(tmp_path / "arr.h5")


def test_numbers_with_digit_separators_are_refused():
    with pytest.raises(DemoFormatError, match="cannot parse context"):
        F.parse_context("0_0.25, 0, 0")
    with pytest.raises(ValueError, match="'_'"):
        F.parse_number("1_000")
    assert F.parse_number("1e-2") == 0.01


def test_oversized_recordings_are_refused_early(tmp_path, monkeypatch):
    """A 1e6-row CSV took ~1 GB before any check; reading now stops at MAX_SAMPLES
    rows, reading line by line (shown with a smaller limit, to keep the test fast)."""
    import tracemalloc

    from alpromp import demonstration

    monkeypatch.setattr(F, "MAX_SAMPLES", 2_000)  # the readers' limit
    monkeypatch.setattr(demonstration, "MAX_SAMPLES", 2_000)  # validate_demonstration's
    path = tmp_path / "long.csv"
    with open(path, "w") as f:
        f.write("t,x,y,z,qw,qx,qy,qz\n")
        f.writelines(f"{i * 1e-3:.3f},0.5,0.1,0.3,1,0,0,0\n" for i in range(200_000))
    tracemalloc.start()
    with pytest.raises(DemoFormatError, match="more than 2000 samples"):
        F.read_csv(path)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < path.stat().st_size / 4  # 2000 rows in memory, not the file's 200 000
    d = make_demo(n=2_001)
    with pytest.raises(DemoFormatError, match="cut the recording first"):
        F.validate_demonstration(d.times, d.poses)
    monkeypatch.setattr(F, "MAX_FILE_BYTES", 1000)
    with pytest.raises(DemoFormatError, match="larger than a demonstration file may be"):
        F.read_demos(path)


@pytest.mark.parametrize("fmt", ["npz", "hdf5", "csv"])
def test_infeasible_labels_round_trip_through_every_export(tmp_path, fmt):
    """All three writers stored the infeasible contexts and nothing read them back."""
    demos = [make_demo(0), make_demo(1)]
    infeasible = np.array([[0.6, 0.1, 0.5], [0.45, -0.2, -3.0]])
    out = tmp_path / {"npz": "all.npz", "hdf5": "all.h5", "csv": "all"}[fmt]
    F.write_demos(out, demos, fmt=fmt, infeasible_contexts=infeasible)
    np.testing.assert_array_equal(F.read_infeasible_contexts(out), infeasible)
    assert len(F.read_demos(out)) == 2
    F.write_demos(tmp_path / "none" / out.name, demos, fmt=fmt)
    assert F.read_infeasible_contexts(tmp_path / "none" / out.name).shape == (0, 3)
    if fmt == "csv":
        (out / "infeasible.csv").write_text("x,y,yaw\n0.6,0.1\n")
        with pytest.raises(DemoFormatError, match="infeasible.csv, row 1"):
            F.read_infeasible_contexts(out)


def test_hdf5_holds_thousands_of_infeasible_labels_and_reads_the_earlier_attribute(tmp_path):
    """A file attribute holds at most 64 KiB (about 2 700 contexts): the labels are a dataset now;
    files of the earlier layout, with the attribute, are still read."""
    import h5py

    rng = np.random.default_rng(0)
    many = rng.uniform([0.4, -0.2, -3.0], [0.8, 0.2, 3.0], size=(5000, 3))
    path = F.write_hdf5(tmp_path / "many.h5", [make_demo()], infeasible_contexts=many)
    np.testing.assert_array_equal(F.read_infeasible_contexts(path), many)
    assert len(F.read_demos(path)) == 1  # the dataset is not taken for a demonstration
    earlier = F.write_hdf5(tmp_path / "earlier.h5", [make_demo()])
    with h5py.File(earlier, "a") as f:
        f.attrs["infeasible_contexts"] = many[:3]
    np.testing.assert_array_equal(F.read_infeasible_contexts(earlier), many[:3])


# ------------------------------------------------------------- hostile files (review round 2)


def hdf5_demo_file(path, demo=None, **replace):
    """An HDF5 file in the package layout whose datasets ``replace`` names are made by the given
    callables ``make(group, name)`` instead (external links, virtual datasets, ...)."""
    demo = demo or make_demo()
    with h5py.File(path, "w") as f:
        g = f.create_group("demo_0000")
        arrays = {"time": demo.times, "poses": demo.poses}
        for name, data in arrays.items():
            if name in replace:
                replace[name](g, name, data)
            else:
                g.create_dataset(name, data=data)
        g["poses"].attrs["quat_order"] = "wxyz"
        g.attrs["context"] = demo.context
    return path


@pytest.fixture
def secret(tmp_path):
    """A file the reader must never read: bytes that, read as floats, are far positions."""
    path = tmp_path / "secret.bin"
    path.write_bytes(np.full(12 * 8, 1e6).tobytes())
    return path


def test_hdf5_reads_no_other_file(tmp_path, secret):
    """External storage, external links, virtual datasets and soft links out of the group would
    read another file of the machine (and the error quoted its bytes): all are refused, naming
    the dataset, and no message carries a value the file holds."""
    good = tmp_path / "good.h5"
    hdf5_demo_file(good)
    n = make_demo().n_samples

    def external_storage(g, name, data):
        g.create_dataset(name, shape=(n,), dtype="<f8", external=[(str(secret), 0, n * 8)])

    def external_link(g, name, data):
        g[name] = h5py.ExternalLink(str(good), "/demo_0000/time")

    def virtual(g, name, data):
        layout = h5py.VirtualLayout(shape=(n,), dtype="<f8")
        layout[:] = h5py.VirtualSource(str(good), "/demo_0000/time", shape=(n,))
        g.create_virtual_dataset(name, layout)

    def soft_out(g, name, data):
        g.file.create_dataset("elsewhere", data=data)
        g[name] = h5py.SoftLink("/elsewhere")

    def chunked(g, name, data):
        g.create_dataset(name, data=data, chunks=True, compression="gzip")

    def never_written(g, name, data):
        g.create_dataset(name, shape=data.shape, dtype="<f8")

    cases = {
        external_storage: "external files",
        external_link: "external link",
        virtual: "virtual dataset",
        soft_out: "soft link out of its group",
        chunked: "chunked",
        never_written: "never written",
    }
    for make, problem in cases.items():
        path = hdf5_demo_file(tmp_path / f"{make.__name__}.h5", time=make)
        with pytest.raises(DemoFormatError, match=f"'time'.*{problem}") as err:
            F.read_hdf5(path)
        assert "1e+06" not in str(err.value) and "1000000" not in str(err.value)
    # a soft link inside the group is the group's own data
    inside = hdf5_demo_file(tmp_path / "inside.h5", time=lambda g, name, data: None)
    with h5py.File(inside, "a") as f:
        f["demo_0000/t0"] = make_demo().times
        f["demo_0000/time"] = h5py.SoftLink("t0")
    np.testing.assert_array_equal(F.read_hdf5(inside)[0].times, make_demo().times)
    # a whole demonstration group linked from another file is refused too
    with h5py.File(tmp_path / "linked.h5", "w") as f:
        f["demo_0000"] = h5py.ExternalLink(str(good), "/demo_0000")
    with pytest.raises(DemoFormatError, match="external link"):
        F.read_hdf5(tmp_path / "linked.h5")


def test_positions_far_away_are_reported_without_their_values(tmp_path):
    d = make_demo()
    d.poses[3, :3] = [123456.0, 7.0, 8.0]
    path = tmp_path / "far.csv"
    F.write_csv(path, Demonstration(d.times, d.poses, d.context, {}))
    with pytest.raises(DemoFormatError, match="line 6: the position is more than 100 m") as err:
        F.read_csv(path)
    assert "123456" not in str(err.value)


def npz_bomb(path, rows: int, *, declared_rows: int | None = None):
    """An ``.npz`` whose ``demo_0000/poses`` declares ``declared_rows`` x 7 floats and holds
    ``rows`` rows of zeros, written in chunks (the whole array is never in memory here)."""
    fmt = np.lib.format
    header = {"descr": "<f8", "fortran_order": False, "shape": (declared_rows or rows, 7)}
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("demo_0000/times.npy", "w") as m:
            np.save(m, np.linspace(0, 1, 10))
        with zf.open("demo_0000/poses.npy", "w", force_zip64=True) as m:
            fmt.write_array_header_1_0(m, header)
            chunk = bytes(8 * 7 * 100_000)
            for start in range(0, rows, 100_000):
                m.write(chunk[: 8 * 7 * min(100_000, rows - start)])
    return path


def hdf5_bomb(path, rows: int):
    """An HDF5 file of a few KB whose datasets declare ``rows`` samples and were never written."""
    with h5py.File(path, "w") as f:
        g = f.create_group("demo_0000")
        g.create_dataset("time", shape=(rows,), dtype="<f8")
        g.create_dataset("poses", shape=(rows, 7), dtype="<f8").attrs["quat_order"] = "wxyz"
    return path


def test_declared_sizes_are_checked_before_any_array_is_read(tmp_path):
    """A 0.6 MB NPZ or a 7 KB HDF5 file declaring 10 M samples took 1.2 GB to refuse: the
    declared shapes are checked first, so refusing them allocates almost nothing."""
    import tracemalloc

    bombs = {
        npz_bomb(tmp_path / "bomb.npz", 10_000_000): "unpacks to more than 256 MiB",
        npz_bomb(tmp_path / "rows.npz", 300_000): "beyond the limits",
        npz_bomb(tmp_path / "forged.npz", 10, declared_rows=10**12): "beyond the limits",
        hdf5_bomb(tmp_path / "bomb.h5", 10_000_000): "beyond the limits",
    }
    assert (tmp_path / "bomb.npz").stat().st_size < 2**20 and (tmp_path / "bomb.h5").stat().st_size < 2**14
    for path, problem in bombs.items():
        tracemalloc.start()
        try:
            with pytest.raises(DemoFormatError, match=problem):
                F.read_demos(path)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < 8 * 2**20, (path.name, peak)
    # an .npy header that claims more than its member holds (the 50.9 TiB header of the review)
    npz_bomb(tmp_path / "short.npz", 10, declared_rows=100)
    with pytest.raises(DemoFormatError, match="declares more data than it holds"):
        F.read_demos(tmp_path / "short.npz")
    # a bare .npy file named .npz is refused without being loaded
    with open(tmp_path / "bare.npz", "wb") as m:
        np.lib.format.write_array_header_1_0(m, {"descr": "<f8", "fortran_order": False, "shape": (2**40, 7)})
    with pytest.raises(DemoFormatError, match="bare.npz: not a readable .npz archive"):
        F.read_demos(tmp_path / "bare.npz")


def test_read_demo_counts_before_reading(tmp_path):
    """A file for one demonstration that holds two is refused before either is read."""
    path = F.write_hdf5(tmp_path / "two.h5", [make_demo(0), make_demo(1)])
    with h5py.File(path, "a") as f:  # the second one would fail validation if it were read
        del f["demo_0001/time"]
    with pytest.raises(DemoFormatError, match="expected one demonstration, found 2"):
        F.read_demo(path)


def test_deeply_nested_metadata_is_a_clear_error(tmp_path):
    path = F.write_csv(tmp_path / "deep.csv", Demonstration(make_demo().times, make_demo().poses, None, {}))
    lines = path.read_text().splitlines()
    for depth, problem in ((100_000, "nested deeper than 32"), (40, "nested deeper than 32")):
        path.write_text("\n".join([f'# metadata: {{"a": {"[" * depth}{"]" * depth}}}', *lines]) + "\n")
        with pytest.raises(DemoFormatError, match=f"deep.csv, line 1: metadata is {problem}"):
            F.read_csv(path)
    too_deep: dict = {}
    node = too_deep
    for _ in range(40):
        node["a"] = node = {}
    with pytest.raises(DemoFormatError, match="nested deeper"):
        F.validate_demonstration(make_demo().times, make_demo().poses, metadata=too_deep)


@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_only_regular_files_are_read(tmp_path, kind):
    """A FIFO would block the read forever (with the session's lock held): refused at once."""
    import os

    if kind == "fifo":
        path = tmp_path / "demo.csv"
        os.mkfifo(path)
    elif kind == "device":
        path = Path("/dev/zero")
    else:
        path = tmp_path / "demo.h5"
        path.mkdir()
    message = refusal_without_blocking(
        lambda: F.read_demos(path, fmt="csv" if kind != "folder" else "hdf5"), path
    )
    assert "not a regular file" in message, message


def refusal_without_blocking(read: Callable[[], object], path: Path) -> str:
    """The message of the :class:`DemoFormatError` that ``read()`` raises, within 10 s; a read
    still blocked then (on a FIFO) is unblocked and the test fails."""
    import threading

    errors: list[Exception] = []

    def attempt() -> None:
        try:
            read()
        except DemoFormatError as exc:
            errors.append(exc)

    reader = threading.Thread(target=attempt, daemon=True)
    reader.start()
    reader.join(timeout=10)
    if reader.is_alive():  # unblock the FIFO so that the thread ends, then fail
        with open(path, "w"):
            pass
        pytest.fail(f"reading {path.name} blocked")
    assert len(errors) == 1, errors
    return str(errors[0])


def moving_demo(duration: float = 3.0, n: int = 90, distance: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """A smooth (minimum-jerk) straight reach of ``distance`` metres over ``duration`` seconds."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    poses = np.zeros((n, 7))
    poses[:, 0] = 0.3 + distance * s
    poses[:, 2] = 0.4
    poses[:, 4] = 1.0
    return t, poses


@pytest.mark.parametrize(
    ("scale_t", "scale_p", "problem"),
    [
        (1000.0, 1.0, "lasts longer than 600 s; times must be in seconds \\(are they in milliseconds"),
        (1e-9 / 0.0337, 1.0, "lasts less than 0.1 s"),  # stamps about 1 ns apart
        (1 / 60, 1.0, "lasts less than 0.1 s; times must be in seconds \\(are they in minutes"),
        (1.0, 100.0, "faster than 5 m/s; positions must be in metres \\(not cm or mm\\)"),
    ],
)
def test_implausible_motions_name_the_likely_unit_mistake(scale_t, scale_p, problem):
    t, p = moving_demo()
    F.validate_demonstration(t, p)  # the motion itself is plausible
    p = p.copy()
    p[:, :3] *= scale_p
    with pytest.raises(DemoFormatError, match=problem):
        F.validate_demonstration(t * scale_t, p)


def test_motion_limits_use_windows_not_sample_noise():
    """Millimetre noise at 1 kHz is no speed; a 30 cm jump within one sample is."""
    t, p = moving_demo(n=3000)
    noisy = p.copy()
    noisy[:, :3] += np.random.default_rng(0).normal(scale=5e-4, size=(3000, 3))
    F.validate_demonstration(t, noisy)
    jump = p.copy()
    jump[1500:, 1] += 0.3
    with pytest.raises(DemoFormatError, match="sample 14..: the end effector moves faster than 5 m/s"):
        F.validate_demonstration(t, jump)
    # a stop from 3 m/s within 1 ms: plausible speeds, an impossible acceleration
    t = np.linspace(0.0, 1.0, 1001)
    stop = np.zeros((1001, 7))
    stop[:, 0] = np.minimum(t, 0.3) * 3.0
    stop[:, 4] = 1.0
    with pytest.raises(DemoFormatError, match="accelerates faster than 50 m/s\\^2"):
        F.validate_demonstration(t, stop)
    samples = np.linspace(0.0, 1.0, 20_001)  # 20 kHz
    with pytest.raises(DemoFormatError, match="less than 0.1 ms apart"):
        F.validate_demonstration(samples, np.tile(p[0], (20_001, 1)))


def test_a_csv_line_is_read_only_up_to_its_limit(tmp_path, monkeypatch):
    """A file without line breaks was read whole into one string: lines are bounded."""
    monkeypatch.setattr(F, "MAX_LINE_CHARS", 1000)
    path = tmp_path / "one_line.csv"
    path.write_text("t,x,y,z,qw,qx,qy,qz\n" + "0," * 100_000)
    with pytest.raises(DemoFormatError, match="one_line.csv, line 2: longer than 1000 characters"):
        F.read_csv(path)


def test_infeasible_contexts_are_read_from_regular_files_only(tmp_path):
    import os

    for name in ("labels.npz", "labels.h5"):
        path = tmp_path / name
        os.mkfifo(path)
        message = refusal_without_blocking(lambda path=path: F.read_infeasible_contexts(path), path)
        assert message.endswith(f"{name}: not a regular file (a FIFO, device or socket)"), message


def resting_demo(head: float, tail: float, rate: float = 40.0, noise: float = 3e-4, seed: int = 0):
    """A 3 s reach with ``head`` s of rest before it and ``tail`` s after, sampled at ``rate``
    with ``noise`` m of sensor noise on the positions."""
    t = np.arange(0.0, head + 3.0 + tail, 1.0 / rate)
    tau = np.clip((t - head) / 3.0, 0.0, 1.0)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    pos = np.array([0.45, 0.0, 0.5]) + s[:, None] * np.array([0.1, 0.15, -0.3])
    pos += np.random.default_rng(seed).normal(0.0, noise, pos.shape)
    quat = np.tile([0.0, 1.0, 0.0, 0.0], (len(t), 1))
    return F.Demonstration(t, np.concatenate([pos, quat], axis=1), np.array([0.55, 0.15, 0.0]))


def test_trim_rest_cuts_the_rest_at_both_ends():
    demo = resting_demo(1.5, 0.8)
    trimmed, (head, tail) = F.trim_rest(demo)
    # min-jerk starts and ends slowly: a little of the reach itself is below 1 cm/s too
    assert head == pytest.approx(1.5, abs=0.2) and tail == pytest.approx(0.8, abs=0.2)
    assert trimmed.times[0] == 0.0
    assert trimmed.times[-1] == pytest.approx(demo.times[-1] - head - tail)
    n_head = int(np.searchsorted(demo.times, head))
    np.testing.assert_array_equal(trimmed.poses, demo.poses[n_head : n_head + trimmed.n_samples])
    np.testing.assert_array_equal(trimmed.context, demo.context)
    # nothing to cut: nothing cut
    _, cut = F.trim_rest(resting_demo(0.0, 0.0, noise=0.0))
    assert cut[0] < 0.1 and cut[1] < 0.1
    still = F.Demonstration(demo.times, np.tile(demo.poses[0], (len(demo.times), 1)))
    with pytest.raises(F.DemoFormatError, match="never moves faster than 1 cm/s"):
        F.trim_rest(still, source="still.csv")

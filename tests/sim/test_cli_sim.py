"""Tests of the ``alpromp sim`` command group."""

from __future__ import annotations

import numpy as np
from click.testing import CliRunner

from alpromp.cli.sim import group


def test_demonstrate_writes_csv(tmp_path) -> None:
    out = tmp_path / "demo.csv"
    res = CliRunner().invoke(
        group, ["demonstrate", "--context", "0.55,0.05,0.3", "--out", str(out), "--seed", "1"]
    )
    assert res.exit_code == 0, res.output
    lines = out.read_text().splitlines()
    assert lines[0].startswith("# context:")
    ctx = [float(v) for v in lines[0].split(":", 1)[1].split(",")]
    assert np.allclose(ctx, [0.55, 0.05, 0.3])
    assert lines[1] == "t,x,y,z,qw,qx,qy,qz"
    data = np.loadtxt(out, delimiter=",", skiprows=2)
    assert data.shape[1] == 8 and len(data) > 100
    assert np.all(np.diff(data[:, 0]) > 0)


def test_bad_context_is_rejected(tmp_path) -> None:
    res = CliRunner().invoke(group, ["demonstrate", "--context", "0.5,nope", "--out", "x.csv"])
    assert res.exit_code != 0
    assert "x,y,yaw" in res.output


def test_infeasible_context_reports_error(tmp_path) -> None:
    res = CliRunner().invoke(
        group,
        ["demonstrate", "--context", "0.6,0,0", "--out", str(tmp_path / "d.csv"), "--obstacle"],
    )
    assert res.exit_code == 1
    assert "infeasible" in res.output and "obstacle" in res.output


def test_render_writes_png(tmp_path) -> None:
    out = tmp_path / "img.png"
    res = CliRunner().invoke(group, ["render", "--context", "0.6,0.0,1.0", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_contexts_are_parsed_as_everywhere_else(tmp_path) -> None:
    """One parser (alpromp.formats.parse_context): yaw wraps, '_' is refused, like `session`."""
    from alpromp.formats import read_csv

    out = tmp_path / "demo.csv"
    res = CliRunner().invoke(group, ["demonstrate", "--context", "0.55,0.05,6.2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert np.allclose(read_csv(out).context, [0.55, 0.05, 6.2 - 2 * np.pi])
    res = CliRunner().invoke(group, ["render", "--context", "0_0.6,0,0", "--out", str(tmp_path / "x.png")])
    assert res.exit_code == 2 and "cannot parse context" in res.output
    res = CliRunner().invoke(group, ["demonstrate", "--context", "0.55,0.05,6.6", "--out", str(out)])
    assert res.exit_code == 2 and "is it in degrees?" in res.output  # beyond 2 pi


def test_the_context_follows_the_tasks_type(tmp_path) -> None:
    """On shelves, ``--context`` is ``x,y,z,yaw`` (--task is read first, wherever it is typed)."""
    out = tmp_path / "shelf.csv"
    args = ["demonstrate", "--context", "0.65,0,0.15,0.3", "--out", str(out), "--task", "shelves"]
    res = CliRunner().invoke(group, args)
    assert res.exit_code == 0, res.output
    ctx = [float(v) for v in out.read_text().splitlines()[0].split(":", 1)[1].split(",")]
    assert np.allclose(ctx, [0.65, 0.0, 0.15, 0.3])
    res = CliRunner().invoke(
        group, ["demonstrate", "--task", "shelves", "--context", "0.6,0,0.3", "--out", "x.csv"]
    )
    assert res.exit_code == 2 and "4 values (x, y, z, yaw)" in res.output

"""``alpromp sim``: scripted demonstrations and pictures from the simulated world."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

__all__ = ["group", "parse_context", "write_demo_csv"]


def parse_context(value: str) -> np.ndarray:
    """Parse ``"x,y,yaw"`` into a finite (3,) array.

    Raises
    ------
    click.BadParameter
        If the text is not three finite comma-separated numbers.
    """
    try:
        ctx = np.array([float(v) for v in value.split(",")], dtype=float)
    except ValueError as exc:
        raise click.BadParameter(f"expected x,y,yaw, got {value!r}") from exc
    if ctx.shape != (3,) or not np.all(np.isfinite(ctx)):
        raise click.BadParameter(f"expected three finite numbers x,y,yaw, got {value!r}")
    return ctx


def write_demo_csv(path: str | Path, demo: object) -> Path:
    """Write a demonstration as CSV: ``# context: x,y,yaw`` then ``t,x,y,z,qw,qx,qy,qz``.

    Uses :func:`alpromp.formats.write_demo` when that function exists.
    """
    try:
        from alpromp.formats import write_demo  # type: ignore[attr-defined]
    except ImportError:
        write_demo = None
    if write_demo is not None:
        write_demo(path, demo)
        return Path(path)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ctx = np.asarray(demo.context, dtype=float)  # type: ignore[attr-defined]
    rows = np.column_stack([demo.times, demo.poses])  # type: ignore[attr-defined]
    lines = ["# context: " + ",".join(repr(float(v)) for v in ctx), "t,x,y,z,qw,qx,qy,qz"]
    lines += [",".join(f"{v:.9g}" for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


@click.group(name="sim")
def group() -> None:
    """Simulated KUKA iiwa grasping world (MuJoCo)."""


@group.command()
@click.option("--context", "context", required=True, help="object context x,y,yaw (m, m, rad)")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="CSV file")
@click.option("--seed", default=0, show_default=True, type=int, help="teacher seed")
@click.option("--obstacle", is_flag=True, help="use the obstacle scenario")
def demonstrate(context: str, out: str, seed: int, obstacle: bool) -> None:
    """Record one verified scripted demonstration for CONTEXT as CSV."""
    from alpromp.sim import InfeasibleContextError, Teacher

    ctx = parse_context(context)
    try:
        demo = Teacher(seed=seed, obstacle=obstacle).demonstrate(ctx)
    except InfeasibleContextError as exc:
        raise click.ClickException(str(exc)) from exc
    write_demo_csv(out, demo)
    click.echo(f"wrote {out}: {len(demo.times)} samples, {demo.times[-1]:.2f} s, {demo.grasp_family} grasp")


@group.command()
@click.option("--context", "context", required=True, help="object context x,y,yaw (m, m, rad)")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="PNG file")
@click.option("--obstacle", is_flag=True, help="show the obstacle scenario")
def render(context: str, out: str, obstacle: bool) -> None:
    """Render a still image (PNG) of the object at CONTEXT."""
    from alpromp.sim import render_context

    render_context(parse_context(context), out, obstacle=obstacle)
    click.echo(f"wrote {out}")

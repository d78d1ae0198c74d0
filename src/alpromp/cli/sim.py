"""``alpromp sim``: scripted demonstrations and pictures from the simulated world."""

from __future__ import annotations

import click
import numpy as np

__all__ = ["group"]


def _context(ctx: click.Context, param: click.Parameter, value: str) -> np.ndarray:
    """``--context`` parsed as everywhere else, as the ``--task``'s context type parses one
    (``x,y,yaw`` for the planar tasks, ``x,y,z,yaw`` on shelves; ``--task`` is read first)."""
    from alpromp.context_types import get_context_type
    from alpromp.sim.tasks import get_task

    task = ctx.params.get("task") or "drill"
    try:
        return get_context_type(get_task(task).context_type).parse(value, source="--context")
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None


def _task(ctx: click.Context, param: click.Parameter, value: str) -> str:
    """``--task`` checked against the registry (imported only when a command runs)."""
    from alpromp.sim.tasks import get_task

    try:
        return get_task(value).name
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None


_task_option = click.option(
    "--task",
    default="drill",
    show_default=True,
    callback=_task,
    is_eager=True,  # read before --context, which the task's context type parses
    help="the simulated task (alpromp.sim.tasks)",
)


@click.group(name="sim")
def group() -> None:
    """Simulated KUKA iiwa grasping world (MuJoCo)."""


@group.command()
@click.option(
    "--context",
    "context",
    required=True,
    callback=_context,
    help="object context, the task's type: x,y,yaw (m, m, rad); on shelves x,y,z,yaw",
)
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="CSV file")
@click.option("--seed", default=0, show_default=True, type=int, help="teacher seed")
@click.option("--obstacle", is_flag=True, help="use the obstacle scenario (the task drill-obstacle)")
@_task_option
def demonstrate(context: np.ndarray, out: str, seed: int, obstacle: bool, task: str) -> None:
    """Record one verified scripted demonstration for CONTEXT as CSV (alpromp.formats' layout)."""
    from alpromp.formats import write_demo
    from alpromp.sim import InfeasibleContextError, Teacher

    try:
        demo = Teacher(seed=seed, task=task, obstacle=obstacle).demonstrate(context)
    except InfeasibleContextError as exc:
        raise click.ClickException(str(exc)) from exc
    write_demo(out, demo)
    click.echo(f"wrote {out}: {len(demo.times)} samples, {demo.times[-1]:.2f} s, {demo.grasp_family} grasp")


@group.command()
@click.option(
    "--context",
    "context",
    required=True,
    callback=_context,
    help="object context, the task's type: x,y,yaw (m, m, rad); on shelves x,y,z,yaw",
)
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="PNG file")
@click.option("--obstacle", is_flag=True, help="show the obstacle scenario (the task drill-obstacle)")
@_task_option
def render(context: np.ndarray, out: str, obstacle: bool, task: str) -> None:
    """Render a still image (PNG) of the object at CONTEXT."""
    from alpromp.sim import render_context

    render_context(context, out, obstacle=obstacle, task=task)
    click.echo(f"wrote {out}")

"""``alpromp session``: run the teaching loop with a real robot (wraps :mod:`alpromp.store`).

A typical loop::

    alpromp session new my-task --config examples/task.yaml
    alpromp session next my-task            # prints the object pose to demonstrate, writes a PNG
    alpromp session add my-task demo.csv    # the recorded demonstration (context from the file)
    alpromp session add my-task demo.bag --topic /tool_pose --context 0.6,0.1,0.3   # a ROS bag
    alpromp session infeasible my-task --context 0.7,0.2,3.0
    alpromp session practice my-task --context 0.5,0.0,1.2 --success   # the robot ran its plan
    alpromp session retract my-task 7       # take back event 7 (a demonstration, label or trial)
    alpromp session status my-task
    alpromp session config my-task          # every parameter, and the named configuration
    alpromp session plan my-task --context 0.5,0.0,1.2 --out traj.csv
    alpromp session plan my-task --context 0.5,0.0,1.2 --out plan.bag   # a ROS 2 bag folder
    alpromp session plan my-task --context 0.5,0.0,1.2 --robot iiwa14.xml --end-effector tcp \
        --space joint --out joints.csv      # checked by your robot's model, in joint space
    alpromp session export my-task --format hdf5 demos.h5
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from alpromp.context import OutsideRegionError
from alpromp.context_types import ContextType, get_context_type
from alpromp.demonstration import QUAT_ORDERS, DemoFormatError, Demonstration, GraspDistanceError, trim_rest
from alpromp.display import check_words, format_success, plan_metadata, plan_summary, status_words
from alpromp.errors import DuplicateDemonstrationError, MissingContextError
from alpromp.formats import read_demos, write_csv
from alpromp.rosbag import JOINT_PLAN_TOPIC, PLAN_FRAME, PLAN_TOPIC
from alpromp.store import Session, SessionError, jsonable, load_config

__all__ = ["group"]

#: How this command line words the way past each refusal it has a flag for, after the
#: refusal's ``problem`` (the web page names its controls instead).
_HINTS: dict[type[Exception], str] = {
    OutsideRegionError: ". Pass --allow-outside if it is meant",
    DuplicateDemonstrationError: "; pass --allow-duplicate to add it again",
    GraspDistanceError: "; pass --force to add it anyway",
    MissingContextError: "; give it with --context X,Y,YAW",
}


def _message(exc: BaseException) -> str:
    """The message of ``exc`` as this command line prints it: a refusal names its flag."""
    for kind, hint in _HINTS.items():
        if isinstance(exc, kind):
            return f"{exc.problem}{hint}"  # type: ignore[attr-defined]
    return str(exc)


def _fail_cleanly(fn: Callable) -> Callable:
    """Turn library errors into click messages (exit code 1, no traceback).

    Set ``ALPROMP_DEBUG=1`` to see the traceback of unexpected errors.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except click.ClickException:
            raise
        except (DemoFormatError, SessionError, ValueError, OSError) as exc:
            raise click.ClickException(_message(exc)) from None
        except Exception as exc:
            if os.environ.get("ALPROMP_DEBUG"):
                raise
            raise click.ClickException(f"{type(exc).__name__}: {exc}") from None

    return wrapper


def _session_context_type(directory: Path | None) -> ContextType:
    """The context type of the session at ``directory``; the paper's planar one where there is no
    session to read (the command then says what is wrong with the folder)."""
    if directory is not None:
        with (
            contextlib.suppress(SessionError, OSError, ValueError),
            Session.open(directory, read_only=True) as s,
        ):
            return s.context_type
    return get_context_type("planar")


def _context_arg(ctx: click.Context, param: click.Parameter, value: str | None) -> Any:
    """``--context`` parsed as the session's context type parses one (the session folder is an
    eager argument: read first)."""
    if value is None:
        return None
    try:
        return _session_context_type(ctx.params.get("directory")).parse(value, source=f"--{param.name}")
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None


def _emit(obj: dict[str, Any]) -> None:
    click.echo(json.dumps(jsonable(obj), allow_nan=False))


session_dir = click.argument("directory", type=click.Path(file_okay=False, path_type=Path), is_eager=True)
force_option = click.option("--force", is_flag=True, help="Overwrite an existing output file.")
outside_option = click.option(
    "--allow-outside",
    is_flag=True,
    help="Accept a context outside the task region (by more than 2 cm / 0.05 rad).",
)


def _check_output(out: Path, session: Path, force: bool) -> None:
    """Refuse an output inside the session folder (it would destroy the session's own files) or
    over an existing file or folder without ``--force``."""
    target, folder = out.expanduser().resolve(), session.expanduser().resolve()
    if target == folder or target.is_relative_to(folder):
        raise SessionError(f"{out}: inside the session folder {session}; write the output elsewhere")
    if out.exists() and not force:
        raise SessionError(f"{out} already exists; pass --force to overwrite it")


json_option = click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")


def _context_option(help: str, *, required: bool = True) -> Callable:
    return click.option(
        "--context", callback=_context_arg, required=required, default=None, metavar="X,Y,YAW", help=help
    )


def _int_option(*names: str, default: int, minimum: int, help: str) -> Callable:
    return click.option(
        *names, default=default, show_default=True, type=click.IntRange(min=minimum), help=help
    )


def _quat_order_option(help: str, *, default: str | None = "wxyz") -> Callable:
    return click.option(
        "--quat-order",
        type=click.Choice(QUAT_ORDERS),
        default=default,
        show_default=default is not None,
        help=help,
    )


@click.group(name="session")
def group() -> None:
    """Teaching sessions for a real robot: propose, demonstrate, learn, plan.

    A session is a directory with a durable event log (SQLite); every command opens it,
    does one thing and closes it, so the loop can be stopped and resumed at any time.
    """


@group.command()
@session_dir
@click.option(
    "--config",
    "config_path",
    required=True,
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="YAML file with the task region, strategy and hyper-parameters (see examples/task.yaml).",
)
@_fail_cleanly
def new(directory: Path, config_path: Path) -> None:
    """Create a new session in DIRECTORY from a YAML configuration."""
    cfg = load_config(config_path)
    with Session.create(directory, cfg) as s:
        params = s.config["learner_params"]
        click.echo(f"created session {directory} (strategy {params.get('strategy')}, {_region_words(s)})")


@group.command(name="next")
@session_dir
@_int_option("--batch-size", "-k", default=1, minimum=1, help="Number of contexts to propose.")
@click.option(
    "--png",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Where to write the top-down picture [default: DIRECTORY/next.png].",
)
@click.option("--no-png", is_flag=True, help="Do not draw the picture.")
@_int_option("--grid", default=40, minimum=2, help="Heatmap resolution (cells per axis).")
@json_option
@_fail_cleanly
def next_(directory: Path, batch_size: int, png: Path | None, no_png: bool, grid: int, as_json: bool) -> None:
    """Propose the next object pose(s) to demonstrate.

    Prints the contexts (x, y in metres, yaw in radians, base frame) and writes a top-down
    PNG of the table with the proposals over the current acquisition heatmap. The contexts are
    printed as soon as they are chosen, before the picture is drawn (``--json`` prints one
    object at the end).
    """
    png_path = None if no_png else (png or directory / "next.png")
    warning = None
    with Session.open(directory) as s:
        contexts = s.next(batch_size)  # logged: from here on, a failing picture is only a warning
        p_success = _predicted_success(s, contexts)
        if not as_json:
            _print_proposals(contexts, p_success, s.context_type)
        if png_path is not None:
            from alpromp import picture  # Pillow: no matplotlib, drawn in milliseconds

            panel, warning = picture.session_panel(s, contexts, grid=grid)
    if png_path is not None:
        try:
            picture.session_figure(png_path, panel)
        except OSError as exc:  # an unwritable --png must not hide the logged proposal
            warning, png_path = f"the picture could not be written ({exc})", None
        except Exception as exc:  # nor a picture that could not be drawn
            warning, png_path = f"the picture could not be drawn ({type(exc).__name__}: {exc})", None
    if warning:
        click.echo(f"warning: {warning}", err=True)
    if as_json:
        _emit(
            {
                "contexts": contexts.tolist(),
                "p_success": p_success,
                "png": None if png_path is None else str(png_path),
            }
        )
    elif png_path is not None:
        click.echo(f"picture: {png_path}")


def _region_words(session: Session) -> str:
    """The session's region in words: ``region {x: ..., ...}`` of the planar type as before, its
    type and bounds for another."""
    kind = session.context_type
    if kind.name == "planar":
        return f"region {session.region}"
    bounds = ", ".join(f"{d} {list(session.region['bounds'][d])}" for d in kind.dimensions)
    return f"context {kind.name}, region {bounds}"


def _predicted_success(session: Session, contexts: Any) -> list[float] | None:
    """The learner's predicted chance of success of its plan at each context
    (``success_probability``), or None before the first demonstration (no plan yet) or for a
    learner that predicts none."""
    learner = session.learner
    if not getattr(learner, "n_demos", 0) or not hasattr(learner, "success_probability"):
        return None
    return [float(p) for p in learner.success_probability(contexts)]


def _print_proposals(contexts: Any, p_success: list[float] | None, kind: ContextType) -> None:
    """One line per proposed context (with the predicted chance of success of the plan there,
    where known), flushed: the teacher reads it while the picture is drawn."""
    for i, c in enumerate(contexts):
        chance = "" if p_success is None else f", predicted success {format_success(p_success[i])}"
        where = f"{kind.format(c)}   (--context {kind.exact(c)})"
        click.echo(f"demonstrate {i + 1}/{len(contexts)}: {where}{chance}")
    sys.stdout.flush()


@group.command()
@session_dir
@click.argument("demo_file", type=click.Path(exists=True, path_type=Path))
@_context_option("Object context; overrides the one in the file (required if it has none).", required=False)
@_quat_order_option(
    "Quaternion order, for files that do not record it (CSV without header, "
    "NPZ/HDF5 without a quat_order); ROS tf is xyzw.",
    default=None,
)
@_int_option("--min-length", default=2, minimum=2, help="Minimum number of samples.")
@outside_option
@click.option("--allow-duplicate", is_flag=True, help="Add a demonstration identical to a logged one.")
@click.option(
    "--force",
    is_flag=True,
    help="Add a demonstration whose grasp (its last pose) lies farther from the object than the "
    "session's grasp_distance; its event records that it was forced, and why.",
)
@click.option(
    "--topic",
    default=None,
    help="ROS bag: topic of geometry_msgs/msg/PoseStamped or tf2_msgs/msg/TFMessage messages "
    "[default: /tf with --parent/--child].",
)
@click.option("--parent", default=None, help="ROS bag, tf topic: the base frame (e.g. base).")
@click.option(
    "--child",
    default=None,
    help="ROS bag, tf topic: the end-effector frame (e.g. tool0); a chain of transforms from "
    "--parent (and /tf_static) is composed.",
)
@click.option(
    "--start",
    type=click.FloatRange(min=0),
    default=None,
    metavar="SECONDS",
    help="ROS bag: ignore messages recorded before START seconds after the recording's first message.",
)
@click.option(
    "--end",
    type=click.FloatRange(min=0),
    default=None,
    metavar="SECONDS",
    help="ROS bag: ignore messages recorded after END seconds after the recording's first message.",
)
@click.option(
    "--index",
    "indices",
    multiple=True,
    metavar="K[,K...]",
    help="A file with several demonstrations (an NPZ or HDF5 export, a folder of CSV files): add "
    "only the K-th (from 0; repeatable, or a comma list) [default: all].",
)
@click.option(
    "--trim-rest/--no-trim-rest",
    default=None,
    help="Cut the rest at the start and the end of each demonstration: the samples where the "
    "tool moves slower than 1 cm/s (over 0.05 s) [default: the session's trim_rest, else no].",
)
@json_option
@_fail_cleanly
def add(
    directory: Path,
    demo_file: Path,
    context: Any,
    quat_order: str | None,
    min_length: int,
    allow_outside: bool,
    allow_duplicate: bool,
    force: bool,
    topic: str | None,
    parent: str | None,
    child: str | None,
    start: float | None,
    end: float | None,
    indices: tuple[str, ...],
    trim_rest: bool | None,
    as_json: bool,
) -> None:
    """Add the demonstration(s) in DEMO_FILE (CSV, NPZ, HDF5 or a ROS bag) to the session.

    The file is validated first; nothing is written to the session if it is malformed. A file
    with several demonstrations (what `session export` writes) adds them all, or those chosen
    with --index, in order; each must carry its context (--context is for a file with one).

    A ROS bag (read without ROS, via the rosbags package) is a ROS 1 .bag file, a .mcap or
    .db3 file, or a ROS 2 bag folder (one holding metadata.yaml). Name the topic with --topic
    (a PoseStamped topic), or the frames with --parent and --child (a pose on /tf). Times are
    the header stamps, from 0 at the first sample. A bag has no context: give --context.
    """
    bag = {"topic": topic, "parent": parent, "child": child, "start": start, "end": end}
    # read before the session is opened: a slow file holds no lock (and only regular files are read)
    demos = read_demos(
        demo_file,
        quat_order=quat_order,
        min_length=min_length,
        bag_options={k: v for k, v in bag.items() if v is not None} or None,
        context_type=_session_context_type(directory).name,
    )
    chosen = _chosen_demos(demo_file, demos, indices, context)
    added = []
    with Session.open(directory) as s:
        kind = s.context_type
        trim = s.config.get("trim_rest", False) if trim_rest is None else trim_rest
        for k, demo in chosen:
            source = str(demo_file) if len(demos) == 1 else f"{demo_file}[{k}]"
            trimmed = None
            try:
                if trim:
                    demo, trimmed = _trim_rest(demo, source=source)
                rec = s.add(
                    demo,
                    context=context,
                    source=source,
                    allow_outside=allow_outside,
                    allow_duplicate=allow_duplicate,
                    force=force,
                )
            except (DemoFormatError, SessionError, ValueError) as exc:
                if len(chosen) == 1:  # the message `Session.add` (and the page) words
                    raise
                done = f"added {len(added)} of the {len(chosen)} demonstrations first; " if added else ""
                raise SessionError(f"{done}{source}: {_message(exc)}") from None
            added.append((k, rec, trimmed, s.count("demonstration")))
    if as_json:
        rows = [
            {
                "index": k,
                "event": rec.event,
                "promp_index": rec.promp_index,
                "is_new": rec.is_new,
                "distance": rec.distance,
                "context": rec.context.tolist(),
                "trimmed": trimmed,
                "forced": rec.forced,
                "n_demos": n_demos,
            }
            for k, rec, trimmed, n_demos in added
        ]
        _emit(rows[0] if len(rows) == 1 else {"added": rows, "n_demos": rows[-1]["n_demos"]})
        return
    for k, rec, trimmed, n_demos in added:
        which = "" if len(demos) == 1 else f" [{k} of {demo_file.name}]"
        cut = (
            ""
            if trimmed is None
            else f"; trimmed {trimmed[0]:.2f} s of rest at the start, {trimmed[1]:.2f} s at the end"
        )
        click.echo(f"added demonstration {n_demos}{which} ({kind.format(rec.context)}): {rec.outcome}{cut}")
        if rec.forced is not None:
            click.echo(f"forced (logged with the event): {rec.forced}")


def _trim_rest(demo: Demonstration, *, source: str) -> tuple[Demonstration, list[float]]:
    """:func:`alpromp.demonstration.trim_rest`, the seconds cut as a list (for the JSON output)."""
    demo, (head, tail) = trim_rest(demo, source=source)
    return demo, [head, tail]


def _chosen_demos(
    path: Path, demos: list[Demonstration], indices: tuple[str, ...], context: Any
) -> list[tuple[int, Demonstration]]:
    """``(index, demonstration)`` of the demonstrations ``--index`` chooses (all without), each
    with a context: its own, or ``--context`` for a file of one."""
    chosen: list[int] = []
    for text in indices:
        for part in text.split(","):
            if not part.strip().isdigit() or int(part) >= len(demos):
                raise click.BadParameter(
                    f"{part.strip()!r} is not a demonstration of {path}, which holds {len(demos)} "
                    f"(give K from 0 to {len(demos) - 1})",
                    param_hint="--index",
                )
            if int(part) not in chosen:
                chosen.append(int(part))
    picked = [(k, demos[k]) for k in chosen] if chosen else list(enumerate(demos))
    if context is not None and len(picked) > 1:
        raise click.UsageError(
            f"--context applies to one demonstration, and {len(picked)} are chosen from {path}: "
            "each needs its own context in the file (or choose one with --index)"
        )
    missing = [k for k, d in picked if d.context is None]
    if context is None and missing and len(picked) > 1:
        raise SessionError(
            f"{path}: demonstration(s) {missing} have no context; add them one at a time with "
            "--index K --context X,Y,YAW"
        )
    return picked


@group.command()
@session_dir
@_context_option("The object pose the teacher cannot demonstrate.")
@outside_option
@_fail_cleanly
def infeasible(directory: Path, context: Any, allow_outside: bool) -> None:
    """Label a context infeasible (it cannot be demonstrated)."""
    with Session.open(directory) as s:
        s.infeasible(context, allow_outside=allow_outside)
        n, kind = s.count("infeasible"), s.context_type
    click.echo(f"labelled {kind.format(context)} infeasible ({n} infeasible so far)")


@group.command()
@session_dir
@_context_option("The object pose the robot practised at: it executed `session plan`'s plan there.")
@click.option("--success", "succeeded", is_flag=True, help="The executed plan succeeded.")
@click.option("--failure", "failed", is_flag=True, help="The executed plan failed.")
@outside_option
@json_option
@_fail_cleanly
def practice(
    directory: Path, context: Any, succeeded: bool, failed: bool, allow_outside: bool, as_json: bool
) -> None:
    """Record a practice trial: the robot executed its own plan at --context, and it succeeded
    (--success) or failed (--failure).

    The library does not change (a practice trial is not a demonstration, and answers no
    proposal); the trial is evidence of the predicted chance of success, which this prints.
    `session retract` takes it back.
    """
    if succeeded == failed:
        raise click.UsageError("give exactly one of --success and --failure (the trial's outcome)")
    with Session.open(directory) as s:
        rec = s.practice(context, succeeded, allow_outside=allow_outside)
        n, kind = s.count("practice"), s.context_type
    if as_json:
        _emit(
            {
                "event": rec.event,
                "context": rec.context.tolist(),
                "success": rec.success,
                "promp_index": int(rec.plan.promp_index),
                "p_success_before": float(rec.plan.p_success),
                "p_success": rec.p_success,
                "n_practice": n,
            }
        )
        return
    click.echo(
        f"recorded practice trial {n} (event {rec.event}) at {kind.format(rec.context)}: "
        f"{'success' if rec.success else 'failure'} of the plan of ProMP {int(rec.plan.promp_index)}; "
        f"predicted success there {format_success(rec.plan.p_success)} before, "
        f"{format_success(rec.p_success)} now"
    )


@group.command()
@session_dir
@click.argument("event", type=click.IntRange(min=1))
@_fail_cleanly
def retract(directory: Path, event: int) -> None:
    """Take back the demonstration, infeasible label or practice trial logged as EVENT (its
    number, as the page's history and `verify` show it).

    A retraction event is appended (the log stays append-only) and the learner is rebuilt from
    the remaining events: status, next, plan and export no longer see it.
    """
    with Session.open(directory) as s:
        seq = s.retract(event)
        (target,) = s.events(after=event - 1, until=event)
        n_demos, n_infeasible = s.count("demonstration"), s.count("infeasible")
        kind = s.context_type
    click.echo(
        f"retracted event {event} ({target.kind} at {kind.format(target.context)}) with event {seq}; "
        f"{n_demos} demonstrations and {n_infeasible} infeasible labels remain"
    )


@group.command()
@session_dir
@_fail_cleanly
def verify(directory: Path) -> None:
    """Check the checksum of every logged event and that none was deleted; exit 1 naming each
    damaged or missing one."""
    with Session.open(directory, use_snapshot=False, read_only=True) as s:
        damaged = s.verify()
        n = s.n_events
        copied = s.private_copy is not None
    if copied:
        click.echo(
            f"{directory}: its -wal file may hold committed events and the folder cannot hold the -shm "
            "file SQLite reads them through: checked a private copy, which holds every committed event"
        )
    if damaged:
        for seq, problem in damaged:
            click.echo(f"event {seq}: {problem}", err=True)
        raise click.ClickException(f"{len(damaged)} problem(s) in the log of {n} events")
    click.echo(f"all {n} events intact")


@group.command()
@session_dir
@json_option
@_fail_cleanly
def status(directory: Path, as_json: bool) -> None:
    """Demonstrations, ProMPs, max Greatest Mahalanobis Distance, coverage, predicted success,
    stopping."""
    with Session.open(directory, read_only=True) as s:
        st = s.status()
        words = status_words(st, s.config["learner_params"])
        kind = s.context_type
    if as_json:
        _emit(st)
        return
    lines = [
        f"session:        {st['path']} ({st.get('name')})",
        f"configuration:  {st.get('configuration')} (`alpromp session config` shows it all)",
        f"strategy:       {st.get('strategy')}",
        f"context:        {kind.name} ({', '.join(kind.dimensions)})",
        f"demonstrations: {st.get('n_demos')}",
        f"ProMPs:         {st.get('n_promps')}",
        f"infeasible:     {st.get('n_infeasible')}",
        f"proposals:      {st.get('n_proposals')} ({len(st['pending'])} pending)",
        f"practice:       {st.get('n_practice', 0)} trial{'' if st.get('n_practice', 0) == 1 else 's'}",
        f"retracted:      {st.get('n_retracted', 0)} events",
        f"max Greatest Mahalanobis Distance: {words['max_greatest_mahalanobis']}",
        f"estimated coverage: {words['coverage']}",
        f"predicted success over the region: {words['success']}",
        f"stopping criterion: {words['stop']} ({words['stop_rules']})",
    ]
    click.echo("\n".join(lines))


@group.command()
@session_dir
@json_option
@_fail_cleanly
def config(directory: Path, as_json: bool) -> None:
    """The session's configuration: the named configuration its learner equals (default, paper,
    ...), every learner parameter as stored at creation, and the session's options."""
    with Session.open(directory, read_only=True) as s:
        shown = {
            "name": s.config.get("name"),
            "description": s.config.get("description"),
            "configuration": s.configuration_name,
            "learner_class": s.config["learner_class"],
            "created_at": s.config.get("created_at"),
            "created_by": f"alpromp {s.config.get('alpromp_version')}",
            **{k: s.config.get(k) for k in ("snapshot_every", "footprint", "answer_tolerance", "trim_rest")},
            **({"robot": s.config["robot"]} if s.config.get("robot") else {}),
            "grasp_distance": s.grasp_distance,
            "learner_params": s.config["learner_params"],
        }
    if as_json:
        _emit(shown)
        return
    import yaml

    click.echo(yaml.safe_dump(jsonable(shown), sort_keys=False, default_flow_style=None).rstrip())


@group.command()
@session_dir
@_context_option("The new object pose.")
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=None,
    help="Where to write the planned trajectory: a CSV file (format of alpromp.formats) or, "
    "with --format rosbag, a ROS 2 bag folder.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["csv", "rosbag"]),
    default=None,
    help="Format of --out. rosbag: a ROS 2 bag folder (SQLite storage) of "
    "geometry_msgs/msg/PoseStamped messages with frame_id --frame-id and header stamps = the "
    "plan's times (seconds from 0). [default: rosbag when --out ends in .bag, else csv]",
)
@click.option(
    "--topic",
    default=None,
    help=f"Topic of the messages in a bag [default: {PLAN_TOPIC}].",
)
@click.option(
    "--frame-id",
    default=None,
    metavar="NAME",
    help=f"header.frame_id of the messages in a bag: the robot's base frame [default: {PLAN_FRAME}].",
)
@click.option(
    "--rate",
    default=None,
    type=click.FloatRange(min=1.0, max=10_000.0),
    metavar="HZ",
    help="Samples per second of the planned trajectory [default: the learner's, 100].",
)
@_quat_order_option("Quaternion order in the written CSV (a bag is always ROS's xyzw).")
@click.option(
    "--robot",
    "robot_model",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    metavar="MODEL",
    help="Your robot's MJCF (.xml) or URDF (.urdf) file: check the plan with it (IK at every "
    "waypoint, joint limits, velocity limits with retiming, table and object collisions) and fall "
    "back to the next-ranked ProMP's plan if refused. Overrides robot.model of the session's "
    "configuration; without --robot, a session configured with a robot: section checks with it.",
)
@click.option(
    "--end-effector",
    default=None,
    metavar="NAME",
    help="The site or body (URDF link) of the model the plan's poses are for "
    "[default: robot.end_effector of the session's configuration].",
)
@click.option(
    "--space",
    type=click.Choice(["pose", "joint"]),
    default="pose",
    show_default=True,
    help="What --out holds: the end-effector poses, or (needs a robot) the retimed joint "
    "trajectory: CSV columns t and one per joint of the model, or a ROS 2 bag of one "
    "trajectory_msgs/msg/JointTrajectory message.",
)
@force_option
@outside_option
@json_option
@_fail_cleanly
def plan(
    directory: Path,
    context: Any,
    out: Path | None,
    fmt: str | None,
    topic: str | None,
    frame_id: str | None,
    rate: float | None,
    quat_order: str,
    robot_model: Path | None,
    end_effector: str | None,
    space: str,
    force: bool,
    allow_outside: bool,
    as_json: bool,
) -> None:
    """Plan the trajectory to execute for a new object pose, with its confidence.

    With a robot (--robot, or the session configuration's robot: section) the plan is checked
    by the robot's model first; if every plan tried is refused, the command says why, writes no
    file and exits with status 1.
    """
    if fmt is None:
        fmt = "rosbag" if out is not None and out.suffix.lower() == ".bag" else "csv"
    if out is None and (topic is not None or frame_id is not None or fmt == "rosbag"):
        raise click.UsageError("--format rosbag, --topic and --frame-id need --out")
    if (topic is not None or frame_id is not None) and fmt != "rosbag":
        raise click.UsageError("--topic and --frame-id apply to --format rosbag only")
    if out is not None:
        _check_output(out, directory, force)
    with Session.open(directory, read_only=True) as s:
        kind = s.context_type
        check = _robot_check(s, robot_model, end_effector)
        if space == "joint" and check is None:
            raise click.UsageError(
                "--space joint needs a robot: --robot MODEL (or a robot: section in the session's "
                "configuration)"
            )
        p = s.plan(context, allow_outside=allow_outside, rate_hz=rate, check=check)
    meta = plan_metadata(p, "alpromp session plan")
    passed = check is None or bool(getattr(p, "passed", True))
    words = None if check is None else check_words(p)
    if not passed:
        if as_json:
            _emit({"context": context.tolist(), "passed": False, "refusals": list(p.refusals), "out": None})
        raise click.ClickException(f"{words}; no file written")
    joints = None
    if check is not None:
        meta["robot"] = {"model": str(check.robot.path), "end_effector": check.robot.end_effector}
        if space == "joint":
            joints = check.joint_trajectory(p.times, p.poses, context)
            meta["robot"]["slowdown"] = joints.slowdown
    if out is not None and joints is not None:
        from alpromp.robot import write_joint_csv

        if fmt == "rosbag":
            from alpromp.rosbag import write_joint_rosbag

            write_joint_rosbag(
                out,
                joints,
                topic=topic or JOINT_PLAN_TOPIC,
                frame_id=frame_id or PLAN_FRAME,
                metadata=meta,
                context=context,
                overwrite=force,
            )
        else:
            write_joint_csv(out, joints)
    elif out is not None and fmt == "rosbag":
        from alpromp.rosbag import write_rosbag

        write_rosbag(
            out,
            Demonstration(p.times, p.poses, context, meta),
            topic=topic or PLAN_TOPIC,
            frame_id=frame_id or PLAN_FRAME,
            overwrite=force,
        )
    elif out is not None:
        write_csv(out, Demonstration(p.times, p.poses, context, meta), quat_order=quat_order)
    if as_json:
        _emit(
            {
                "context": context.tolist(),
                "out": None if out is None else str(out),
                "format": None if out is None else fmt,
                "n_samples": int(len(p.times)),
                "duration": float(p.times[-1] - p.times[0]),
                **{k: meta[k] for k in ("confidence", "promp_index", "component")},
                "p_success": getattr(p, "p_success", None),
                "space": space,
                **(
                    {}
                    if check is None
                    else {
                        "passed": True,
                        "refusals": list(getattr(p, "refusals", ())),
                        "robot": meta["robot"],
                    }
                ),
                **({} if joints is None else {"joint_names": list(joints.joint_names)}),
            }
        )
        return
    click.echo(plan_summary(p, context, kind))
    if words is not None:
        click.echo(words)
    if joints is not None:
        slow = "no slow-down" if joints.slowdown == 1.0 else f"slowed down {joints.slowdown:.3g}x"
        click.echo(
            f"joint trajectory: {len(joints.joint_names)} joints ({', '.join(joints.joint_names)}), "
            f"{slow}, {float(joints.times[-1] - joints.times[0]):.3g} s"
        )
    if out is not None:
        click.echo(f"{'joint ' if joints is not None else ''}trajectory written to {out}")


def _robot_check(session: Session, model: Path | None, end_effector: str | None) -> Any:
    """The robot's check of the session's plans: the configuration's ``robot:`` section with
    ``--robot`` and ``--end-effector`` over it; None without either."""
    section = dict(session.config.get("robot") or {})
    if model is None and not section:
        if end_effector is not None:
            raise click.UsageError("--end-effector needs --robot MODEL")
        return None
    if model is not None:
        section["model"] = str(model.expanduser().resolve())
    if end_effector is not None:
        section["end_effector"] = end_effector
    if not section.get("end_effector"):
        raise click.UsageError("--robot needs --end-effector NAME (the model's site or body at the tool)")
    from alpromp.robot import RobotCheck

    return RobotCheck.from_config(section, getattr(session.learner, "context_map", None))


@group.command()
@session_dir
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["hdf5", "npz", "csv"]),
    required=True,
    help="hdf5/npz: one file; csv: a directory of demo_XXXX.csv files.",
)
@_quat_order_option("Quaternion order in the written files.")
@click.argument("out", type=click.Path(path_type=Path))
@force_option
@_fail_cleanly
def export(directory: Path, fmt: str, quat_order: str, out: Path, force: bool) -> None:
    """Export all demonstrations (and infeasible labels) to OUT."""
    _check_output(out, directory, force)
    with Session.open(directory, read_only=True) as s:
        files = s.export(fmt, out, quat_order=quat_order)
        n = s.count("demonstration")
    click.echo(f"exported {n} demonstrations to {out} ({len(files)} file(s))")


@group.command()
@session_dir
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Interface to listen on; any but localhost needs the token the command prints.",
)
@click.option(
    "--port", default=8000, show_default=True, type=click.IntRange(0, 65535), help="Port (0: any free one)."
)
@_fail_cleanly
def serve(directory: Path, host: str, port: int) -> None:
    """Serve a web page for the teacher at the robot: the table with the heatmap and the
    proposal, the status, the history; propose, upload a demonstration, mark infeasible, plan.

    Every action goes through the same session API as these commands, which may change the
    session meanwhile (the page follows). Needs the web extra: pip install 'alpromp[web]'.
    """
    try:
        from alpromp.serve import serve as run_server
    except ImportError as exc:
        raise click.ClickException(
            f"the web page needs the 'web' extra ({exc}): pip install 'alpromp[web]'"
        ) from None
    run_server(directory, host=host, port=port, announce=click.echo)

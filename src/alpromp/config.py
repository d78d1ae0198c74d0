"""Session configuration: the YAML file a teaching session is created from, checked.

:func:`load_config` reads the file (PyYAML's safe loader, after checking that its aliases do not
expand it beyond :data:`MAX_CONFIG_VALUES` values); :func:`learner_kwargs_from_config`
splits it into the learner's keyword arguments and the session's own options (``name``,
``description``, ``snapshot_every``, ``footprint``, ``answer_tolerance``, ``trim_rest``,
``grasp_distance``, ``robot``), checking the task
region (numbers or expressions like ``-pi`` and ``pi/2``, ``lo < hi``, no unknown keys, with a
"did you mean") and the options. ``examples/task.yaml`` documents every key. :class:`alpromp.store.Session`
validates the learner parameters themselves when it creates a session.
"""

from __future__ import annotations

import contextlib
import difflib
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from alpromp._validation import parse_angle
from alpromp.compat import upgrade_config
from alpromp.context_types import context_type_names, get_context_type
from alpromp.errors import SessionError

__all__ = [
    "DEFAULT_SNAPSHOT_EVERY",
    "ROBOT_KEYS",
    "SESSION_KEYS",
    "learner_kwargs_from_config",
    "load_config",
    "robot_options",
]

#: The session's own options in a configuration (everything else is the learner's).
SESSION_KEYS = (
    "name",
    "description",
    "snapshot_every",
    "footprint",
    "answer_tolerance",
    "trim_rest",
    "grasp_distance",
    "robot",
)
#: The keys of the ``robot:`` section (:func:`robot_options`).
ROBOT_KEYS = (
    "model",
    "end_effector",
    "base",
    "tool_offset",
    "home",
    "max_joint_velocity",
    "max_slowdown",
    "table_height",
    "object",
    "grasp_segment",
    "position_tolerance",
    "orientation_tolerance",
)
#: Events between two snapshots, unless the configuration says otherwise.
DEFAULT_SNAPSHOT_EVERY = 20
#: Longest configuration file (characters), and most values it may expand to: YAML aliases can
#: make a file of a few hundred bytes expand to billions of values (a "billion laughs").
MAX_CONFIG_CHARS = 2**20
MAX_CONFIG_VALUES = 100_000


def _number(value: Any, what: str) -> float:
    """A float from a number or an expression like ``pi``, ``-pi``, ``pi/2``, ``2*pi``."""
    if isinstance(value, bool):
        raise ValueError(f"{what}: expected a number, got {value!r}")
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, str):
        with contextlib.suppress(ValueError):
            return parse_angle(value)
    raise ValueError(f"{what}: expected a number (or e.g. 'pi/2'), got {value!r}")


def _expanded_size(root: Any) -> int:
    """How many values a composed YAML document becomes once its aliases are expanded (each
    alias counts as a copy of its anchor's node), counted without expanding them; a recursive
    alias counts as too many."""
    import yaml

    sizes: dict[int, int] = {}

    def size(node: Any) -> int:
        key = id(node)
        if key in sizes:
            if sizes[key] < 0:  # met again inside itself: an infinite document
                return MAX_CONFIG_VALUES + 1
            return sizes[key]
        sizes[key] = -1
        children: list[Any] = []
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [n for pair in node.value for n in pair]
        total = 1
        for child in children:
            total = min(total + size(child), MAX_CONFIG_VALUES + 1)
        sizes[key] = total
        return total

    return 0 if root is None else size(root)


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a YAML (or JSON) session configuration file.

    Parameters
    ----------
    path : str or Path
        The file; see ``examples/task.yaml`` for the documented keys.

    Returns
    -------
    dict
    """
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SessionError(f"{path}: cannot read configuration ({exc.strerror})") from None
    if len(text) > MAX_CONFIG_CHARS:
        raise SessionError(f"{path}: longer than {MAX_CONFIG_CHARS // 2**10} KiB; not a configuration")
    loader = yaml.SafeLoader(text)
    try:  # composed once: its size is counted before the document is built from it
        node = loader.get_single_node()
        if _expanded_size(node) > MAX_CONFIG_VALUES:
            raise SessionError(
                f"{path}: the configuration expands to more than {MAX_CONFIG_VALUES} values "
                "(YAML aliases repeating others?)"
            )
        cfg = None if node is None else loader.construct_document(node)
    except yaml.YAMLError as exc:
        raise SessionError(f"{path}: invalid YAML ({exc})") from None
    finally:
        loader.dispose()
    if cfg is None:
        cfg = {}
    if not isinstance(cfg, dict):
        raise SessionError(f"{path}: the configuration must be a mapping")
    robot = cfg.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("model"), str):
        model = Path(robot["model"]).expanduser()
        if not model.is_absolute():  # relative to the configuration file
            cfg["robot"] = {**robot, "model": str(path.resolve().parent / model)}
    return cfg


def learner_kwargs_from_config(config: Mapping[str, Any]) -> tuple[dict[str, Any], dict]:
    """Split a user configuration into learner keyword arguments and session options.

    Parameters
    ----------
    config : mapping
        ``region`` (mapping with ``x``, ``y`` and optionally ``yaw``, each ``[lo, hi]``;
        numbers or expressions like ``-pi``; for another context type a bound per dimension,
        a periodic one optional), ``context`` (``{type: NAME, region: {...}}``: the registered
        context type of :mod:`alpromp.context_types`, default ``planar``, and optionally its
        region there instead of at the top level), ``strategy`` (a name of :mod:`alpromp.strategies`),
        ``seed``, ``object_height``, ``n_initial`` and any other learner parameter at the top
        level or under ``hyper``;
        session options ``name``, ``description``, ``snapshot_every``, ``footprint`` (the
        object's outline seen from above, ``[x_min, x_max, y_min, y_max]`` in its own frame,
        metres; drawn on the pictures) and ``answer_tolerance`` (``[metres, radians]``: how
        near a demonstration or infeasible label must be to a proposal to answer it),
        ``trim_rest`` and ``grasp_distance`` (metres, > 0: how far a demonstration's grasp may
        lie from the object, see :meth:`alpromp.store.Session.add`), ``robot`` (the robot's
        check of a plan, :func:`robot_options`); ``stop`` (``{success:
        0.95}``: stop once the predicted success over the region reaches 0.95; ``{success: 0.95,
        confidence: 0.8}``: once it is at least 0.95 with probability 0.8; ``{max_greatest_
        mahalanobis: 3.0}``: the paper's rule) sets the learner's ``stop_success``,
        ``stop_confidence`` / ``stop_threshold``.

    Returns
    -------
    learner_kwargs : dict
        Keyword arguments for the learner; ``region`` is a plain dict of ``(lo, hi)`` tuples
        (planar), or ``{"type": NAME, "bounds": {...}}`` for another context type.
        A configuration of an earlier version (``task_region`` for ``region``) is read in
        today's spelling (:func:`alpromp.compat.upgrade_config`).
    options : dict
        Session options.
    """
    try:
        config = upgrade_config(config)
    except ValueError as exc:
        raise SessionError(f"config: {exc}") from None
    options = {k: config.pop(k) for k in SESSION_KEYS if k in config}
    hyper = config.pop("hyper", None) or {}
    if not isinstance(hyper, Mapping):
        raise SessionError("config: 'hyper' must be a mapping of learner parameters")
    dup = set(hyper) & set(config)
    if dup:
        raise SessionError(f"config: parameter(s) {sorted(dup)} given twice (top level and hyper)")
    kwargs = {**config, **hyper}
    if "stop" in kwargs:
        kwargs.update(_stop(kwargs.pop("stop")))
    kind = _context_type(kwargs)
    if "region" not in kwargs:
        what = "x, y, yaw" if kind.name == "planar" else ", ".join(kind.dimensions)
        raise SessionError(f"config: 'region' (the task region {what}) is required")
    region = kwargs["region"]
    if kind.name == "planar":
        kwargs["region"] = _planar_region(region)
    else:
        kwargs["region"] = {"type": kind.name, "bounds": _bounds(region, kind)}
    snapshot_every = options.get("snapshot_every", DEFAULT_SNAPSHOT_EVERY)
    if not isinstance(snapshot_every, int) or isinstance(snapshot_every, bool) or (snapshot_every < 0):
        raise SessionError("config: snapshot_every must be a non-negative integer (0: off)")
    options["snapshot_every"] = snapshot_every
    if not isinstance(options.setdefault("trim_rest", False), bool):
        raise SessionError(f"config: trim_rest must be true or false, got {options['trim_rest']!r}")
    if options.get("footprint") is not None:
        options["footprint"] = _footprint(options["footprint"])
    if options.get("answer_tolerance") is not None:
        options["answer_tolerance"] = _answer_tolerance(options["answer_tolerance"])
    if options.get("grasp_distance") is not None:
        options["grasp_distance"] = _grasp_distance(options["grasp_distance"])
    if options.get("robot") is not None:
        options["robot"] = robot_options(options["robot"])
    return kwargs, options


def _context_type(kwargs: dict[str, Any]) -> Any:
    """The ``context`` option (``{type: planar-height, region: {...}}``) taken out of ``kwargs``:
    its context type (planar without one); its region, if given there, becomes ``region``."""
    context = kwargs.pop("context", None)
    if context is None:
        return get_context_type("planar")
    msg = "config: context must be a mapping such as {type: planar-height, region: {x: [..], ...}}"
    if not isinstance(context, Mapping):
        raise SessionError(msg)
    unknown = sorted(set(context) - {"type", "region"})
    if unknown:
        raise SessionError(f"config: unknown context key(s) {unknown} (the keys are type and region)")
    name = context.get("type", "planar")
    if name not in context_type_names():
        close = difflib.get_close_matches(str(name), list(context_type_names()), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise SessionError(
            f"config: unknown context type {name!r}{hint} (registered: {', '.join(context_type_names())}; "
            "a type of your own must be registered, with alpromp.context_types.register_context_type, "
            "in the program that opens the session)"
        )
    if "region" in context:
        if "region" in kwargs:
            raise SessionError("config: the region is given twice (region and context.region)")
        kwargs["region"] = context["region"]
    return get_context_type(name)


def _bound(key: str, bounds: Any) -> tuple[float, float]:
    """One region bound ``[lo, hi]`` checked."""
    try:
        lo, hi = (_number(b, f"config: region.{key}") for b in bounds)
    except (TypeError, ValueError) as exc:
        msg = str(exc) if "region" in str(exc) else f"config: region.{key} must be [lo, hi]"
        raise SessionError(msg) from None
    if not lo < hi:
        raise SessionError(f"config: region.{key} must have lo < hi, got [{lo}, {hi}]")
    return (lo, hi)


def _unknown_keys(region: Mapping, keys: tuple[str, ...]) -> None:
    words = f"{', '.join(keys[:-1])} and {keys[-1]}"
    for key in region:
        if key not in keys:
            close = difflib.get_close_matches(str(key), list(keys), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise SessionError(f"config: unknown region key {key!r} (the keys are {words}){hint}")


def _planar_region(region: Any) -> dict[str, tuple[float, float]]:
    """The planar region ``{x, y[, yaw]}`` checked, as given."""
    if not isinstance(region, Mapping):
        raise SessionError("config: 'region' must be a mapping with keys x, y and yaw")
    _unknown_keys(region, ("x", "y", "yaw"))
    clean = {str(key): _bound(key, bounds) for key, bounds in region.items()}
    for key in ("x", "y"):
        if key not in clean:
            raise SessionError(f"config: region.{key} is required")
    return clean


def _bounds(region: Any, kind: Any) -> dict[str, tuple[float, float]]:
    """The region of a context type ``kind`` checked: a bound per dimension (a periodic one may
    be left out: all of its values)."""
    if not isinstance(region, Mapping):
        raise SessionError(f"config: 'region' must be a mapping with keys {', '.join(kind.dimensions)}")
    _unknown_keys(region, kind.dimensions)
    clean = {str(key): _bound(key, bounds) for key, bounds in region.items()}
    try:
        kind.region(clean)
    except ValueError as exc:
        raise SessionError(f"config: region: {exc}") from None
    return clean


#: The keys of ``stop:`` and the learner parameters they set.
STOP_KEYS = {
    "success": "stop_success",
    "confidence": "stop_confidence",
    "max_greatest_mahalanobis": "stop_threshold",
}


def _stop(value: Any) -> dict[str, float]:
    """The ``stop`` option (``{success: 0.95}`` and/or ``{max_greatest_mahalanobis: 3.0}``) as
    learner parameters."""
    msg = (
        "config: stop must be a mapping such as {success: 0.95} "
        "(keys: success, confidence, max_greatest_mahalanobis)"
    )
    if not isinstance(value, Mapping) or not value:
        raise SessionError(msg)
    out = {}
    for key, number in value.items():
        if key not in STOP_KEYS:
            close = difflib.get_close_matches(str(key), list(STOP_KEYS), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise SessionError(f"config: unknown stop key {key!r}{hint} ({msg[8:]})")
        if isinstance(number, bool) or not isinstance(number, int | float):
            raise SessionError(f"config: stop.{key} must be a number, got {number!r}")
        if key == "success" and not 0.0 < number < 1.0:
            raise SessionError(f"config: stop.success must lie strictly between 0 and 1, got {number!r}")
        if key == "confidence" and not 0.5 <= number < 1.0:
            raise SessionError(f"config: stop.confidence must lie in [0.5, 1), got {number!r}")
        out[STOP_KEYS[key]] = float(number)
    if "stop_confidence" in out and "stop_success" not in out:
        raise SessionError("config: stop.confidence needs stop.success (the success to be confident of)")
    return out


def _numbers(value: Any, n: int, msg: str, what: str) -> list[float]:
    """``n`` finite numbers (or pi expressions) from a list option, or ``SessionError(msg)``."""
    if isinstance(value, str | bytes) or not isinstance(value, list | tuple) or len(value) != n:
        raise SessionError(msg)
    try:
        numbers = [_number(v, what) for v in value]
    except ValueError as exc:
        raise SessionError(str(exc)) from None
    if not all(math.isfinite(v) for v in numbers):
        raise SessionError(f"{msg}; got {value!r}")
    return numbers


def _answer_tolerance(value: Any) -> list[float]:
    """The ``answer_tolerance`` option checked: ``[metres, radians]``, finite and >= 0."""
    msg = "config: answer_tolerance must be [metres, radians], two numbers >= 0 (e.g. [0.02, 0.05])"
    tol = _numbers(value, 2, msg, "config: answer_tolerance")
    if min(tol) < 0:
        raise SessionError(f"{msg}; got {value!r}")
    return tol


def _grasp_distance(value: Any) -> float:
    """The ``grasp_distance`` option checked: metres, finite and > 0."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and 0 < value < math.inf
    if not ok:
        raise SessionError(
            f"config: grasp_distance must be a number of metres > 0 (e.g. 0.25); got {value!r}"
        )
    return float(value)


def _footprint(value: Any) -> list[float]:
    """The ``footprint`` option checked: ``[x_min, x_max, y_min, y_max]`` (m, object frame)."""
    msg = "config: footprint must be [x_min, x_max, y_min, y_max] (metres, in the object's frame)"
    box = _numbers(value, 4, msg, "config: footprint")
    if not (box[0] < box[1] and box[2] < box[3]):
        raise SessionError(f"{msg}, with x_min < x_max and y_min < y_max; got {value!r}")
    return box


def _positive(value: Any, what: str, minimum: float = 0.0, maximum: float = math.inf) -> float:
    """A finite number in ``(minimum, maximum]`` (``[1, ...)`` for ``minimum=1``), or ``SessionError``."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    low_ok = ok and (value >= minimum if minimum == 1.0 else value > minimum)
    if not (low_ok and value <= maximum):
        bound = (
            ">= 1"
            if minimum == 1.0
            else f"> {minimum:g}" + ("" if maximum == math.inf else f" and <= {maximum:g}")
        )
        raise SessionError(f"config: robot.{what} must be a number {bound}; got {value!r}")
    return float(value)


def robot_options(value: Any) -> dict[str, Any]:
    """The ``robot:`` section checked: your robot's model and the scene of its plan check
    (:class:`alpromp.robot.RobotCheck`).

    Keys: ``model`` (required: an MJCF ``.xml`` or URDF ``.urdf`` file; a relative path is
    relative to the configuration file when read by :func:`load_config`, else to the current
    directory; stored absolute), ``end_effector`` (required: a site or body / URDF link),
    ``base`` (a body; default the model's world frame), ``tool_offset`` (a pose
    ``[x, y, z, qw, qx, qy, qz]`` in the end-effector frame), ``home`` (joint positions, rad or
    m, where IK starts), ``max_joint_velocity`` (a number or one per joint, rad/s or m/s, > 0),
    ``max_slowdown`` (>= 1), ``table_height`` (z of the table top in the base frame, m),
    ``object`` (``{size: [size_x, size_y, size_z], center: [x, y, z]}``: the object's box, full
    extents, centred at ``center`` in the object frame, m), ``grasp_segment`` (share of the plan's
    duration, at its end, where the hand may touch the object, in ``[0, 1]``),
    ``position_tolerance`` (m) and ``orientation_tolerance`` (rad, or e.g. ``pi/60``).
    Whether the model loads and names the end effector is checked when the check is built.
    """
    if not isinstance(value, Mapping):
        raise SessionError("config: robot must be a mapping with at least model and end_effector")
    for key in value:
        if key not in ROBOT_KEYS:
            close = difflib.get_close_matches(str(key), ROBOT_KEYS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise SessionError(
                f"config: unknown robot key {key!r}{hint} (the keys are {', '.join(ROBOT_KEYS)})"
            )
    out: dict[str, Any] = {}
    for key in ("model", "end_effector"):
        if not isinstance(value.get(key), str) or not value[key].strip():
            raise SessionError(f"config: robot.{key} is required (a {'file' if key == 'model' else 'name'})")
    model = Path(value["model"]).expanduser()
    model = model if model.is_absolute() else Path.cwd() / model
    if not model.is_file():
        raise SessionError(f"config: robot.model {model}: no such file")
    out["model"] = str(model)
    out["end_effector"] = value["end_effector"]
    if value.get("base") is not None:
        if not isinstance(value["base"], str) or not value["base"]:
            raise SessionError(f"config: robot.base must be a body's name, got {value['base']!r}")
        out["base"] = value["base"]
    if value.get("tool_offset") is not None:
        out["tool_offset"] = _numbers(
            value["tool_offset"],
            7,
            "config: robot.tool_offset must be a pose [x, y, z, qw, qx, qy, qz]",
            "config: robot.tool_offset",
        )
    if value.get("home") is not None:
        home = value["home"]
        if not isinstance(home, list | tuple) or not home:
            raise SessionError("config: robot.home must be a list of joint positions")
        out["home"] = _numbers(
            home, len(home), "config: robot.home must be a list of joint positions", "config: robot.home"
        )
    speed = value.get("max_joint_velocity")
    if speed is not None:
        if isinstance(speed, list | tuple):
            msg = "config: robot.max_joint_velocity must be a number or a list of numbers > 0 (rad/s)"
            if not speed:
                raise SessionError(msg)
            out["max_joint_velocity"] = [
                _positive(v, "max_joint_velocity") for v in _numbers(speed, len(speed), msg, msg)
            ]
        else:
            out["max_joint_velocity"] = _positive(
                _number_or_fail(speed, "max_joint_velocity"), "max_joint_velocity"
            )
    if value.get("max_slowdown") is not None:
        out["max_slowdown"] = _positive(value["max_slowdown"], "max_slowdown", minimum=1.0)
    if value.get("table_height") is not None:
        out["table_height"] = _numbers(
            [value["table_height"]],
            1,
            "config: robot.table_height must be a number (m)",
            "config: robot.table_height",
        )[0]
    if value.get("grasp_segment") is not None:
        g = value["grasp_segment"]
        if isinstance(g, bool) or not isinstance(g, int | float) or not 0.0 <= g <= 1.0:
            raise SessionError(
                f"config: robot.grasp_segment must be a share of the duration in [0, 1]; got {g!r}"
            )
        out["grasp_segment"] = float(g)
    if value.get("position_tolerance") is not None:
        out["position_tolerance"] = _positive(value["position_tolerance"], "position_tolerance")
    if value.get("orientation_tolerance") is not None:
        angle = _number_or_fail(value["orientation_tolerance"], "orientation_tolerance")
        out["orientation_tolerance"] = _positive(angle, "orientation_tolerance", maximum=math.pi)
    if value.get("object") is not None:
        out["object"] = _robot_object(value["object"])
    return out


def _number_or_fail(value: Any, what: str) -> float:
    try:
        return _number(value, f"config: robot.{what}")
    except ValueError as exc:
        raise SessionError(str(exc)) from None


def _robot_object(value: Any) -> dict[str, list[float]]:
    """``robot.object`` checked: ``{size: [sx, sy, sz] (> 0), center: [x, y, z]}`` (m)."""
    msg = (
        "config: robot.object must be {size: [size_x, size_y, size_z], center: [x, y, z]} "
        "(metres, object frame)"
    )
    if not isinstance(value, Mapping) or "size" not in value or set(value) - {"size", "center"}:
        raise SessionError(msg)
    size = _numbers(value["size"], 3, msg, "config: robot.object.size")
    if min(size) <= 0:
        raise SessionError(f"{msg}, sizes > 0; got {value['size']!r}")
    out = {"size": size}
    if value.get("center") is not None:
        out["center"] = _numbers(value["center"], 3, msg, "config: robot.object.center")
    return out

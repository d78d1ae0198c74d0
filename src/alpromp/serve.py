"""A web page for the teacher standing at the robot (``alpromp session serve``).

The page shows one teaching session: a top-down picture of the table (task region, current
acquisition heatmap, demonstrated and infeasible contexts, the pending proposals drawn as the
object's footprint turned by its yaw) beside the map of the predicted chance of success, the
status and the history of events. Its actions -- propose next, upload a demonstration file,
mark a proposal infeasible, record a practice trial, plan for a typed pose and download the
trajectory -- call the same :class:`alpromp.store.Session` methods as the
``alpromp session`` commands, so the event log stays the one truth.

Every request opens the session, acts and closes it again (a change takes the session's lock
only for that moment; a view opens it read-only), so ``alpromp session ...`` commands can change
the session while the page is open; the page asks for the event count every
:data:`POLL_SECONDS` and redraws when it changed.

Safety
------
* :func:`serve` binds to ``127.0.0.1`` by default. The app then answers only requests whose
  ``Host`` is a loopback name (no DNS rebinding from a web site the teacher visits).
* Binding to another interface makes :func:`serve` create a random token and print the link
  that carries it; every request must then carry the token (the link sets a cookie).
* Requests that change something must carry the header ``X-Alpromp-Request: 1``, which the
  page's script sends and a form on another web site cannot (no cross-site request forgery).
* An upload may be at most :data:`MAX_UPLOAD_BYTES`; it is saved under a name chosen here
  (only its extension is kept, and only one that ``alpromp session add`` reads) in a fresh
  temporary folder, read and validated (:func:`alpromp.formats.read_demo`, before the session is
  taken; an HDF5 file in a child process within :data:`HDF5_READ_SECONDS`), added with
  :meth:`Session.add` and deleted. Nothing from a request becomes a path.
* A redirect (the token link's) leads only to one of the page's own paths.
* Errors are shown as the message the CLI prints, never as a traceback; a bad file is a 400.
  See ``SECURITY.md``.
"""

from __future__ import annotations

import contextlib
import functools
import hmac
import html
import io
import ipaddress
import json
import logging
import math
import re
import secrets
import socket
import tempfile
import threading
from collections.abc import Awaitable, Callable, Iterator
from pathlib import Path, PurePosixPath
from typing import Any
from urllib.parse import urlencode

import numpy as np
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import FormData, MutableHeaders, UploadFile
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles
from starlette.templating import Jinja2Templates
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from alpromp import formats, picture
from alpromp._isolation import IsolatedCallError, call_isolated
from alpromp.context import OutsideRegionError
from alpromp.context_types import ContextType, region_from_dict, type_of
from alpromp.demonstration import QUAT_ORDERS, DemoFormatError, Demonstration, GraspDistanceError
from alpromp.display import check_words, format_success, plan_metadata, plan_summary, status_words
from alpromp.errors import DuplicateDemonstrationError, MissingContextError
from alpromp.formats import write_csv
from alpromp.store import Event, Session, SessionError, SessionLockedError, symmetry_of

__all__ = ["MAX_UPLOAD_BYTES", "POLL_SECONDS", "create_app", "serve", "is_loopback", "error_message"]

#: Largest upload (the whole request) the page accepts, in bytes.
MAX_UPLOAD_BYTES = 20 * 2**20
#: How long an uploaded HDF5 file may take to read (in a child process, see ``_read_upload``).
HDF5_READ_SECONDS = 30.0
#: Largest request of the other actions (a few form fields), in bytes.
MAX_FORM_BYTES = 64 * 2**10
#: How often the page asks whether the session changed (seconds).
POLL_SECONDS = 2.0
#: Heatmap resolution of the picture (cells per axis), yaw values per cell and the picture's
#: width (px: the page's largest width for it, app.css).
MAP_GRID, MAP_N_YAW, MAP_WIDTH = 40, 8, 715
#: The page's pictures (see :func:`alpromp.picture.session_map`) and their paths.
MAPS = {"acquisition": "/map.png", "success": "/success.png"}
#: Largest batch size "propose next" asks for.
MAX_BATCH_SIZE = 20
#: Header that every changing request must carry (a cross-site form cannot send it).
ACTION_HEADER = "x-alpromp-request"

#: The Options checkbox of each form that accepts a context outside the task region (the
#: templates show these labels, and region errors name them, :func:`_hints`).
OUTSIDE_BOXES = {
    "upload": "accept a context outside the task region",
    "practice": "practised outside the task region",
    "plan": "plan outside the task region",
}
#: The upload form's other Options checkboxes: add a copy of a logged demonstration, add a grasp
#: far from the object (the template shows these labels, and the refusals name them).
UPLOAD_BOXES = {
    "duplicate": "accept a copy of a logged demonstration",
    "force": "force: accept a grasp far from the object",
}
_WEB = Path(__file__).with_name("web")
_SAFE_SUFFIX = re.compile(r"\.[A-Za-z0-9]{1,10}")
_log = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------


class RequestError(Exception):
    """A request that is refused with a message for the page (and an HTTP status)."""

    def __init__(self, message: str, status: int = 400):
        super().__init__(message)
        self.message, self.status = message, status


def error_message(exc: BaseException) -> str:
    """The message ``alpromp session`` prints for ``exc`` (without its ``Error:`` prefix).

    Library errors (:class:`~alpromp.demonstration.DemoFormatError`,
    :class:`~alpromp.store.SessionError`, ``ValueError``, ``OSError``) are shown as they are;
    anything else with its type's name, as ``alpromp.cli.session`` does.
    """
    if isinstance(exc, RequestError):
        return exc.message
    if isinstance(exc, DemoFormatError | SessionError | ValueError | OSError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


def _status_code(exc: BaseException) -> int:
    if isinstance(exc, RequestError):
        return exc.status
    if isinstance(exc, SessionLockedError):
        return 409
    if isinstance(exc, DemoFormatError | SessionError | ValueError | OSError):
        return 400
    return 500


def _json_errors(fn: Callable[[Request], Awaitable[Response]]) -> Callable[[Request], Awaitable[Response]]:
    """Answer an endpoint's exceptions with ``{"error": message}`` (never a traceback)."""

    @functools.wraps(fn)
    async def wrapper(request: Request) -> Response:
        try:
            return await fn(request)
        except Exception as exc:
            status = _status_code(exc)
            if status == 500:
                _log.exception("unexpected error in %s %s", request.method, request.url.path)
            return JSONResponse({"error": error_message(exc)}, status_code=status)

    return wrapper


def _quoted(label: str) -> str:
    """A control's label in typographic quotes, as the page's messages name it."""
    return f"\u201c{label}\u201d"


def _hints(form: str | None) -> dict[type[Exception], str]:
    """How the page words the way past each refusal it has a control for, after the refusal's
    ``problem`` (``alpromp session`` names its flags instead): the checkboxes of ``form``
    (:data:`OUTSIDE_BOXES`, :data:`UPLOAD_BOXES`); for None (marking a proposal infeasible,
    which has none) the command that can."""
    if form is None:
        cli = "`alpromp session infeasible --allow-outside`"
        outside = f". The page marks only poses in the task region; {cli} if it is meant"
    else:
        outside = f". Tick {_quoted(OUTSIDE_BOXES[form])} under Options if it is meant"
    duplicate, force = (_quoted(UPLOAD_BOXES[k]) for k in ("duplicate", "force"))
    return {
        OutsideRegionError: outside,
        DuplicateDemonstrationError: f"; tick {duplicate} under Options to add it again",
        GraspDistanceError: f"; tick {force} under Options to add it anyway",
        MissingContextError: "; type its pose (x, y, yaw) in the upload form",
    }


def _page_message(exc: BaseException, form: str | None) -> str:
    """The message of ``exc`` on the page: a refusal names ``form``'s control (:func:`_hints`)."""
    for kind, hint in _hints(form).items():
        if isinstance(exc, kind):
            return f"{exc.problem}{hint}"  # type: ignore[attr-defined]
    return error_message(exc)


@contextlib.contextmanager
def _page_controls(form: str | None) -> Iterator[None]:
    """Session errors worded for the page: a refusal names ``form``'s control (:func:`_hints`),
    not the CLI flag."""
    try:
        yield
    except (SessionError, ValueError) as exc:
        raise RequestError(_page_message(exc, form), _status_code(exc)) from None


# --------------------------------------------------------------------------------------------
# request parsing
# --------------------------------------------------------------------------------------------


async def _body(request: Request, limit: int) -> bytes:
    """The request body, refused (413) as soon as it is known to exceed ``limit`` bytes."""
    what = f"the request is larger than {limit / 2**20:.3g} MiB"
    if limit >= MAX_UPLOAD_BYTES:
        what = (
            f"the file is larger than {limit / 2**20:.0f} MiB, the largest demonstration file "
            "the page accepts (use `alpromp session add` for larger ones); nothing was changed"
        )
    length = request.headers.get("content-length", "")
    if length.isdigit() and int(length) > limit:
        raise RequestError(what, 413)
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise RequestError(what, 413)
        chunks.append(chunk)
    return b"".join(chunks)


async def _form(request: Request, limit: int = MAX_FORM_BYTES) -> FormData:
    """The request's form (URL-encoded or multipart), read within ``limit`` bytes."""
    body = await _body(request, limit)
    sent = False

    async def receive() -> Message:
        nonlocal sent
        if sent:
            return {"type": "http.disconnect"}
        sent = True
        return {"type": "http.request", "body": body, "more_body": False}

    try:
        return await Request(request.scope, receive).form(max_files=1, max_fields=16)
    except HTTPException as exc:
        raise RequestError(f"malformed form: {exc.detail}") from None


def _text(form: FormData, key: str) -> str:
    value = form.get(key)
    return value.strip() if isinstance(value, str) else ""


def _flag(form: FormData, key: str) -> bool:
    return _text(form, key).lower() in ("1", "true", "on", "yes")


def _field(dimension: str, unit: str) -> str:
    """The form field of a context's dimension: its name for a position (metres), ``NAME_deg``
    for an angle (degrees, as the page shows angles)."""
    return dimension if unit == "m" else f"{dimension}_deg"


def _pose_fields(kind: ContextType) -> list[dict[str, str]]:
    """The page's pose fields of a context type (``x [m]``, ``y [m]``, ``yaw [°]`` for the planar
    one): ``name`` (the form field), ``id`` (suffix of the element id), ``label``."""
    return [
        {"name": _field(d, u), "id": d, "label": f"{d} [{'m' if u == 'm' else '°'}]"}
        for d, u in zip(kind.dimensions, kind.units, strict=True)
    ]


def _context_from(form: FormData, kind: ContextType) -> np.ndarray:
    """The context given as ``context`` (comma-separated, angles in radians, as ``--context`` and
    the proposals' buttons give it: ``x,y,yaw`` for the planar type) or typed in the pose fields
    (:func:`_pose_fields`: positions in metres, angles in degrees, converted here)."""
    text = _text(form, "context")
    if text:
        return kind.parse(text, source="context")
    fields = [_field(d, u) for d, u in zip(kind.dimensions, kind.units, strict=True)]
    parts = [_text(form, k) for k in fields]
    if not all(parts):
        metres = [d for d, u in zip(kind.dimensions, kind.units, strict=True) if u == "m"]
        angles = [d for d, u in zip(kind.dimensions, kind.units, strict=True) if u == "rad"]
        words = f"{', '.join(metres)} (metres)" + (f" and {', '.join(angles)} (degrees)" if angles else "")
        raise RequestError(f"give the object pose: {words}")
    values = []
    for d, u, part in zip(kind.dimensions, kind.units, parts, strict=True):
        if u == "m":
            values.append(part)
            continue
        try:
            degrees = float(part)
        except ValueError:
            raise RequestError(f"{d}: give it in degrees, e.g. 45 or -90, got {part!r}") from None
        if not math.isfinite(degrees):
            raise RequestError(f"{d}: give it in degrees, e.g. 45 or -90, got {part!r}")
        values.append(repr(math.radians(degrees)))
    return kind.parse(",".join(values), source="context")


def _quat_order(value: str, *, allow_none: bool) -> str | None:
    if not value and allow_none:
        return None
    if value not in QUAT_ORDERS:
        raise RequestError(f"quaternion order must be one of {', '.join(QUAT_ORDERS)}, got {value!r}")
    return value


def _display_name(filename: str | None) -> str:
    """The uploaded file's own name (no folders, no control characters), for messages and the log."""
    name = PurePosixPath((filename or "").replace("\\", "/")).name
    name = "".join(ch for ch in name if ch.isprintable())[:120]
    return name or "upload"


# --------------------------------------------------------------------------------------------
# views
# --------------------------------------------------------------------------------------------


def _fmt_context(c: Any, kind: ContextType) -> str:
    """A context in words: ``x 0.500 m, y 0.000 m, yaw 45.0° (0.785 rad)``."""
    return ", ".join(
        f"{d} {v:.3f} m" if u == "m" else f"{d} {math.degrees(v):.1f}° ({v:.3f} rad)"
        for d, u, v in zip(kind.dimensions, kind.units, map(float, c), strict=True)
    )


def _fmt_context_short(c: Any, kind: ContextType) -> str:
    """A context in few words: positions in metres, then angles in degrees (``0.500, 0.000 m; 45.0°``)."""
    values = [float(v) for v in c]
    metres = [f"{v:.3f}" for v, u in zip(values, kind.units, strict=True) if u == "m"]
    angles = [f"{math.degrees(v):.1f}°" for v, u in zip(values, kind.units, strict=True) if u == "rad"]
    return f"{', '.join(metres)} m" + (f"; {', '.join(angles)}" if angles else "")


def _status_view(st: dict[str, Any], config: dict[str, Any]) -> list[dict[str, str]]:
    """Rows (label, value, note, css class) of the status panel, as ``session status`` words them."""
    words = status_words(st, config.get("learner_params", {}))
    stop = bool(st.get("stop"))
    rows = [
        ("Configuration", str(st.get("configuration")), "alpromp session config shows every parameter"),
        ("Object yaw", *_yaw_range_view(config.get("learner_params", {}))),
        ("Context", *_context_view(config.get("learner_params", {}))),
        ("Demonstrations", str(st.get("n_demos")), ""),
        ("ProMPs", str(st.get("n_promps")), ""),
        ("Infeasible", str(st.get("n_infeasible")), ""),
        ("Proposals", str(st.get("n_proposals")), f"{len(st.get('pending', []))} pending"),
        ("Practice trials", str(st.get("n_practice", 0)), ""),
        ("Max Greatest Mahalanobis Distance", words["max_greatest_mahalanobis"], ""),
        ("Estimated coverage", words["coverage"], ""),
        ("Predicted success over the region", words["success"], ""),
        ("Stopping criterion", words["stop"], words["stop_rules"]),
    ]
    view = [{"label": a, "value": b, "note": c, "cls": ""} for a, b, c in rows]
    view[-1]["cls"] = "met" if stop else "not-met"
    return view


def _context_view(params: dict[str, Any]) -> tuple[str, str]:
    """The status row of the context type: its name and dimensions."""
    kind = _type_of_params(params)
    return kind.name, f"({', '.join(kind.dimensions)})" + (f": {kind.label}" if kind.label else "")


def _type_of_params(params: dict[str, Any]) -> ContextType:
    """The context type of stored learner parameters (their task region's)."""
    return type_of(region_from_dict(params["task_region"]))


def _yaw_range_view(params: dict[str, Any]) -> tuple[str, str]:
    """The status row of the yaws proposals lie in (degrees), and the object's symmetry."""
    n = symmetry_of(params)
    region = region_from_dict(params["task_region"])
    heading = _type_of_params(params).heading
    if heading is None:
        return "no yaw", ""
    canonical = region.canonical_region(n)
    low, high = (math.degrees(v) for v in (canonical.low[heading], canonical.high[heading]))
    turned = (
        f"symmetry {n}: the object is the same turned by {360 / n:.4g}\u00b0; poses are taken into this range"
    )
    return f"{low:.4g}\u00b0 to {high:.4g}\u00b0", "" if n == 1 else turned


def _event_view(e: Event, retractions: dict[int, int], kind: ContextType) -> dict[str, Any]:
    """One history row (``retractions``: :meth:`Session.retractions`); ``retractable`` where its
    row offers the undo button."""
    date, _, time = e.created_at[:19].partition("T")
    by = retractions.get(e.seq)
    when = {
        "date": date,
        "time": time,
        "retracted_by": by,
        "retractable": e.kind in ("demonstration", "infeasible", "practice") and by is None,
    }
    if e.kind == "proposal":
        contexts = np.asarray(e.data.get("contexts", []), dtype=float).reshape(-1, kind.dim)
        return {
            "seq": e.seq,
            **when,
            "kind": "proposal",
            "label": "proposed",
            "poses": [_fmt_context_short(c, kind) for c in contexts],
            "detail": f"batch of {len(contexts)}",
        }
    if e.kind == "demonstration":
        res = e.data.get("result") or {}
        if res.get("is_new"):
            what = f"new ProMP {res.get('promp_index')}"
        else:
            distance = float(res.get("distance", float("nan")))
            what = f"ProMP {res.get('promp_index')} took it (distance {distance:.3g})"
        source = e.data.get("source")
        return {
            "seq": e.seq,
            **when,
            "kind": "demonstration",
            "label": "demonstrated",
            "poses": [_fmt_context_short(e.context, kind)],
            "detail": what + (f"; file {source}" if source else ""),
        }
    if e.kind == "practice":
        plan = e.data.get("plan") or {}
        return {
            "seq": e.seq,
            **when,
            "kind": "practice",
            "label": "practised",
            "poses": [_fmt_context_short(e.context, kind)],
            "detail": (
                f"{'succeeded' if e.data.get('success') else 'failed'}: the plan of ProMP "
                f"{plan.get('promp_index')} (predicted success {format_success(plan.get('p_success'))})"
            ),
        }
    if e.kind == "retraction":
        return {
            "seq": e.seq,
            **when,
            "kind": "retraction",
            "label": "retracted",
            "poses": [],
            "detail": f"takes back event {e.data.get('retracts')}",
        }
    return {
        "seq": e.seq,
        **when,
        "kind": e.kind,
        "label": "infeasible" if e.kind == "infeasible" else e.kind,
        "poses": [] if e.context is None else [_fmt_context_short(e.context, kind)],
        "detail": "cannot be demonstrated" if e.kind == "infeasible" else "",
    }


# --------------------------------------------------------------------------------------------
# the site
# --------------------------------------------------------------------------------------------


class _Site:
    """The session folder and what the requests share: the write lock and the picture's cache."""

    def __init__(self, session_dir: Path):
        self.dir = session_dir
        self._writing = threading.Lock()  # the page's own changes wait for each other
        self._drawing = threading.Lock()  # one picture at a time, drawn once per version
        self._maps: dict[str, tuple[int, bytes, str | None]] = {}
        self._kind: ContextType | None = None
        self._planning = threading.Lock()  # one robot check at a time (it keeps MuJoCo data)
        self._check: Any = None

    @property
    def kind(self) -> ContextType:
        """The session's context type (fixed at its creation: read once)."""
        if self._kind is None:
            with self.read() as s:
                self._kind = s.context_type
        return self._kind

    def read(self) -> Session:
        return Session.open(self.dir, read_only=True)

    @contextlib.contextmanager
    def write(self) -> Iterator[Session]:
        """The session opened for one change (its lock taken only meanwhile)."""
        with self._writing, Session.open(self.dir) as s:
            yield s

    # ------------------------------------------------------------------------- reading

    def version(self) -> int:
        with self.read() as s:
            return s.n_events

    def map_png(self, what: str = "acquisition") -> tuple[int, bytes, str | None]:
        """(version, PNG, warning) of the picture ``what`` (``"acquisition"``: the heatmap,
        ``"success"``: the chance of success, see :func:`alpromp.picture.session_map`), redrawn
        only when the log changed."""
        with self._drawing, self.read() as s:
            version = s.n_events
            cached = self._maps.get(what)
            if cached is None or cached[0] != version:
                buf = io.BytesIO()
                warning = picture.session_map(
                    s, s.pending(), buf, grid=MAP_GRID, n_yaw=MAP_N_YAW, width=MAP_WIDTH, what=what
                )
                self._maps[what] = cached = (version, buf.getvalue(), warning)
            return cached

    def context(self) -> dict[str, Any]:
        """What the templates show."""
        with self.read() as s:
            st = s.status()
            events = s.events()
            retractions = s.retractions()
            config = s.config
        kind = self.kind
        pending = np.asarray(st["pending"], dtype=float).reshape(-1, kind.dim)
        return {
            "version": st["n_events"],
            "name": config.get("name") or self.dir.name,
            "description": config.get("description") or "",
            "path": str(self.dir),
            "strategy": st.get("strategy"),
            "status": _status_view(st, config),
            "pending": [
                {
                    "number": i + 1,
                    "text": _fmt_context(c, kind),
                    "exact": kind.exact(c),
                    "cli": kind.format(c),
                }
                for i, c in enumerate(pending)
            ],
            "events": [_event_view(e, retractions, kind) for e in reversed(events)],
            "pose_inputs": _pose_fields(kind),
            "context_type": kind.name,
            "poll_ms": int(POLL_SECONDS * 1000),
            "max_batch_size": MAX_BATCH_SIZE,
            "max_upload_mib": MAX_UPLOAD_BYTES // 2**20,
            "outside_boxes": OUTSIDE_BOXES,
            "upload_boxes": UPLOAD_BOXES,
        }

    # ------------------------------------------------------------------------- changing

    def next(self, batch_size: int) -> dict[str, Any]:
        with self.write() as s:
            contexts = s.next(batch_size)
        shown = "; ".join(f"{i + 1}: {_fmt_context(c, self.kind)}" for i, c in enumerate(contexts))
        return {"message": f"demonstrate {shown}", "contexts": contexts.tolist()}

    def add_upload(
        self, name: str, data: bytes, reading: dict[str, Any], adding: dict[str, Any]
    ) -> dict[str, Any]:
        """Save an upload under a name chosen here, read it (``reading``: the options of
        :func:`alpromp.formats.read_demos`) before taking the session, add its demonstrations in
        order like ``session add`` (``adding``: those of :meth:`Session.add`; the typed pose only
        for a file of one, the others carry their own), delete it."""
        with tempfile.TemporaryDirectory(prefix="alpromp-upload-") as tmp:
            suffix = PurePosixPath(name).suffix
            path = Path(tmp) / ("upload" + (suffix if _SAFE_SUFFIX.fullmatch(suffix) else ""))
            try:
                fmt = formats.guess_format(path)  # refuses what `session add` cannot read, before writing
                path.write_bytes(data)
                demos = _read_upload(path, fmt, name, reading)
                _check_upload_contexts(name, demos, adding["context"])
                added = []
                with self.write() as s:
                    for k, demo in enumerate(demos):
                        source = name if len(demos) == 1 else f"{name}[{k}]"
                        try:
                            added.append(s.add(demo, source=source, **adding))
                        except Exception as exc:
                            if not added:
                                raise
                            raise RequestError(
                                f"added {len(added)} of the {len(demos)} demonstrations of {name} first; "
                                f"{source}: {_page_message(exc, 'upload')}"
                            ) from None
                    n_demos = s.count("demonstration")
            except Exception as exc:  # naming the upload, not its temporary file
                message = _page_message(exc, "upload")
                for stored, shown in ((str(path), name), (tmp, "(upload folder)")):
                    message = message.replace(stored, shown)
                raise RequestError(message, _status_code(exc)) from None
        rec = added[-1]
        forced = "" if rec.forced is None else " (forced past the grasp check; logged with the event)"
        if len(added) == 1:
            message = (
                f"added demonstration {n_demos} ({self.kind.format(rec.context)}): {rec.outcome}{forced}"
            )
        else:
            message = f"added the {len(added)} demonstrations of {name} (now {n_demos})"
        return {
            "message": message,
            "event": rec.event,
            "promp_index": rec.promp_index,
            "is_new": rec.is_new,
            "context": rec.context.tolist(),
            "n_demos": n_demos,
        }

    def infeasible(self, context: np.ndarray) -> dict[str, Any]:
        with _page_controls(None), self.write() as s:
            seq = s.infeasible(context)
            n = s.learner.status().get("n_infeasible")
        return {
            "message": f"labelled {self.kind.format(context)} infeasible ({n} infeasible so far)",
            "event": seq,
        }

    def practice(self, context: np.ndarray, success: bool, allow_outside: bool) -> dict[str, Any]:
        with _page_controls("practice"), self.write() as s:
            rec = s.practice(context, success, allow_outside=allow_outside)
            n = s.count("practice")
        outcome = "succeeded" if rec.success else "failed"
        return {
            "message": (
                f"recorded practice trial {n} at {self.kind.format(rec.context)}: the plan of ProMP "
                f"{int(rec.plan.promp_index)} {outcome}; predicted success there "
                f"{format_success(rec.plan.p_success)} before, {format_success(rec.p_success)} now"
            ),
            "event": rec.event,
            "success": rec.success,
            "p_success": rec.p_success,
        }

    def retract(self, event: int) -> dict[str, Any]:
        with self.write() as s:
            seq = s.retract(event)
            n_demos, n_infeasible = s.count("demonstration"), s.count("infeasible")
        return {
            "message": (
                f"took back event {event} (logged as event {seq}); {n_demos} demonstrations and "
                f"{n_infeasible} infeasible labels remain"
            ),
            "event": seq,
        }

    # ------------------------------------------------------------------------- planning

    def plan(self, context: np.ndarray, allow_outside: bool) -> tuple[Any, str | None]:
        """The plan for ``context`` and, where the session's configuration has a ``robot:``
        section, the robot's check of it in words (:func:`alpromp.display.check_words`; a plan
        every try of which the check refuses is refused, as ``session plan`` refuses it)."""
        with _page_controls("plan"), self._planning, self.read() as s:
            section = s.config.get("robot")
            if section and self._check is None:
                from alpromp.robot import RobotCheck

                self._check = RobotCheck.from_config(section, getattr(s.learner, "context_map", None))
            check = self._check if section else None
            p = s.plan(context, allow_outside=allow_outside, check=check)
        if check is None:
            return p, None
        if not getattr(p, "passed", True):
            raise RequestError(check_words(p))
        return p, check_words(p)

    def plan_csv(self, context: np.ndarray, allow_outside: bool, quat_order: str) -> bytes:
        """The planned trajectory as ``session plan --out`` writes it (CSV)."""
        p, _ = self.plan(context, allow_outside)
        meta = plan_metadata(p, "alpromp session serve")
        with tempfile.TemporaryDirectory(prefix="alpromp-plan-") as tmp:
            demo = Demonstration(p.times, p.poses, context, meta)
            return write_csv(Path(tmp) / "plan.csv", demo, quat_order=quat_order).read_bytes()


# --------------------------------------------------------------------------------------------
# the guard: host, token, cross-site requests, headers
# --------------------------------------------------------------------------------------------

_SECURITY_HEADERS = {
    "content-security-policy": (
        "default-src 'self'; img-src 'self'; script-src 'self'; style-src 'self'; "
        "frame-ancestors 'none'; form-action 'self'; base-uri 'none'"
    ),
    "x-content-type-options": "nosniff",
    "x-frame-options": "DENY",
    "referrer-policy": "no-referrer",
    "cache-control": "no-store",
}


#: Most demonstrations one upload may hold (an export of a session).
MAX_UPLOAD_DEMOS = 500


def _read_upload(path: Path, fmt: str, name: str, reading: dict[str, Any]) -> list[Demonstration]:
    """Read the demonstrations of an uploaded file; an HDF5 file in a child process, within
    :data:`HDF5_READ_SECONDS`: a crafted one can make the HDF5 C library loop forever or crash,
    which would cost the server a thread (or its life)."""
    reading = {**reading, "max_demos": MAX_UPLOAD_DEMOS}
    if fmt != "hdf5":
        return formats.read_demos(path, **reading)
    try:
        return call_isolated(formats.read_demos, path, timeout=HDF5_READ_SECONDS, **reading)
    except IsolatedCallError:
        raise RequestError(
            f"{name}: the HDF5 library could not read it within {HDF5_READ_SECONDS:g} s (a damaged "
            "file?); nothing was changed"
        ) from None


def _check_upload_contexts(name: str, demos: list[Demonstration], typed: np.ndarray | None) -> None:
    """A typed pose is for a file of one demonstration; in a file of several each needs its own."""
    if len(demos) > 1 and typed is not None:
        raise RequestError(
            f"{name} holds {len(demos)} demonstrations, each with its own pose: leave the pose fields "
            "empty to add them all (the typed pose is for a file of one)"
        )
    missing = [k for k, d in enumerate(demos) if d.context is None]
    if len(demos) > 1 and missing:
        raise RequestError(f"{name}: demonstration(s) {missing} have no pose; nothing was added")


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or address, IPv6 with or without brackets) is this machine only."""
    host = host.strip().strip("[]").lower()
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class _Guard:
    """ASGI middleware: refuse what the page must not answer, add the security headers.

    Without a token only requests to a loopback host name are answered; with one, only requests
    that carry it (cookie, ``?token=`` or ``Authorization: Bearer``). Changing requests (not GET
    or HEAD) must carry :data:`ACTION_HEADER`.
    """

    def __init__(self, app: ASGIApp, token: str | None, paths: frozenset[str] = frozenset()):
        self.app, self.token = app, token
        self.paths = paths  # the page's own paths: the only places a redirect may lead

    def _cookie(self, request: Request) -> str:
        return f"alpromp_token_{request.url.port or 80}"

    def _has_token(self, request: Request) -> bool:
        assert self.token is not None
        auth = request.headers.get("authorization", "")
        offered = [
            request.cookies.get(self._cookie(request), ""),
            request.query_params.get("token", ""),
            auth[7:] if auth.lower().startswith("bearer ") else "",
        ]
        return any(hmac.compare_digest(t.encode(), self.token.encode()) for t in offered if t)

    def _refusal(self, request: Request) -> Response | None:
        if self.token is None:
            if not is_loopback(request.url.hostname or ""):
                return _refused(
                    400,
                    "This page answers only at 127.0.0.1 or localhost "
                    "(the server was started without a token).",
                )
        elif not self._has_token(request):
            return _refused(
                401,
                "This page needs its token: open the link that `alpromp session serve` printed "
                "(it ends in ?token=...).",
            )
        elif request.method == "GET" and "token" in request.query_params:
            # the link's token goes into a cookie and out of the address bar (and the history)
            # to the page's own path only: `//evil.example/x` would leave the site
            target = request.url.path if request.url.path in self.paths else "/"
            response = RedirectResponse(target, status_code=303)
            response.set_cookie(self._cookie(request), self.token, httponly=True, samesite="lax")
            return response
        if request.method not in ("GET", "HEAD") and request.headers.get(ACTION_HEADER) != "1":
            return _refused(403, f"changes need the header {ACTION_HEADER}: 1 (sent by the page itself)")
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for key, value in _SECURITY_HEADERS.items():
                    if key not in headers:
                        headers[key] = value
            await send(message)

        request = Request(scope)
        refusal = self._refusal(request)
        if isinstance(refusal, JSONResponse) and "text/html" in request.headers.get("accept", ""):
            refusal = _refused_page(refusal)  # a person at a browser: a page, not JSON
        if refusal is not None:
            await refusal(scope, receive, send_with_headers)
            return
        await self.app(scope, receive, send_with_headers)


def _refused(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def _refused_page(refusal: JSONResponse) -> HTMLResponse:
    """The refusal as a small HTML page (the message escaped)."""
    message = html.escape(json.loads(refusal.body)["error"])
    page = (
        '<!doctype html><html lang="en"><head><meta charset="utf-8"><title>alpromp: refused</title>'
        f"</head><body><h1>alpromp session serve</h1><p>{message}</p></body></html>"
    )
    return HTMLResponse(page, status_code=refusal.status_code)


# --------------------------------------------------------------------------------------------
# the app
# --------------------------------------------------------------------------------------------


def create_app(session_dir: str | Path, token: str | None = None) -> Starlette:
    """The web app (ASGI) for one teaching session.

    Parameters
    ----------
    session_dir : str or Path
        The session folder (made by ``alpromp session new``).
    token : str or None
        Without a token the app answers only requests addressed to a loopback host
        (``127.0.0.1``, ``localhost``, ``[::1]``); with one, only requests that carry it. Give
        one when the app listens on another interface (:func:`serve` does).

    Returns
    -------
    starlette.applications.Starlette

    Raises
    ------
    SessionError
        If ``session_dir`` is not a session.
    """
    site = _Site(Path(session_dir))
    site.read().close()  # not a session: fail now, not at the first request
    templates = Jinja2Templates(directory=str(_WEB / "templates"))
    parts = {k: templates.get_template(f"_{k}.html") for k in ("status", "pending", "history")}

    async def index(request: Request) -> Response:
        try:
            ctx = await run_in_threadpool(site.context)
        except Exception as exc:
            if _status_code(exc) == 500:
                _log.exception("unexpected error on the page")
            return HTMLResponse(
                templates.get_template("error.html").render(message=error_message(exc)),
                status_code=_status_code(exc),
            )
        return templates.TemplateResponse(request, "index.html", ctx)

    @_json_errors
    async def version(request: Request) -> Response:
        return JSONResponse({"version": await run_in_threadpool(site.version)})

    @_json_errors
    async def api_parts(request: Request) -> Response:
        ctx = await run_in_threadpool(site.context)
        _, _, map_warning = await run_in_threadpool(site.map_png, "acquisition")
        _, _, success_warning = await run_in_threadpool(site.map_png, "success")
        body = {k: t.render(ctx) for k, t in parts.items()}
        return JSONResponse(
            {
                "version": ctx["version"],
                "map_warning": map_warning,
                "success_warning": success_warning,
                **body,
            }
        )

    def picture_route(what: str) -> Callable[[Request], Awaitable[Response]]:
        @_json_errors
        async def png(request: Request) -> Response:
            version_, data, _ = await run_in_threadpool(site.map_png, what)
            return Response(data, media_type="image/png", headers={"x-alpromp-version": str(version_)})

        return png

    @_json_errors
    async def api_next(request: Request) -> Response:
        form = await _form(request)
        text = _text(form, "batch_size") or "1"
        if not text.isdigit() or not 1 <= int(text) <= MAX_BATCH_SIZE:
            raise RequestError(f"batch size must be a whole number from 1 to {MAX_BATCH_SIZE}, got {text!r}")
        return JSONResponse(await run_in_threadpool(site.next, int(text)))

    @_json_errors
    async def api_add(request: Request) -> Response:
        form = await _form(request, MAX_UPLOAD_BYTES)
        upload = form.get("file")
        if not isinstance(upload, UploadFile) or not upload.filename:
            raise RequestError("choose a demonstration file to upload")
        data = await upload.read()
        # the pose, if given, as x, y and yaw in degrees (or a proposal's exact text): else the file's
        given = any(_text(form, k) for k in ("context", *(f["name"] for f in _pose_fields(site.kind))))
        reading = {
            "context_type": site.kind.name,
            "quat_order": _quat_order(_text(form, "quat_order"), allow_none=True),
            # a ROS bag (.bag, .mcap, .db3): which poses to read, as `session add --topic ...`
            "bag_options": {k: _text(form, k) for k in ("topic", "parent", "child") if _text(form, k)},
        }
        adding = {
            "context": _context_from(form, site.kind) if given else None,
            "allow_outside": _flag(form, "allow_outside"),
            "allow_duplicate": _flag(form, "allow_duplicate"),
            "force": _flag(form, "force"),
        }
        name = _display_name(upload.filename)
        return JSONResponse(await run_in_threadpool(site.add_upload, name, data, reading, adding))

    @_json_errors
    async def api_infeasible(request: Request) -> Response:
        context = _context_from(await _form(request), site.kind)
        return JSONResponse(await run_in_threadpool(site.infeasible, context))

    @_json_errors
    async def api_practice(request: Request) -> Response:
        form = await _form(request)
        outcome = _text(form, "outcome")
        if outcome not in ("success", "failure"):
            raise RequestError(
                "press \u201cSucceeded\u201d or \u201cFailed\u201d to record the practice trial's outcome"
            )
        context = _context_from(form, site.kind)
        practised = (context, outcome == "success", _flag(form, "allow_outside"))
        return JSONResponse(await run_in_threadpool(site.practice, *practised))

    @_json_errors
    async def api_retract(request: Request) -> Response:
        text = _text(await _form(request), "event")
        if not text.isdigit():
            raise RequestError(f"choose the event to take back by its number, got {text!r}")
        return JSONResponse(await run_in_threadpool(site.retract, int(text)))

    @_json_errors
    async def api_plan(request: Request) -> Response:
        form = await _form(request)
        context = _context_from(form, site.kind)
        allow_outside = _flag(form, "allow_outside")
        quat_order = _quat_order(_text(form, "quat_order") or "wxyz", allow_none=False)
        p, checked = await run_in_threadpool(site.plan, context, allow_outside)
        query = {
            "context": site.kind.exact(context),
            "quat_order": quat_order,
            "allow_outside": int(allow_outside),
        }
        duration = float(p.times[-1] - p.times[0])
        return JSONResponse(
            {
                "message": plan_summary(p, context, site.kind) + ("" if checked is None else f"; {checked}"),
                "robot_check": checked,
                "context": context.tolist(),
                "confidence": float(p.confidence),
                "p_success": getattr(p, "p_success", None),
                "promp_index": int(p.promp_index),
                "n_samples": int(len(p.times)),
                "duration": duration,
                "download": "/api/plan.csv?" + urlencode(query),
            }
        )

    @_json_errors
    async def api_plan_csv(request: Request) -> Response:
        q = request.query_params
        context = site.kind.parse(q.get("context", ""), source="context")
        quat_order = _quat_order(q.get("quat_order", "wxyz"), allow_none=False)
        allow_outside = q.get("allow_outside", "0") == "1"
        data = await run_in_threadpool(site.plan_csv, context, allow_outside, quat_order)
        filename = "plan_" + "_".join(f"{v:.3f}" for v in context) + ".csv"  # digits, '-', '.', '_'
        return Response(
            data, media_type="text/csv", headers={"content-disposition": f'attachment; filename="{filename}"'}
        )

    async def favicon(request: Request) -> Response:
        return Response(status_code=204)

    routes = [
        Route("/", index),
        Route("/favicon.ico", favicon),
        Route("/api/version", version),
        Route("/api/parts", api_parts),
        *(Route(path, picture_route(what)) for what, path in MAPS.items()),
        Route("/api/next", api_next, methods=["POST"]),
        Route("/api/add", api_add, methods=["POST"]),
        Route("/api/infeasible", api_infeasible, methods=["POST"]),
        Route("/api/practice", api_practice, methods=["POST"]),
        Route("/api/retract", api_retract, methods=["POST"]),
        Route("/api/plan", api_plan, methods=["POST"]),
        Route("/api/plan.csv", api_plan_csv),
        Mount("/static", StaticFiles(directory=str(_WEB / "static")), name="static"),
    ]
    app = Starlette(routes=routes)
    app.add_middleware(_Guard, token=token, paths=frozenset(r.path for r in routes if isinstance(r, Route)))
    return app


# --------------------------------------------------------------------------------------------
# the runner
# --------------------------------------------------------------------------------------------


def _listen(host: str, port: int) -> socket.socket:
    """A socket listening on ``host:port`` (``port`` 0: any free port), so the announced link
    works at once (connections wait in its backlog until the server takes them)."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        )[0]
        sock = socket.socket(family, kind, proto)
    except OSError as exc:
        raise OSError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        sock.listen(128)
    except OSError as exc:
        sock.close()
        raise OSError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    return sock


def serve(
    session_dir: str | Path,
    *,
    host: str = "127.0.0.1",
    port: int = 8000,
    announce: Callable[[str], None] = print,
) -> None:
    """Serve the page for one session until interrupted (Ctrl-C).

    Parameters
    ----------
    session_dir : str or Path
        The session folder.
    host : str
        Interface to listen on. A loopback address (the default) needs no token; any other
        gets a fresh random token, and ``announce`` is given the link that carries it.
    port : int
        Port; 0 picks a free one (the announced link names it).
    announce : callable
        Called with the lines to show the user (where the page is, how to stop it).

    Raises
    ------
    SessionError
        If ``session_dir`` is not a session.
    OSError
        If ``host:port`` cannot be listened on.
    """
    import uvicorn

    session_dir = Path(session_dir)
    local = is_loopback(host)
    token = None if local else secrets.token_urlsafe(24)
    app = create_app(session_dir, token=token)
    sock = _listen(host, port)
    port = sock.getsockname()[1]
    if local:
        url_host = "localhost" if host.lower() == "localhost" else host
        url_host = f"[{url_host.strip('[]')}]" if ":" in url_host else url_host
        announce(f"serving session {session_dir} at http://{url_host}:{port}/ (Ctrl-C to stop)")
    else:
        shown = socket.gethostname() if host in ("0.0.0.0", "::", "") else host.strip("[]")
        shown = f"[{shown}]" if ":" in shown else shown
        announce(f"serving session {session_dir} on {host}:{port}, reachable from other machines")
        announce(f"open http://{shown}:{port}/?token={token}")
        announce(
            "anyone with this link can change the session; it travels unencrypted (plain HTTP): "
            "share it only on a network you trust. Ctrl-C to stop."
        )
    config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off")
    try:
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        sock.close()

"""Cache keys that change whenever the code producing a cached result changes.

The demonstration pool and the trial records are cached on disk so that a long run resumes and a
rerun is cheap. A cached result is only valid for the code that produced it, so its key includes
:func:`source_digest`: a hash of the source files (and the simulator's model files) that the
result depends on, and of the MuJoCo version that simulates them (a new version can change how a
grasp ends: 4.2.0 fails most of the mug's rim grasps that 4.0.1 holds). A changed method or
simulator can then never be reported with stale numbers; a changed comment also starts afresh,
which is the price of not guessing which edits matter.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any

import mujoco

import alpromp

_ROOT = Path(alpromp.__file__).resolve().parent


#: The libraries whose builds decide a run's numbers, beside the package's own code.
NUMERICAL_LIBRARIES = ("mujoco", "numpy", "scipy", "scikit-learn")


def library_versions() -> dict[str, str]:
    """The installed versions of :data:`NUMERICAL_LIBRARIES`, for a summary to record: a run is
    reproduced exactly only with the same ones (MuJoCo is pinned; the others are not, and an
    earlier run's numbers could not be matched to a few thousandths with other builds)."""
    from importlib.metadata import version

    return {name: version(name) for name in NUMERICAL_LIBRARIES}


@lru_cache(maxsize=8)
def source_digest(*parts: str) -> str:
    """Hash (12 hex digits) of the package's ``.py`` and ``.xml`` files under ``parts`` and of
    the MuJoCo version (``mujoco.__version__``).

    ``parts`` are paths relative to the package (``"sim"``, ``"experiments/pool.py"``); none
    means the whole package.
    """
    roots = [_ROOT / p for p in parts] if parts else [_ROOT]
    files: set[Path] = set()
    for root in roots:
        if root.is_file():
            files.add(root)
        elif root.is_dir():
            files.update(f for f in root.rglob("*") if f.suffix in (".py", ".xml"))
        else:
            raise ValueError(f"no such part of the package: {root.relative_to(_ROOT)}")
    digest = hashlib.sha256(f"mujoco {mujoco.__version__}".encode())
    for f in sorted(files):
        digest.update(str(f.relative_to(_ROOT)).encode())
        digest.update(f.read_bytes())
    return digest.hexdigest()[:12]


def cached_record(path: str | Path | None, compute: Callable[[], Any]) -> Any:
    """``compute()``, kept in the JSON file ``path`` (when given): a record there is returned
    without computing; a new one is written atomically, so that a long run that is interrupted
    resumes where it stopped and loses at most the work in flight. An unreadable record is
    computed again, with a warning."""
    if path is not None and Path(path).exists():
        try:
            return json.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:  # a cache: compute again
            warnings.warn(f"{path}: unreadable record ({exc}); computing it again", stacklevel=2)
    result = compute()
    if path is not None:
        tmp = Path(f"{path}.tmp")
        tmp.write_text(json.dumps(result))
        tmp.replace(path)
    return result

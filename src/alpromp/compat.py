"""Readers of the layouts earlier versions stored: what old files hold, upgraded to today's form.

The writers stay with their formats (:mod:`alpromp.formats`, :mod:`alpromp.store`); this module
only recognises and upgrades what they wrote before:

* learner parameters saved before ``frame`` existed (:func:`upgrade_learner_params`);
* session configurations in the spellings of earlier versions (:func:`upgrade_config`);
* the flat one-demonstration ``.npz`` layout (:func:`is_flat_npz`);
* infeasible contexts kept as an HDF5 file attribute (:func:`old_hdf5_infeasible`);
* session snapshots of the interim one-BLOB format, or JSON text written before snapshots were
  sealed (:func:`is_old_snapshot`), and the ``snapshot`` table before its sealing columns
  (:func:`seal_snapshot_table`).

The session database's own schema versions are migrated by
:func:`alpromp.store.database.migrate`, beside the schema they lead to.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Collection, Mapping
from typing import Any

__all__ = [
    "OLD_CONFIG_KEYS",
    "upgrade_config",
    "upgrade_learner_params",
    "is_flat_npz",
    "old_hdf5_infeasible",
    "is_old_snapshot",
    "seal_snapshot_table",
]


def upgrade_learner_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """``ActiveLearner`` parameters in today's form (a copy).

    Parameters written before ``frame`` existed describe the first version's learner (base
    frame, the paper's decaying prior) and get those settings, so an old session replays as it
    was recorded; parameters written before ``symmetry`` existed need nothing (its default, 1,
    is the only behaviour there was).
    """
    p = dict(params)
    if "frame" not in p:
        p["frame"] = "base"
        p["plan_selection"] = "mahalanobis"
        p["likelihood"] = "conditioned"
        p["grasp_source"] = "gmm"
        p["library_params"] = {"prior_update": "previous", **(p.get("library_params") or {})}
    return p


#: Keys of a session configuration in the spelling of earlier versions, and today's spelling.
OLD_CONFIG_KEYS = {"task_region": "region"}


def upgrade_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """A session configuration in today's spelling (a copy): the keys of
    :data:`OLD_CONFIG_KEYS` renamed, at the top level and under ``hyper`` (where the learner's
    parameters may also stand).

    Raises ``ValueError`` where one mapping gives a key in both spellings.
    """

    def upgraded(mapping: Mapping[str, Any], where: str) -> dict[str, Any]:
        out = dict(mapping)
        for old, new in OLD_CONFIG_KEYS.items():
            if old in out:
                if new in out:
                    raise ValueError(
                        f"{where}give either {new!r} or {old!r} (its earlier spelling), not both"
                    )
                out[new] = out.pop(old)
        return out

    cfg = upgraded(config, "")
    if isinstance(cfg.get("hyper"), Mapping):
        cfg["hyper"] = upgraded(cfg["hyper"], "hyper: ")
    return cfg


def is_flat_npz(names: Collection[str]) -> bool:
    """Whether an ``.npz`` archive of these member names is the flat layout earlier versions
    wrote for a single demonstration (``times``, ``poses``, ... at the top level, where today's
    archive has ``demo_0000/times``, ...)."""
    return "poses" in names


def old_hdf5_infeasible(file: Any) -> str | None:
    """The name of the file attribute holding the infeasible contexts in an HDF5 export of an
    earlier version (today a root dataset), or None if ``file`` (an open ``h5py.File``) has
    none."""
    return "infeasible_contexts" if "infeasible_contexts" in file.attrs else None


def is_old_snapshot(record: Mapping[str, Any]) -> bool:
    """Whether a session's snapshot record (by column name) is of a layout this version does not
    read: the interim format's one BLOB, or JSON text written before snapshots were sealed (no
    ``digest``). Such a snapshot is ignored quietly; the session replays its log until the next
    command that writes replaces it."""
    return isinstance(record.get("learner"), bytes) or record.get("digest") is None


def seal_snapshot_table(conn: sqlite3.Connection) -> None:
    """Add the columns that seal a snapshot (``last_checksum``, ``digest``) to the ``snapshot``
    table of a session made before them (inside the caller's write transaction)."""
    have = {name for _, name, *_ in conn.execute("PRAGMA table_info(snapshot)")}
    for name in ("last_checksum", "digest"):
        if name not in have:
            conn.execute(f"ALTER TABLE snapshot ADD COLUMN {name} TEXT")

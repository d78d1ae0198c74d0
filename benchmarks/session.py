"""Benchmark: how long a teacher waits for each session command, against the session's size.

Builds teaching sessions of 10 to 500 demonstrations of the simulated teacher (a demonstration
pool on the paper-scale grid, 5 cm x 8 yaws, recorded once and cached), then times the commands
a teacher runs between demonstrations, each as a fresh ``alpromp`` process (command-line
start-up included), best of ``--repeat`` runs:

* ``session status``;
* ``session next`` with its picture (the heatmap PNG), and until it has printed its proposal
  (``next_proposal``: the contexts are printed before the picture is finished);
* ``session plan --context ...`` for a new object pose, writing the trajectory as CSV;
* ``session add`` of one more demonstration file (on a copy of the session, so every run adds
  the same demonstration to the same session);
* ``page_next``: the same step at the web page of ``alpromp session serve`` (its app, driven
  in-process by Starlette's test client): asking for a proposal, then fetching the picture and
  the page's parts, on a server that has drawn once already (the server keeps its modules
  and the session's learner loaded, which a command-line process cannot).

Writes ``OUT/session_latency.png`` (time against size) and ``OUT/session_latency.json``, prints
a table, and ends with one machine-readable line for the session of ``--at`` demonstrations
(200 by default)::

    status_s=<f> next_s=<f> plan_s=<f> add_s=<f> n_demos=<int>

Run ``python benchmarks/session.py`` (about 4 minutes on 2 cores the first time, of which the
pool takes most; ``--sizes 10,50`` for a quick look).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _processes import Timing, timed_run

os.environ.setdefault("MUJOCO_GL", "egl")

from alpromp.experiments.pool import build_pool  # noqa: E402
from alpromp.experiments.reproduce import sim_region  # noqa: E402
from alpromp.formats import Demonstration, write_csv  # noqa: E402
from alpromp.store import Session, load_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = ("status", "next", "next_proposal", "plan", "add", "page_next")
LABELS = {
    "next_proposal": "session next, until its proposal is printed",
    "page_next": "web page: next with its picture (warm server)",
}
PLAN_CONTEXT = "0.62,0.05,0.4"


def build_session(path: Path, pool, order: np.ndarray, n: int) -> None:
    """A session of the first ``n`` pool demonstrations in ``order`` (the example task config)."""
    with Session.create(path, load_config(ROOT / "examples" / "task.yaml")) as s:
        for i in order[:n]:
            s.add(times=pool.demos[i].times, poses=pool.demos[i].poses, context=pool.contexts[i])


def time_command(args: list[str], repeat: int, setup=None) -> Timing:
    """Best wall times (s) of ``alpromp ARGS`` as a new process, until its first line of output and
    in all; ``setup()`` runs before each run."""
    runs = []
    for _ in range(repeat):
        if setup is not None:
            setup()
        runs.append(timed_run([sys.executable, "-m", "alpromp.cli", *args]))
    return Timing(min(r.first_line for r in runs), min(r.total for r in runs))


def time_session(path: Path, extra_demo: Path, work: Path, repeat: int) -> dict[str, float]:
    """Times (s) of the four commands on the session at ``path`` (left unchanged), and of
    ``next`` until it has printed its proposal (``next_proposal``; the picture comes after)."""
    copy = work / "copy"

    def fresh_copy() -> None:
        shutil.rmtree(copy, ignore_errors=True)
        shutil.copytree(path, copy)

    out = {
        "status": time_command(["session", "status", str(path)], repeat),
        "plan": time_command(
            [
                "session",
                "plan",
                str(path),
                "--context",
                PLAN_CONTEXT,
                "--out",
                str(work / "plan.csv"),
                "--force",
            ],
            repeat,
        ),
    }
    # next logs a proposal and add a demonstration: both run on a fresh copy each time
    out["next"] = time_command(
        ["session", "next", str(copy), "--png", str(work / "next.png")], repeat, fresh_copy
    )
    out["add"] = time_command(["session", "add", str(copy), str(extra_demo)], repeat, fresh_copy)
    fresh_copy()
    return {
        "next_proposal": out["next"].first_line,
        **{name: t.total for name, t in out.items()},
        "page_next": time_page_next(copy, repeat),
    }


def time_page_next(path: Path, repeat: int) -> float:
    """Best wall time (s) of a proposal at the web page with its picture and parts (see above)."""
    from starlette.testclient import TestClient

    from alpromp.serve import create_app

    def step(client: TestClient) -> float:
        start = time.perf_counter()
        responses = [
            client.post("/api/next", data={"batch": "1"}, headers={"x-alpromp-request": "1"}),
            client.get("/map.png"),
            client.get("/api/parts"),
        ]
        for r in responses:
            if r.status_code != 200:
                raise RuntimeError(f"{r.url}: {r.status_code} {r.text}")
        return time.perf_counter() - start

    with TestClient(create_app(path), base_url="http://127.0.0.1") as client:
        step(client)  # the server's first step imports the learner's and the picture's modules
        return min(step(client) for _ in range(repeat))


def plot(path: Path, sizes: list[int], times: dict[str, list[float]]) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    for name in COMMANDS:
        label = LABELS.get(name, f"session {name}")
        ax.plot(sizes, times[name], marker="o", label=label)
    ax.axhline(0.5, color="0.5", ls="--", lw=1, label="target: 0.5 s")
    ax.axhline(0.3, color="0.5", ls=":", lw=1, label="target of add: 0.3 s")
    ax.set(xscale="log", xlabel="demonstrations in the session", ylabel="wall time (s), start-up included")
    ax.set_title("session commands against session size (2 cores)", fontsize=10)
    ax.set_ylim(0, max(0.8, 1.45 * max(max(v) for v in times.values())))  # the legend above the targets
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="upper center")
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="10,25,50,100,200,500", help="session sizes (demonstrations)")
    parser.add_argument("--at", type=int, default=200, help="size reported on the last line")
    parser.add_argument("--repeat", type=int, default=3, help="runs per command (best is kept)")
    parser.add_argument("--out", type=Path, default=Path("results/session"))
    args = parser.parse_args()
    sizes = sorted({int(v) for v in args.sizes.split(",")} | {args.at})
    args.out.mkdir(parents=True, exist_ok=True)
    pool = build_pool(sim_region(), 0.05, 8, seed=0, cache_dir=args.out / "cache", progress=True)
    feasible = np.flatnonzero(pool.feasible)
    if sizes[-1] + 1 > len(feasible):
        raise SystemExit(f"the pool has {len(feasible)} demonstrations; sizes must stay below that")
    order = np.random.default_rng(0).permutation(feasible)
    extra = order[sizes[-1]]  # never in any session: the demonstration `add` adds
    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        extra_demo = write_csv(
            work / "extra.csv", Demonstration(pool.times[extra], pool.poses[extra], pool.contexts[extra])
        )
        for n in sizes:
            path = work / f"s{n}"
            t0 = time.perf_counter()
            build_session(path, pool, order, n)
            built = time.perf_counter() - t0
            result = time_session(path, extra_demo, work, args.repeat)
            for name in COMMANDS:
                times[name].append(result[name])
            cells = "  ".join(f"{name} {result[name]:.3f} s" for name in COMMANDS)
            print(f"{n:4d} demos (built in {built:.1f} s): {cells}", flush=True)
            shutil.rmtree(path)
    plot(args.out / "session_latency.png", sizes, times)
    (args.out / "session_latency.json").write_text(json.dumps({"sizes": sizes, "seconds": times}, indent=2))
    k = sizes.index(args.at)
    print(
        f"status_s={times['status'][k]:.3f} next_s={times['next'][k]:.3f} plan_s={times['plan'][k]:.3f} "
        f"add_s={times['add'][k]:.3f} n_demos={args.at}"
    )


if __name__ == "__main__":
    main()

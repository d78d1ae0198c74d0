"""Demonstrations from ROS bags, without a ROS installation.

Records a simulated teacher's demonstration as a ROS 2 bag (SQLite storage) of
``geometry_msgs/msg/PoseStamped`` messages on ``/tool_pose`` in frame ``base``, as a robot's
recorder would, then reads it back with :func:`alpromp.rosbag.read_rosbag`, prints a
one-line summary and plots the recorded and the read-back positions (``OUT/rosbag.png``).
The same bag goes into a teaching session with::

    alpromp session add SESSION OUT/demo_bag --topic /tool_pose --context X,Y,YAW

(a pose on ``/tf`` instead: ``--parent base --child tool0``). Needs the ``rosbags`` package
(``pip install 'alpromp[ros]'``).

Usage: ``python examples/read_rosbag.py [--out DIR]`` (default: a temporary folder).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from alpromp.rosbag import read_rosbag, write_rosbag  # noqa: E402
from alpromp.sim import Teacher  # noqa: E402

RECORDING_START_NS = 1_700_000_000_000_000_000  # header stamp of the first sample


def main(out: Path) -> None:
    demo = Teacher(seed=0).demonstrate(np.array([0.6, 0.1, 0.5]))
    bag = write_rosbag(
        out / "demo_bag",
        demo,
        topic="/tool_pose",
        frame_id="base",
        start_ns=RECORDING_START_NS,
        overwrite=True,
    )
    back = read_rosbag(bag, topic="/tool_pose", context=demo.context)
    err = np.max(np.abs(back.poses - demo.poses))
    frame = back.metadata["rosbag"]["frame_id"]
    print(
        f"{bag}: {back.n_samples} poses over {back.times[-1]:.2f} s in frame {frame!r}, "
        f"largest difference from the recorded demonstration {err:.1e}"
    )
    fig, ax = plt.subplots(figsize=(6, 3.5), layout="constrained")
    for k, name in enumerate("xyz"):
        ax.plot(demo.times - demo.times[0], demo.poses[:, k], lw=4, alpha=0.35, color=f"C{k}")
        ax.plot(back.times, back.poses[:, k], "--", color=f"C{k}", label=f"{name} read from the bag")
    ax.set(xlabel="time (s)", ylabel="position (m)", title="recorded (thick) and read back (dashed)")
    ax.legend(fontsize=8)
    fig.savefig(out / "rosbag.png", dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=None, help="folder for the bag (default: a temporary one)"
    )
    args = parser.parse_args()
    if args.out is None:
        with tempfile.TemporaryDirectory() as tmp:
            main(Path(tmp))
    else:
        args.out.mkdir(parents=True, exist_ok=True)
        main(args.out)

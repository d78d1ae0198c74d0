"""Teaching your own robot through the Python API.

A durable teaching session (``alpromp.store.Session``, what ``alpromp session`` runs) made from
``examples/task.yaml``: the session proposes where to put the object, your robot records a
demonstration there (or you say it cannot be done), the session logs it to disk and learns.
Here the simulated teacher stands in for your robot, in one function marked below: replace it
with your own recording. The session lives in ``OUT/teach_session``; run the script again and it
carries on where it stopped. At the end it prints the status, plans a trajectory for a new
object pose (written as CSV, for your robot to execute) and draws the session's picture: the
Greatest Mahalanobis heatmap with the demonstrations and the next proposal.
"""

import argparse
from pathlib import Path

import numpy as np

from alpromp.formats import Demonstration, write_csv
from alpromp.picture import session_map
from alpromp.sim import InfeasibleContextError, Teacher
from alpromp.store import Session, load_config

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", type=Path, default=Path("results/examples"))
out = parser.parse_args().out
out.mkdir(parents=True, exist_ok=True)
teacher = Teacher(seed=0)


def demonstrate_with_your_robot(context: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """>>> Plug your robot in here. <<<

    Put the object at ``context = (x, y, yaw)`` (metres, radians, robot base frame), record a
    kinesthetic demonstration from the start pose to the grasp and return ``(times, poses)``:
    times ``(T,)`` in seconds, poses ``(T, 7)`` = x, y, z, qw, qx, qy, qz of the end effector in
    the base frame. Return None when the robot cannot do it.
    """
    try:
        demo = teacher.demonstrate(context)  # the simulated teacher stands in for your robot
    except InfeasibleContextError:
        return None
    return demo.times, demo.poses


folder = out / "teach_session"
config = load_config(Path(__file__).with_name("task.yaml"))
with Session.open(folder) if folder.exists() else Session.create(folder, config) as session:
    for _ in range(5):
        context = session.next()[0]
        recorded = demonstrate_with_your_robot(context)
        if recorded is None:
            session.infeasible(context)
            print(f"infeasible at {context.round(3)}")
            continue
        record = session.add(times=recorded[0], poses=recorded[1], context=context)
        print(f"demonstration at {context.round(3)}: ProMP {record.promp_index} (new: {record.is_new})")
    st, new_pose = session.status(), np.array([0.6, 0.1, 0.3])
    plan = session.plan(new_pose)  # send plan.times, plan.poses to your robot
    meta = {"confidence": float(plan.confidence), "promp_index": int(plan.promp_index)}
    write_csv(out / "teach_plan.csv", Demonstration(plan.times, plan.poses, new_pose, meta))
    session_map(session, session.next(), out / "teach_next.png", grid=20)
print(f"demonstrations: {st['n_demos']}, infeasible: {st['n_infeasible']}, ProMPs: {st['n_promps']}")
print(f"max Greatest Mahalanobis Distance: {st['max_greatest_mahalanobis']:.3g}")
print(f"plan for {new_pose}: ProMP {plan.promp_index}, confidence {plan.confidence:.3g}")
print(f"wrote {out / 'teach_plan.csv'} and {out / 'teach_next.png'}")

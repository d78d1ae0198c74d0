# Example configuration of a teaching session:
#   alpromp session new my-task --config examples/task.yaml
#
# Everything here is stored in the session (together with the defaults of every learner
# parameter not given), so a session keeps behaving the same when defaults change later.
# Units: metres and radians, robot base frame (z up). Angles may be written as numbers or
# as expressions like pi, -pi, pi/2, 2*pi.

name: grasp-drill              # free text, shown by `status` and on the pictures
description: grasp the drill on the table in front of the robot (top grasps near, side grasps far)

# Task region C_d: the box of object poses eta = (x, y, yaw) the robot should learn to grasp.
# These bounds and object_height are the simulator's (alpromp.sim.TASK_REGION and OBJECT_HEIGHT:
# the drill standing on the table), so `alpromp sim demonstrate` can stand in for the teacher;
# for your own robot and object, measure yours.
region:
  x: [0.40, 0.80]              # distance in front of the robot base
  y: [-0.225, 0.225]           # left/right
  yaw: [-pi, pi]               # object orientation about z; a 2*pi range wraps around
# Another kind of task instance is a context type (docs/your-task.md), e.g. shelves:
# context:
#   type: planar-height          # (x, y, z, yaw); also: pose (x, y, z, roll, pitch, yaw)
#   region: {x: [0.40, 0.80], y: [-0.225, 0.225], z: [0.0, 0.30]}

# The object's outline seen from above, as a box [x_min, x_max, y_min, y_max] in its own frame
# (metres; +x is where its head points). Only drawn: `session next` and `session serve` show a
# proposal as this footprint turned by its yaw (without it, as an arrow). The simulated drill's
# is alpromp.sim.teacher.DRILL_FOOTPRINT: battery and handle behind, head and chuck in front.
footprint: [-0.05, 0.215, -0.04, 0.04]

# Acquisition strategy, a name of alpromp.strategies: greatest_mahalanobis (the paper's
# proposal), least_confident, min_margin, max_entropy, random, or feasibility (two-class
# entropy, Sec. V-C).
strategy: greatest_mahalanobis
seed: 0                        # every random choice derives from it: sessions replay exactly
object_height: -0.10           # z of the object frame origin in the base frame (sim: drill handle centre)
n_initial: 3                   # the first proposals are random, then the strategy takes over
# The object's rotational symmetry about its vertical axis: n when it looks the same turned by
# 2*pi/n (2: a box, 4: a square block; 1: none, as the drill). Poses whose yaws differ by 2*pi/n
# are then one task instance: proposals lie in yaw [-pi/n, pi/n), and plans turn the wrist the
# shorter way.
symmetry: 1

# When to stop: once the predicted chance of success over the (feasible) region reaches 0.95
# (alpromp.success; practice trials, `session practice`, sharpen the estimate), and/or the
# paper's rule, max_greatest_mahalanobis: 3.0 (the max Greatest Mahalanobis Distance below it).
# With practice trials, {success: 0.92, confidence: 0.8} stops only once the success is at least
# 0.92 with probability 0.8 (it never stops without them).
stop: {success: 0.95}

# Further ActiveLearner parameters (see alpromp.learner.ActiveLearner); may also be given
# at the top level.
hyper:
  candidates: grid             # grid (the paper's candidate grid) or continuous
  grid_step: 0.05              # grid spacing in x and y (m)
  n_yaw: 8                     # yaw values per grid position
  grasp_phase: 1.0             # the grasp is the end of a demonstration
  frame: object                # object: ProMPs of object-frame trajectories (default); base: the paper's
  plan_selection: weighted_mahalanobis   # or mahalanobis (the paper's): how a plan picks its ProMP
  library_params: {}           # keyword arguments of alpromp.library.ProMPLibrary
  grasp_params: {}             # keyword arguments of alpromp.context.GraspPoseGMM

# Session option: cache the learner state every this many events (0: only on close).
snapshot_every: 20

# Session option: how near (metres in x and y, radians in yaw) a demonstration or an infeasible
# label must be to a proposal to answer it (default [0.02, 0.05]): the object stands where the
# teacher put it, not exactly where it was proposed.
answer_tolerance: [0.02, 0.05]

# Session option: `session add` cuts the rest at the start and the end of each demonstration
# (the tool slower than 1 cm/s) unless --no-trim-rest; false: only with --trim-rest.
trim_rest: false

# Session option: how far (metres, horizontally) a demonstration's grasp, its last pose, may lie
# from the object of its context before `add` refuses it unless --force (default: 0.25, or the
# footprint's farthest corner plus 0.10 where that is larger).
# grasp_distance: 0.25

# Your robot's check of every plan (docs/your-robot.md): its MJCF or URDF model (relative to this
# file), the end effector (a site or a body / URDF link), joint velocity limits (rad/s), the table
# and the object's box. `session plan` and the page then fall back to the next-ranked plan when
# the robot refuses one, and `session plan --space joint` writes joint trajectories.
# robot:
#   model: ../src/alpromp/sim/assets/iiwa14.xml
#   end_effector: tcp
#   home: [0, 0.385, 0, -1.937, 0, 0.819, 0]
#   max_joint_velocity: [1.484, 1.484, 1.745, 1.309, 2.269, 2.356, 2.356]
#   max_slowdown: 3
#   table_height: -0.20
#   object: {size: [0.265, 0.08, 0.20], center: [0.08, 0, 0]}

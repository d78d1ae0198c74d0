"""The active learner: which task instance should the teacher demonstrate next? (Sec. III-C)

:class:`ActiveLearner` runs the paper's loop: propose a context :math:`\\eta^* = \\arg\\max U(\\eta)`
over the task region :math:`C_d` (the first ``n_initial`` by seeded random sampling), receive a
demonstration or an "infeasible" label, update the ProMP library and the grasp-pose GMM, repeat
until a budget or the stopping criterion (max Greatest Mahalanobis Distance over the region
below ``stop_threshold``) is met.

Determinism: every random draw uses a generator seeded by ``(seed, number of labels so far,
purpose)``, so the learner carries no RNG state: proposing twice without new data gives the
same proposal, and replaying the same labels reproduces the same learner exactly.

Strategies are the registered objects of :mod:`alpromp.strategies`, named by ``strategy``.

Feasible / infeasible regions (Sec. V-C): the ProMP mixture is the positive class (Eq. (5) at
the grasp, mixing weights :math:`\\pi_j = N_j / N`) and a GMM over the *positions* of the
contexts labelled infeasible (``(x, y)``; of another context type, its dimensions in metres;
:data:`NEGATIVE_GMM`) is the negative class (a uniform density over the region until the first
label). The two densities are calibrated against each other,
see :meth:`ActiveLearner.feasible_probability`; ``strategy="feasibility"`` proposes where the
two-class entropy of that probability is highest.

Frames (``frame``): the paper's ProMPs hold trajectories in the robot base frame
(``frame="base"``); the via-point that depends on the context is the grasp, the grasp GMM's
components mapped to the base frame at the grasp phase (Sec. III-D). Their approach, a straight
line along the grasp's own axis, rotates with the object's yaw, which a Gaussian over base-frame
trajectories conditioned on the grasp alone cannot represent. With ``frame="object"`` (the
default) each demonstration is expressed in its object's frame before it enters the library:
there the grasp and the approach are the same for every pose of the object, and what depends on
the context is where the robot *starts*, seen from the object
(:class:`~alpromp.context.StartPoseModel`). Every acquisition function then compares that start
pose with the ProMPs' marginals at phase 0 (the same equations, another via-point); a plan
conditions the chosen ProMP on the start (phase 0), keeps the ProMP's own grasp (or, with
``grasp_source="gmm"``, conditions on the nearest grasp component too), all in the object
frame, and maps the mean back to the base frame.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from alpromp import acquisition, planning
from alpromp._params import Parameters
from alpromp._state import json_safe
from alpromp._validation import check_trajectory_order
from alpromp.compat import upgrade_learner_params
from alpromp.context import REGION_TOLERANCE, TaskRegion, check_angle, check_symmetry, yaw_period
from alpromp.context_types import BoxRegion, ContextType, region_from_dict, type_of, wrap
from alpromp.demonstration import DEFAULT_GRASP_DISTANCE, check_grasp, validate_demonstration
from alpromp.library import AddResult, ProMPLibrary
from alpromp.planning import PlanCheck
from alpromp.poses import check_poses, make_continuous, rotation_angle
from alpromp.promp import ProMP
from alpromp.strategies import AcquisitionModel, get_strategy
from alpromp.success import SuccessEstimate, SuccessModel
from alpromp.via_points import GraspPoseGMM, StartPoseModel, fit_gmm

if TYPE_CHECKING:
    from sklearn.mixture import GaussianMixture

FRAMES = ("object", "base")
PLAN_SELECTIONS = ("weighted_mahalanobis", "mahalanobis")
LIKELIHOODS = acquisition.LIKELIHOODS
GRASP_SOURCES = ("promp", "gmm")
BATCH_SELECTIONS = acquisition.BATCH_SELECTIONS
# "covered" contexts lie inside it (see alpromp.acquisition)
COVERAGE_RADIUS = acquisition.COVERAGE_RADIUS
#: The negative class of Sec. V-C: a GMM over infeasible positions with at most this many
#: components (chosen by BIC) and this covariance regularisation (m^2), see :func:`fit_gmm`.
NEGATIVE_GMM = {"max_components": 4, "reg_covar": 1e-3}


@dataclass(frozen=True)
class Plan:
    """A trajectory to execute for a context, from the library.

    Attributes
    ----------
    times : ndarray (T,)
    poses : ndarray (T, 7)
        End-effector poses (unit quaternions, scalar-first) ending at the grasp.
    confidence : float
        See :class:`alpromp.planning.Match`.
    promp_index, component : int
        The ProMP and grasp component chosen (Greatest Mahalanobis measure).
    distance : float
        Their Mahalanobis distance.
    rank : int
        Place of the pair in the ranking of ``plan_selection`` (0: the best); higher when a
        ``check`` refused the better ones.
    refusals : tuple of str
        Why the ``check`` refused each better-ranked plan; with ``passed`` False, this plan's too.
    passed : bool
        False when no plan tried passed the ``check`` (this is then the best-ranked one).
    p_success : float
        The predicted chance that executing this plan succeeds
        (:meth:`ActiveLearner.success_probability`; with a ``check``, its verdict on this plan).
    """

    times: np.ndarray
    poses: np.ndarray
    confidence: float
    promp_index: int
    component: int
    distance: float
    rank: int = 0
    refusals: tuple[str, ...] = ()
    passed: bool = True
    p_success: float = float("nan")


def _positions(kind: ContextType) -> list[int]:
    """The dimensions of a context type in metres (the planar ``(x, y)``: the negative class's space)."""
    return [i for i, unit in enumerate(kind.units) if unit == "m"]


class ActiveLearner(Parameters):
    """Active learning of a ProMP library over a task region.

    Parameters
    ----------
    task_region : TaskRegion
    strategy : str
        Name of a registered strategy (:func:`~alpromp.strategies.strategy_names`): ``random``,
        ``least_confident``, ``min_margin``, ``max_entropy``, ``greatest_mahalanobis``
        (default), ``feasibility`` (two-class entropy, Sec. V-C), ``expected_failure``,
        ``coverage_mahalanobis`` or one of your own (:func:`~alpromp.strategies.register_strategy`).
    seed : int
    object_height : float
        Height of the object frame origin in the base frame: the parameter of the context map
        (:attr:`context_map`).
    n_initial : int
        Proposals drawn at random before the strategy takes over (default 3).
    candidates : {"grid", "continuous"}
        ``grid``: the paper's grid (``grid_step``, ``n_yaw``), with contexts removed once
        labelled. ``continuous``: ``n_dense`` uniform samples, the ``n_refine`` best refined by
        vectorised local search (yaw wraps around).
    grid_step, n_yaw, n_dense, n_refine
        See ``candidates``.
    stop_threshold : float or None
        Stop once the max Greatest Mahalanobis Distance over the region grid is below it.
    stop_success : float or None
        Stop once the predicted success over the feasible part of the region
        (:meth:`region_success`) reaches it (beyond the paper; ``stop: {success: 0.95}`` in a
        session configuration).
    stop_confidence : float or None
        With ``stop_success``: stop only once the region's success is at least ``stop_success``
        with this probability, the one-sided lower bound of its interval
        (:meth:`~alpromp.success.SuccessEstimate.lower_bound`), not its mean (``stop: {success:
        0.95, confidence: 0.8}``). It counts every practice outcome behind the physical rate;
        without practice the bound stays low and the rule does not stop.
    success_params : dict, optional
        Keyword arguments of :class:`~alpromp.success.SuccessModel` (kernel length scales and
        priors of the predicted chance of success).
    grasp_phase : float
        Phase of the grasp in a demonstration (default 1: the end): the via-point phase of the
        grasp GMM (:attr:`grasp_model_`), the via-point model for ``frame="base"``; for
        ``frame="object"`` the via-point model is the start-pose model at phase 0.
    library_params : dict, optional
        Keyword arguments of :class:`~alpromp.library.ProMPLibrary`.
    grasp_params : dict, optional
        Keyword arguments of :class:`~alpromp.context.GraspPoseGMM` (``object_height`` is set
        from this learner).
    frame : {"object", "base"}
        Frame of the trajectories in the library (see the module docstring): ``"base"`` is the
        paper's; ``"object"`` (default) expresses each demonstration in its object's frame, and
        the library's ``quaternion_anchor`` defaults to ``"end"`` there.
    plan_selection : {"weighted_mahalanobis", "mahalanobis"}
        How :meth:`plan` picks the ProMP: ``"mahalanobis"`` is the paper's (the smallest
        Greatest-Mahalanobis distance); ``"weighted_mahalanobis"`` (default) the smallest
        :math:`d^2 - 2 \\log \\pi_j` with :math:`\\pi_j = N_j / N` (see
        :func:`~alpromp.planning.best_match`), which keeps a ProMP of one unusual
        demonstration from taking over contexts that a well-supported ProMP covers.
    likelihood : {"marginal", "conditioned"}
        :math:`p(\\eta \\mid z = j)` of Least Confident, Minimum Margin, Max Entropy and the
        feasibility class: ``"conditioned"`` is the paper's Eq. (17), ``"marginal"``
        (default) the ProMP's marginal at the via-point's phase, see
        :func:`~alpromp.acquisition.log_likelihoods` (the paper's density is uninformative for
        the start pose of object-frame ProMPs).
    grasp_source : {"promp", "gmm"}
        Where an object-frame plan's grasp comes from: the chosen ProMP's own grasp marginal
        (``"promp"``, default), or, as the paper conditions its base-frame ProMPs, also the
        nearest grasp-GMM component (``"gmm"``). With few demonstrations a GMM component can
        average grasps of different tilts, and its mean then sends the gripper into the object.
        Base-frame plans always condition on the GMM (their only via-point).
    batch_selection : {"spread", "top_k"}
        How :meth:`propose` chooses a batch of ``batch_size > 1``: ``"top_k"`` is the paper's (the
        ``k`` highest utilities, which are often neighbouring grid cells at one yaw);
        ``"spread"`` (default) the greedy local penalisation of
        :func:`~alpromp.acquisition.select_spread`, keeping later picks away from earlier ones
        and from the infeasible labels, with length scales a quarter of the region's extent
        (:func:`~alpromp.acquisition.context_length_scales`). Both take the same first pick, so a
        single proposal is the same either way.
    symmetry : int
        Order ``n`` of the object's rotational symmetry about its vertical axis (default 1:
        none; 2: a box, the same turned by :math:`\\pi`; see
        :func:`~alpromp.context.check_symmetry`): contexts whose yaws differ by a multiple of
        :math:`P = 2\\pi / n` are the same task instance. Every context that enters (a
        demonstration, an infeasible label, a practice trial, a plan) is taken to its canonical
        yaw (:meth:`canonical`, in :math:`[-\\pi / n, \\pi / n)` for a region of all
        orientations), the candidate grid and the proposals cover only that range, and a plan
        turns the wrist the shorter way (:meth:`plan`). A demonstration at yaw :math:`\\psi` is
        stored at :math:`\\psi_c = \\psi - kP` unchanged: the object frame at :math:`\\psi_c` is
        the frame at :math:`\\psi` turned by :math:`-kP` about the object's axis, a frame of the
        same physical object, so the demonstration expressed in it (``frame="object"``), and its
        grasp in the grasp GMM, is a demonstration of the canonical instance.
    """

    def __init__(
        self,
        task_region: TaskRegion,
        strategy: str = "greatest_mahalanobis",
        seed: int = 0,
        object_height: float = 0.0,
        n_initial: int = 3,
        candidates: str = "grid",
        grid_step: float = 0.05,
        n_yaw: int = 8,
        n_dense: int = 2000,
        n_refine: int = 8,
        stop_threshold: float | None = None,
        stop_success: float | None = None,
        stop_confidence: float | None = None,
        success_params: dict | None = None,
        grasp_phase: float = 1.0,
        library_params: dict | None = None,
        grasp_params: dict | None = None,
        frame: str = "object",
        plan_selection: str = "weighted_mahalanobis",
        likelihood: str = "marginal",
        grasp_source: str = "promp",
        batch_selection: str = "spread",
        symmetry: int = 1,
    ) -> None:
        self.task_region = task_region
        self.strategy = strategy
        self.seed = seed
        self.object_height = object_height
        self.n_initial = n_initial
        self.candidates = candidates
        self.grid_step = grid_step
        self.n_yaw = n_yaw
        self.n_dense = n_dense
        self.n_refine = n_refine
        self.stop_threshold = stop_threshold
        self.stop_success = stop_success
        self.stop_confidence = stop_confidence
        self.success_params = success_params
        self.grasp_phase = grasp_phase
        self.library_params = library_params
        self.grasp_params = grasp_params
        self.frame = frame
        self.plan_selection = plan_selection
        self.likelihood = likelihood
        self.grasp_source = grasp_source
        self.batch_selection = batch_selection
        self.symmetry = symmetry

    # ------------------------------------------------------------------ parameters and state
    def get_params(self) -> dict:
        """Constructor parameters (:class:`~alpromp._params.Parameters`), JSON-safe: the region as
        a dict, the parameter dicts as (copied) dicts."""
        params = super().get_params()
        params["task_region"] = self.task_region.to_dict()
        for name in ("success_params", "library_params", "grasp_params"):
            params[name] = dict(params[name] or {})
        return params

    @classmethod
    def from_params(cls, params: dict) -> ActiveLearner:
        """Build from :meth:`get_params` output (e.g. a session configuration).

        Parameters of an earlier version are upgraded first
        (:func:`alpromp.compat.upgrade_learner_params`), so an old session replays as it was
        recorded.
        """
        p = upgrade_learner_params(params)
        region = p.pop("task_region")
        return cls(region if isinstance(region, TaskRegion | BoxRegion) else region_from_dict(region), **p)

    def _validate(self) -> None:
        if not isinstance(self.task_region, TaskRegion | BoxRegion):
            raise ValueError("task_region must be a TaskRegion or a BoxRegion (alpromp.context_types)")
        get_strategy(self.strategy)  # a clear error for an unknown name
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {self.frame!r}")
        if self.plan_selection not in PLAN_SELECTIONS:
            raise ValueError(f"plan_selection must be one of {PLAN_SELECTIONS}, got {self.plan_selection!r}")
        if self.grasp_source not in GRASP_SOURCES:
            raise ValueError(f"grasp_source must be one of {GRASP_SOURCES}, got {self.grasp_source!r}")
        if self.batch_selection not in BATCH_SELECTIONS:
            raise ValueError(
                f"batch_selection must be one of {BATCH_SELECTIONS}, got {self.batch_selection!r}"
            )
        if self.likelihood not in LIKELIHOODS:
            raise ValueError(f"likelihood must be one of {LIKELIHOODS}, got {self.likelihood!r}")
        if self.candidates not in ("grid", "continuous"):
            raise ValueError(f"candidates must be 'grid' or 'continuous', got {self.candidates!r}")
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        self.context_type.context_map(self.object_height)  # a clear error for a bad object_height
        self.task_region.canonical_region(check_symmetry(self.symmetry))  # symmetry needs a heading
        for name, low in (("n_initial", 1), ("n_yaw", 1), ("n_dense", 1), ("n_refine", 1)):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if not (isinstance(self.grid_step, (int, float)) and self.grid_step > 0):
            hint = " (YAML reads 1e-2 as text: write 1.0e-2)" if isinstance(self.grid_step, str) else ""
            raise ValueError(f"grid_step must be a positive number, got {self.grid_step!r}{hint}")
        if not (isinstance(self.grasp_phase, (int, float)) and 0.0 <= self.grasp_phase <= 1.0):
            raise ValueError(f"grasp_phase must lie in [0, 1], got {self.grasp_phase!r}")
        if self.stop_threshold is not None and not isinstance(self.stop_threshold, (int, float)):
            raise ValueError(f"stop_threshold must be a number or None, got {self.stop_threshold!r}")
        target = self.stop_success
        if target is not None and not (isinstance(target, (int, float)) and 0.0 < target < 1.0):
            raise ValueError(
                f"stop_success must be a number strictly between 0 and 1 or None, got {target!r}"
            )
        confidence = self.stop_confidence
        number = isinstance(confidence, (int, float)) and not isinstance(confidence, bool)
        if confidence is not None and not (number and 0.5 <= confidence < 1.0):
            raise ValueError(f"stop_confidence must be a number in [0.5, 1) or None, got {confidence!r}")
        if confidence is not None and target is None:
            raise ValueError("stop_confidence needs stop_success: the success it must be confident of")
        try:
            SuccessModel(**(self.success_params or {}))._validate()
        except TypeError as exc:
            raise ValueError(f"bad success_params: {exc}") from None
        try:
            self._new_library()._check_params()
            self._grasp_model()._check_params()
        except TypeError as exc:
            raise ValueError(f"bad library or grasp parameters: {exc}") from None

    def _ensure_state(self) -> None:
        if hasattr(self, "library_"):
            return
        self._validate()
        self.library_ = self._new_library()
        self._grasp_fit: GraspPoseGMM | None = None  # see grasp_model_
        self.start_model_: StartPoseModel | None = None  # frame="object" only
        self.start_poses_: list[np.ndarray] = []
        self.contexts_: list[np.ndarray] = []
        self.grasp_poses_: list[np.ndarray] = []
        self.durations_: list[float] = []
        self.infeasible_: list[np.ndarray] = []
        self.outcomes_: list[np.ndarray] = []  # practice trials: the context, passed, success
        self._negative_fit: GaussianMixture | None = None  # see negative_model_
        self.grid_ = self.task_region.grid(self.grid_step, self.n_yaw, self.symmetry)
        self.available_ = np.ones(len(self.grid_), dtype=bool)

    def _new_library(self) -> ProMPLibrary:
        anchor = {"quaternion_anchor": "end"} if self.frame == "object" else {}
        return ProMPLibrary(**{"seed": self.seed, **anchor, **(self.library_params or {})})

    def _type_params(self) -> dict:
        """The via-point models' ``context_type`` (left out for the paper's planar one)."""
        name = self.context_type.name
        return {} if name == "planar" else {"context_type": name}

    def _start_model(self, start_poses: list[np.ndarray]) -> StartPoseModel:
        return StartPoseModel(object_height=self.object_height, **self._type_params()).fit(
            np.array(start_poses)
        )

    def _via_point_model(self) -> tuple[GraspPoseGMM | StartPoseModel, float]:
        """The via-point model of the library's ProMPs and its phase (see the module docstring)."""
        if self.frame == "object":
            return self.start_model_, 0.0
        return self.grasp_model_, self.grasp_phase

    def _library_trajectory(self, poses: np.ndarray, context: np.ndarray) -> np.ndarray:
        if self.frame == "base":
            return poses
        return make_continuous(self.context_map.to_object_frame(poses, context[None]))

    def _grasp_model(self) -> GraspPoseGMM:
        params = {
            "seed": self.seed,
            **(self.grasp_params or {}),
            "object_height": self.object_height,
            **self._type_params(),
        }
        return GraspPoseGMM(**params)

    @property
    def context_type(self) -> ContextType:
        """The :class:`~alpromp.context_types.ContextType` of the task region's contexts."""
        return type_of(self.task_region)

    @property
    def context_map(self) -> Any:
        """The map ``g`` of the object frames (Eq. (15)) at this learner's ``object_height``
        (:class:`~alpromp.context.PlanarContextMap` for the planar type)."""
        return self.context_type.context_map(self.object_height)

    @property
    def n_demos(self) -> int:
        """Demonstrations received."""
        return len(getattr(self, "contexts_", []))

    @property
    def n_labels(self) -> int:
        """Demonstrations plus infeasible labels received."""
        return self.n_demos + len(getattr(self, "infeasible_", []))

    def _rng(self, purpose: int) -> np.random.Generator:
        return np.random.default_rng([int(self.seed), self.n_labels, purpose])

    # ------------------------------------------------------------------ labels
    def add_demonstration(
        self,
        times: object | None,
        poses: object,
        context: object,
        *,
        allow_outside: bool = False,
        grasp_distance: float | None = None,
    ) -> AddResult:
        """Incorporate a demonstration ``(times, poses, context)`` (the order of
        :class:`~alpromp.demonstration.Demonstration`): library update (and grasp-GMM refit where
        it is used, see :attr:`grasp_model_`).

        The demonstration passes the same validation as at every other entry point
        (:func:`alpromp.demonstration.validate_demonstration`: shapes, finite real values, strictly
        increasing times, unit quaternions, positions in metres, the plausibility limits of
        :func:`alpromp.demonstration.check_motion`), its grasp (last pose) must lie within
        ``grasp_distance`` metres of the object (:func:`alpromp.demonstration.check_grasp`; None:
        :data:`~alpromp.demonstration.DEFAULT_GRASP_DISTANCE`, ``math.inf``: unchecked), and
        ``context`` must lie in the task region within :data:`~alpromp.context.REGION_TOLERANCE`
        unless ``allow_outside``. ``times`` None: one second, evenly spaced. Raises
        ``ValueError`` (a :class:`~alpromp.demonstration.DemoFormatError` for the demonstration) and
        changes nothing when a check fails; arguments in the order of earlier versions,
        ``(context, poses, times)``, are refused with a message naming today's.
        """
        self._ensure_state()
        check_trajectory_order(times, poses, context, "add_demonstration")
        ctx = self._checked_context(context, allow_outside, "add_demonstration")
        if times is None:
            times = np.linspace(0.0, 1.0, np.shape(poses)[0] if np.ndim(poses) else 0)
        demo = validate_demonstration(times, poses, source="demonstration")
        poses, t = check_poses(demo.poses), demo.times  # unit quaternions, as ever (same bits)
        limit = DEFAULT_GRASP_DISTANCE if grasp_distance is None else grasp_distance
        check_grasp(
            poses[-1],
            ctx[0],
            limit,
            override="pass grasp_distance=math.inf to add it anyway",
            context_type=self.context_type.name,
        )
        # fit everything that can fail before changing any state; the grasp GMM only where a
        # plan or a strategy needs it, else when first asked for (see grasp_model_)
        grasp_model = None
        if self._uses_grasp_model:
            grasp_model = self._grasp_model().fit(
                np.array([*self.grasp_poses_, poses[-1]]), np.array([*self.contexts_, ctx[0]])
            )
        start_model = self._start_model([*self.start_poses_, poses[0]])
        result = self.library_.add_demo(self._library_trajectory(poses, ctx[0]), t)
        self.contexts_.append(ctx[0].copy())
        self.grasp_poses_.append(poses[-1].copy())
        self.start_poses_.append(poses[0].copy())
        self.durations_.append(float(t[-1] - t[0]))
        self._grasp_fit = grasp_model
        self.start_model_ = start_model
        self._remove_candidate(ctx[0])
        return result

    def add_infeasible(self, context: object, *, allow_outside: bool = False) -> None:
        """Label ``context`` infeasible: it joins the negative-class GMM over positions.

        ``context`` must lie in the task region (see :meth:`add_demonstration`)."""
        self._ensure_state()
        ctx = self._checked_context(context, allow_outside, "add_infeasible")
        self.infeasible_.append(ctx[0].copy())
        self._negative_fit = None  # refitted when first needed (see negative_model_)
        self._remove_candidate(ctx[0])

    def add_outcome(self, context: object, plan: Plan, success: bool, *, allow_outside: bool = False) -> None:
        """Record a practice trial: the robot executed ``plan`` at ``context`` and it succeeded
        or not (beyond the paper).

        An outcome is not a demonstration: the library does not change. It is evidence of the
        chance of success (:meth:`success_probability`): of the robot's check where ``plan``
        did not pass it, of the physical success of checked plans where it did.
        """
        self._ensure_state()
        ctx = self._checked_context(context, allow_outside, "add_outcome")
        if not isinstance(plan, Plan):
            raise ValueError(f"plan must be the Plan the robot executed, got {type(plan).__name__}")
        if not isinstance(success, bool | np.bool_):
            raise ValueError(f"success must be True or False, got {success!r}")
        if success and not plan.passed:
            raise ValueError("a plan the robot's check refused was not executed: it cannot have succeeded")
        self.outcomes_.append(np.array([*ctx[0], float(plan.passed), float(success)]))

    @property
    def success_model_(self) -> SuccessModel:
        """The :class:`~alpromp.success.SuccessModel` of the evidence so far: demonstrations and
        infeasible labels (feasible or not), demonstrations and the check's verdicts on practice
        plans (the check passes or not), and the outcomes of practice plans that passed."""
        self._ensure_state()
        d = self.task_region.dim
        outcomes = np.array(self.outcomes_, dtype=float).reshape(-1, d + 2)
        demos, infeasible = (
            np.array(c, dtype=float).reshape(-1, d) for c in (self.contexts_, self.infeasible_)
        )
        executed = outcomes[:, d] == 1.0
        params = {
            "yaw_period": yaw_period(self.symmetry),
            **self._type_params(),
            **(self.success_params or {}),
        }
        return SuccessModel(**params).fit(
            (np.vstack([demos, infeasible]), np.r_[np.ones(len(demos)), np.zeros(len(infeasible))]),
            (np.vstack([demos, outcomes[:, :d]]), np.r_[np.ones(len(demos)), outcomes[:, d]]),
            (outcomes[executed, :d], outcomes[executed, d + 1]),
        )

    def teachable_failure(self, contexts: object) -> np.ndarray:
        """The chance ``(C,)`` that each context is feasible and the robot's check refuses the
        library's plan there (:meth:`~alpromp.success.SuccessModel.teachable_failure`): where a
        demonstration helps."""
        return self.success_model_.teachable_failure(self.canonical(contexts))

    def success_probability(self, contexts: object, passed: object = None) -> np.ndarray:
        """Predicted chance ``(C,)`` that the library's plan at each context succeeds.

        Parameters
        ----------
        contexts : array_like, shape (C, 3)
        passed : array_like of bool, shape (C,), optional
            The robot's check's verdicts on the plans at ``contexts``, where known (see
            :mod:`alpromp.success`).
        """
        ctx = self.canonical(contexts)
        verdicts = None if passed is None else np.asarray(passed, dtype=bool).reshape(-1)
        return self.success_model_.predict(ctx, verdicts)

    def plan_success(self, contexts: object, passed: object = None) -> np.ndarray:
        """Predicted chance ``(C,)`` that the library's plans at ``contexts`` succeed
        (:attr:`Plan.p_success`): 0 where the robot's check refused the plan (it is not executed),
        else :meth:`success_probability` given the check's verdicts ``passed`` (None: unchecked)."""
        p = self.success_probability(contexts, passed)
        if passed is None:
            return p
        return np.where(np.asarray(passed, dtype=bool).reshape(-1), p, 0.0)

    def region_success(self, level: float = 0.9) -> SuccessEstimate:
        """Predicted success over the feasible part of the task region: the region grid's
        contexts whose :meth:`feasible_probability` is at least one half (all of them before the
        first infeasible label), with a central interval of ``level``
        (:meth:`~alpromp.success.SuccessModel.region_estimate`)."""
        self._ensure_state()
        grid = self.grid_
        if self.infeasible_ and self.n_demos:
            feasible = self.feasible_probability(grid) >= 0.5
            grid = grid[feasible] if feasible.any() else grid
        return self.success_model_.region_estimate(grid, level=level)

    def success_reached(self, region: SuccessEstimate) -> bool:
        """Whether ``region`` meets the stop rule by success: its estimate reaches
        ``stop_success``, or with ``stop_confidence`` its lower bound does (False without
        ``stop_success``)."""
        if self.stop_success is None:
            return False
        if self.stop_confidence is None:
            return region.estimate >= self.stop_success
        return region.lower_bound(self.stop_confidence) >= self.stop_success

    def canonical(self, contexts: object) -> np.ndarray:
        """Contexts ``(C, 3)`` at their canonical yaw under the object's ``symmetry``
        (:meth:`TaskRegion.canonical <alpromp.context.TaskRegion.canonical>`): unchanged for
        ``symmetry=1``, else the yaw taken modulo :math:`2\\pi / n` into
        :meth:`TaskRegion.canonical_yaw_range <alpromp.context.TaskRegion.canonical_yaw_range>`."""
        return self.task_region.canonical(contexts, self.symmetry)

    def _checked_context(self, context: object, allow_outside: bool, method: str) -> np.ndarray:
        """One finite context ``(1, 3)``, canonical (:meth:`canonical`; for ``symmetry=1`` its yaw
        as given: the region and the grid take yaw modulo 2 pi), in the task region unless
        ``allow_outside``."""
        ctx = self.context_type.check(context, "context")
        if len(ctx) != 1:
            raise ValueError(f"{method} takes exactly one context")
        for name, unit, value in zip(
            self.context_type.dimensions, self.context_type.units, ctx[0], strict=True
        ):
            if unit == "rad":
                check_angle(float(value), name)
        ctx = self.canonical(ctx)
        if not allow_outside:
            self.task_region.check(ctx, REGION_TOLERANCE)
        return ctx

    @property
    def _uses_grasp_model(self) -> bool:
        """Whether plans or acquisition condition on the grasp GMM (else it is only on demand)."""
        return self.frame == "base" or self.grasp_source == "gmm"

    @property
    def grasp_model_(self) -> GraspPoseGMM | None:
        """The grasp-pose GMM (Eq. (16)) of the demonstrations, None before the first.

        Refitted after every demonstration where plans or acquisition use it (``frame="base"``
        or ``grasp_source="gmm"``); otherwise fitted when first asked for. The fit is seeded,
        so both give the same model for the same demonstrations.
        """
        if not self.n_demos:
            return None
        if self._grasp_fit is None:
            self._grasp_fit = self._grasp_model().fit(np.array(self.grasp_poses_), np.array(self.contexts_))
        return self._grasp_fit

    @property
    def negative_model_(self) -> GaussianMixture | None:
        """The negative class: a GMM over the positions of the infeasible contexts (Sec. V-C).

        None before the first infeasible label; fitted (seeded) when first needed after a label.
        """
        if not getattr(self, "infeasible_", None):
            return None
        if self._negative_fit is None:
            positions = np.array(self.infeasible_)[:, _positions(self.context_type)]
            self._negative_fit = fit_gmm(positions, **NEGATIVE_GMM, seed=self.seed)
        return self._negative_fit

    def _remove_candidate(self, context: np.ndarray) -> None:
        """Remove the grid candidate(s) within a quarter grid cell of ``context`` (so a context
        typed back from a printed proposal, or placed by hand, still counts), yaw compared modulo
        the symmetry's period :math:`2\\pi / n`."""
        diff = np.abs(self.grid_ - context)
        region = self._candidate_region
        near = np.ones(len(diff), dtype=bool)
        for i, (unit, period) in enumerate(
            zip(self.context_type.units, self.task_region.canonical_periods(self.symmetry), strict=True)
        ):
            if unit == "m":
                near &= diff[:, i] <= self.grid_step / 4
                continue
            if i == self.context_type.heading:
                period = yaw_period(self.symmetry)
            if period is not None:
                diff[:, i] = np.abs(wrap(self.grid_[:, i] - context[i], period))
            angle_cell = (region.high[i] - region.low[i]) / self.n_yaw
            near &= diff[:, i] <= angle_cell / 4
        self.available_ &= ~near

    # ------------------------------------------------------------------ utilities
    def utilities(self, contexts: object, strategy: str | None = None) -> np.ndarray:
        """Utilities ``(C,)`` of the registered ``strategy`` (default: this learner's) at ``contexts``.

        Raises
        ------
        ValueError
            For an unknown strategy, and for model-based strategies before the first demonstration.
        """
        self._ensure_state()
        chosen = get_strategy(strategy or self.strategy)
        ctx = self.canonical(contexts)
        if chosen.needs_model and self.n_demos == 0:
            raise ValueError(f"strategy {chosen.name!r} needs at least one demonstration")
        return chosen.utilities(self._acquisition_model(), ctx)

    def _acquisition_model(self) -> AcquisitionModel:
        """What the strategies score with: the library, its via-point model, the random draws'
        generator (seeded by the labels so far), the two-class model of Sec. V-C, the predicted
        chance of success (where this learner has one) and the task region."""
        model, phase = self._via_point_model()
        return AcquisitionModel(
            self.library_,
            model,
            phase,
            self.likelihood,
            self._rng(1),
            feasible_probability=self.feasible_probability,
            teachable_failure=self.teachable_failure,
            region=self._candidate_region,
        )

    def _log_feasible_density(self, ctx: np.ndarray) -> np.ndarray:
        """``log p(eta | feasible)``: the ProMP mixture (weights N_j / N) at the grasp pose."""
        from scipy.special import logsumexp  # imported here: a quarter second of start-up

        model, phase = self._via_point_model()
        log_lik = acquisition.log_likelihoods(self.library_, model, ctx, phase, self.likelihood)
        return logsumexp(log_lik + self._log_mixing_weights(), axis=1)

    def _log_mixing_weights(self) -> np.ndarray:
        """``log pi_j`` with :math:`\\pi_j = N_j / N`, the ProMPs' shares of the demonstrations."""
        counts = np.bincount(self.library_.assignments_, minlength=self.library_.n_promps)
        return np.log(counts / counts.sum())

    def feasible_probability(self, contexts: object) -> np.ndarray:
        """Two-class posterior ``p(feasible | eta)`` (uniform class prior), ``(C,)``.

        The positive-class density lives in the 7-D pose space (Eq. (5)), the negative-class
        GMM in the space of positions (``(x, y)`` for planar contexts), so their raw values are not
        comparable (the 7-D density of a tight ProMP is many orders of magnitude larger). The
        negative log-density is therefore shifted by a constant that makes both classes equally
        confident on their own labels: the median positive log-density at the demonstrated
        contexts minus the median negative log-density at the infeasible ones. Until the first
        infeasible label the negative class is uniform over the region, uncalibrated.
        """
        self._ensure_state()
        ctx = self.canonical(contexts)
        if self.n_demos == 0:
            raise ValueError("the feasibility model needs at least one demonstration")
        log_pos = self._log_feasible_density(ctx)
        if self.negative_model_ is None:
            log_neg = np.full(len(ctx), -np.log(self.task_region.area))
        else:
            negatives = np.array(self.infeasible_)
            offset = np.median(self._log_feasible_density(np.array(self.contexts_))) - np.median(
                self.negative_model_.score_samples(negatives[:, _positions(self.context_type)])
            )
            log_neg = self.negative_model_.score_samples(ctx[:, _positions(self.context_type)]) + offset
        return np.exp(log_pos - np.logaddexp(log_pos, log_neg))

    def region_greatest_mahalanobis(self) -> np.ndarray:
        """Greatest Mahalanobis Distance at every region grid context (``inf`` before any demo)."""
        self._ensure_state()
        if self.n_demos == 0:
            return np.full(len(self.grid_), np.inf)
        model, phase = self._via_point_model()
        return acquisition.greatest_mahalanobis(self.library_, model, self.grid_, phase)

    def max_greatest_mahalanobis(self) -> float:
        """Max over the region grid of the Greatest Mahalanobis Distance (the validation metric)."""
        return float(self.region_greatest_mahalanobis().max())

    # ------------------------------------------------------------------ proposals
    def propose(self, batch_size: int = 1) -> np.ndarray:
        """The next context(s) to demonstrate, ``(batch_size, 3)``."""
        self._ensure_state()
        k = int(batch_size)
        if k < 1:
            raise ValueError("batch_size must be at least 1")
        rng = self._rng(0)
        # random sampling until the strategy can score candidates, and for one that needs no model
        needs_model = get_strategy(self.strategy).needs_model
        at_random = self.n_labels < self.n_initial or self.n_demos == 0 or not needs_model
        if self.candidates == "grid":
            pool = self.grid_[self.available_]
            if len(pool) == 0:
                raise ValueError("every grid candidate has been labelled")
            k = min(k, len(pool))
            if at_random:
                return pool[rng.choice(len(pool), size=k, replace=False)]
            # ties (e.g. LC / MM / ME with one ProMP, or saturated posteriors) broken at random
            u = self.utilities(pool)
            if self.batch_selection == "top_k":
                return pool[acquisition.select(u, k, tie_breaking=rng)]
            return pool[self._spread_batch(u, pool, k, rng)]
        if at_random:
            return self._candidate_region.sample(k, rng)
        return self._refine(self._candidate_region.sample(self.n_dense, rng), k, rng)

    def _refine(self, dense: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
        """Vectorised stochastic hill climbing from the best dense candidates."""
        u = self.utilities(dense)
        n_best = max(k, int(self.n_refine))
        top = acquisition.select(u, n_best)
        best, best_u = dense[top], u[top]
        region = self._candidate_region
        d = region.dim
        scale = 0.25 * (np.array(region.high) - np.array(region.low))
        n_moves = 16
        for _ in range(6):
            scale = scale / 2.0
            moves = best[:, None, :] + rng.normal(size=(n_best, n_moves, d)) * scale
            moves = self.canonical(region.project(moves.reshape(-1, d)))
            mu = self.utilities(moves).reshape(n_best, n_moves)
            top = np.argmax(mu, axis=1)
            better = mu[np.arange(n_best), top] > best_u
            best[better] = moves.reshape(n_best, n_moves, d)[better, top[better]]
            best_u[better] = mu[better, top[better]]
        if self.batch_selection == "top_k":
            return best[acquisition.select(best_u, k)]
        # the refined optima first: the best of them is the best of all (the top-k pick)
        pool = np.concatenate([best, dense])
        return pool[self._spread_batch(np.concatenate([best_u, u]), pool, k, None)]

    def _spread_batch(
        self, u: np.ndarray, pool: np.ndarray, k: int, rng: np.random.Generator | None
    ) -> np.ndarray:
        """:func:`~alpromp.acquisition.select_spread` of ``k`` of ``pool``, away from the
        infeasible labels (ties: ``rng``)."""
        avoid = np.array(self.infeasible_, dtype=float).reshape(-1, self.task_region.dim)
        region = self._candidate_region
        scales = acquisition.context_length_scales(region)
        periods = self.task_region.canonical_periods(self.symmetry)
        return acquisition.select_spread(u, pool, k, scales, avoid, rng, periods)

    @property
    def _candidate_region(self) -> TaskRegion | BoxRegion:
        """Where proposals lie: the task region's canonical contexts (:meth:`canonical`)."""
        return self.task_region.canonical_region(self.symmetry)

    # ------------------------------------------------------------------ status and deployment
    def status(self) -> dict:
        """Summary: counts, max Greatest Mahalanobis Distance, coverage, whether to stop."""
        self._ensure_state()
        out = {
            "n_demos": self.n_demos,
            "n_promps": self.library_.n_promps,
            "n_infeasible": len(self.infeasible_),
            "max_greatest_mahalanobis": None,
            "coverage": 0.0,
            "success": None,
            "stop": False,
        }
        if self.n_demos:
            gm = self.region_greatest_mahalanobis()
            out["max_greatest_mahalanobis"] = float(gm.max())
            out["coverage"] = float(np.mean(gm <= COVERAGE_RADIUS))
            region = self.region_success()
            out["success"] = region.to_dict()
            if self.stop_confidence is not None:  # what the stop rule compares with its target
                out["success"]["confidence"] = float(self.stop_confidence)
                out["success"]["bound"] = region.lower_bound(self.stop_confidence)
            by_distance = self.stop_threshold is not None and gm.max() < self.stop_threshold
            by_success = self.stop_success is not None and self.success_reached(region)
            out["stop"] = bool(by_distance or by_success)
        return out

    def plan(
        self,
        context: object,
        rate_hz: float = 100.0,
        check: PlanCheck | None = None,
        max_tries: int = 5,
    ) -> Plan:
        """Trajectory to execute for ``context``, timed like the chosen ProMP's demonstrations.

        The (ProMP, via-point component) pair is chosen by ``plan_selection`` (the paper: the
        smallest Mahalanobis distance, the Greatest Mahalanobis measure) and the ProMP
        conditioned on it: on the grasp pose in the base frame (``frame="base"``), or on the
        start pose seen from the object at phase 0 (with ``grasp_source="gmm"`` also on the
        nearest grasp component at the grasp phase), then mapped to the base frame
        (``frame="object"``).

        For an object of ``symmetry`` :math:`n > 1` the context is first taken to its canonical
        yaw :math:`\\psi_c` (:meth:`canonical`), so every equivalent context gets the same plan.
        Its grasp can be reached in any of the :math:`n` equivalent object frames
        :math:`\\psi_c + kP` (:math:`P = 2\\pi / n`, :math:`k = 0, \\dots, n - 1`): the chosen
        pair's ProMP is conditioned in each (on the start pose seen from it, or for
        ``frame="base"`` on the grasp component mapped by it) and the plan returned is the one
        whose wrist turns the least, the smallest rotation angle between its first and its last
        orientation, :math:`\\min_k 2 \\arccos |\\langle q_0^{(k)}, q_T^{(k)} \\rangle|` (the
        canonical frame on a tie). Its ``distance`` and ``confidence`` are the pair's at
        :math:`\\psi_c`, where the library's demonstrations are.

        Parameters
        ----------
        context : array_like, shape (3,)
        rate_hz : float
            Sample rate of the returned trajectory.
        check : callable, optional
            ``check(times, poses, context) -> str | None``: the robot's own test of a plan before
            it moves (IK, joint limits, collisions with the object in its planning scene; for the
            simulator :func:`alpromp.sim.check_plan`), returning why it refuses the plan or None.
            A departure from the paper, which executes the best pair's plan: here the pairs are
            tried in ranked order and the first plan that passes is returned. If none of the
            first ``max_tries`` passes, the best-ranked plan is returned with ``passed=False``.
        max_tries : int
            Most pairs whose plans are checked.
        """
        self._ensure_state()
        if self.n_demos == 0:
            raise ValueError("no demonstrations yet: nothing to plan with")
        planning.check_max_tries(max_tries)
        ctx = self.context_type.check(context, "context")
        if len(ctx) != 1:
            raise ValueError("plan takes exactly one context")
        ctx = self.canonical(ctx)
        model, phase = self._via_point_model()
        log_prior = self._log_mixing_weights() if self.plan_selection == "weighted_mahalanobis" else None
        ranked = planning.ranked_matches(self.library_, model, ctx, phase, log_prior)
        plans = (
            self._shortest_turn_plan(model, ctx, pair, phase, rate_hz, rank)
            for rank, pair in enumerate(ranked)
        )
        chosen = planning.first_passing(plans, ctx[0], check, max_tries)
        p_success = self.plan_success(ctx, None if check is None else [chosen.passed])[0]
        return replace(
            chosen.plan, refusals=chosen.refusals, passed=chosen.passed, p_success=float(p_success)
        )

    def _shortest_turn_plan(
        self,
        model: GraspPoseGMM | StartPoseModel,
        ctx: np.ndarray,
        pair: tuple[int, int, float],
        phase: float,
        rate_hz: float,
        rank: int,
    ) -> Plan:
        """The plan of a ranked ``pair`` at the canonical ``ctx`` ``(1, 3)`` whose wrist turns the
        least among the ``symmetry`` equivalent object frames (see :meth:`plan`)."""
        plans = []
        for k in range(self.symmetry):
            turned = ctx.copy()
            if k:
                turned[:, self.context_type.heading] += k * yaw_period(self.symmetry)
            match = planning.condition_match(self.library_, model, turned, pair, phase)
            plans.append(self._plan_from(match, turned, rate_hz, rank))
        turns = [float(rotation_angle(p.poses[0, 3:], p.poses[-1, 3:])) for p in plans]
        return plans[int(np.argmin(turns))]

    def _plan_from(self, match: planning.Match, ctx: np.ndarray, rate_hz: float, rank: int) -> Plan:
        promp = match.promp
        if self.frame == "object" and self.grasp_source == "gmm":
            promp = self._condition_on_grasp(promp)
        members = np.flatnonzero(np.array(self.library_.assignments_) == match.promp_index)
        duration = float(np.mean(np.array(self.durations_)[members]))
        n = max(2, int(round(duration * rate_hz)) + 1)
        times = np.linspace(0.0, duration, n)
        poses = promp.mean_trajectory(np.linspace(0.0, 1.0, n))
        poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
        if self.frame == "object":
            poses = make_continuous(self.context_map.to_base_frame(poses, ctx))
        return Plan(times, poses, match.confidence, match.promp_index, match.component, match.distance, rank)

    def _condition_on_grasp(self, promp: ProMP) -> ProMP:
        """Condition an object-frame ProMP on the grasp component nearest its grasp marginal."""
        gmm = self.grasp_model_
        mean, cov = promp.marginal_at(self.grasp_phase)
        means, covs = acquisition.align_via_points(gmm.means_, gmm.covariances_, mean[3:])
        diff = means - mean
        d2 = np.einsum("ri,ri->r", diff, np.linalg.solve(covs + cov, diff[..., None])[..., 0])
        r = int(np.argmin(d2))
        return promp.condition(self.grasp_phase, means[r], covs[r])

    # ------------------------------------------------------------------ serialisation
    def to_state(self) -> dict:
        """Parameters and state, arrays as arrays (see :mod:`alpromp._state`)."""
        self._ensure_state()
        return {
            "params": self.get_params(),
            "library": self.library_.to_state(),
            "contexts": np.array(self.contexts_, dtype=float).reshape(-1, self.task_region.dim),
            "grasp_poses": np.array(self.grasp_poses_, dtype=float).reshape(-1, 7),
            "start_poses": np.array(self.start_poses_, dtype=float).reshape(-1, 7),
            "durations": [float(d) for d in self.durations_],
            "infeasible": np.array(self.infeasible_, dtype=float).reshape(-1, self.task_region.dim),
            "outcomes": np.array(self.outcomes_, dtype=float).reshape(-1, self.task_region.dim + 2),
            "grasp_model": None if self._grasp_fit is None else self._grasp_fit.to_state(),
            "available": self.available_,
        }

    def to_dict(self) -> dict:
        """JSON-safe dictionary; :meth:`from_dict` restores the learner exactly."""
        return json_safe(self.to_state())

    @classmethod
    def from_dict(cls, data: dict) -> ActiveLearner:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls._from_dict(data)
        except (KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"not a serialised ActiveLearner: {exc!r}") from None

    @classmethod
    def _from_dict(cls, data: dict) -> ActiveLearner:
        learner = cls.from_params(data["params"])
        learner._ensure_state()
        learner.library_ = ProMPLibrary.from_dict(data["library"])
        learner.contexts_ = [np.asarray(c, dtype=float) for c in data["contexts"]]
        learner.grasp_poses_ = [np.asarray(g, dtype=float) for g in data["grasp_poses"]]
        learner.start_poses_ = [np.asarray(g, dtype=float) for g in data.get("start_poses", [])]
        if learner.start_poses_:  # refitted deterministically from its poses
            learner.start_model_ = learner._start_model(learner.start_poses_)
        learner.durations_ = [float(d) for d in data["durations"]]
        gm = data.get("grasp_model")
        learner._grasp_fit = None if gm is None else GraspPoseGMM.from_dict(gm)
        learner.available_ = np.asarray(data["available"], dtype=bool)
        # the negative model is refitted (seeded) from its labels when first needed
        learner.infeasible_ = [np.asarray(c, dtype=float) for c in data["infeasible"]]
        learner.outcomes_ = [np.asarray(o, dtype=float) for o in data.get("outcomes", [])]
        return learner

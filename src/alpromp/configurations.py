"""Named configurations: the paper's method, the default, and the ablation steps between them.

A configuration fixes everything about the method that the experiments vary: the learner's
options (``frame``, ``plan_selection``), the ProMP library's (``library_params``) and how the
simulated robot executes a plan (``executor``, keyword arguments of
:func:`alpromp.sim.execute`). Every departure from the paper is one named option; the ablation
adds them one at a time, in this order (:data:`ABLATION`):

``paper-first-executor``
    The paper's method (base-frame ProMPs conditioned on the grasp; :math:`\\gamma I` for a new
    ProMP, :math:`\\Sigma_0` the previous estimate, :math:`\\sigma I` before the first update,
    :math:`\\lambda = 0.5`, MAD thresholds; the plan's ProMP by the smallest Mahalanobis
    distance) executed by the first version of the simulated robot, which refused a plan if any
    waypoint was more than 5 mm / 3 deg off after IK or if it exceeded a joint velocity limit.
``paper``
    The paper's method, executed as the paper's robot did: IK minimises the pose error without a
    hard tolerance except on the final approach, and a plan that is too fast is slowed down (up
    to 3x). The collision preview is unchanged. The reference for every comparison.
``fixed-prior``
    + a prior that does not decay: :math:`\\Sigma_0 = \\gamma I` at every MAP update, with
    weight :math:`\\lambda = 0.8` (the paper gives no value for :math:`\\lambda`; the first
    version, and so ``paper``, used 0.5).
``object-frame``
    + ProMPs over trajectories in the object frame, conditioned on the start pose seen from the
    object (phase 0) and the grasp (see :mod:`alpromp.learner`). Least Confident, Minimum Margin,
    Max Entropy and the feasibility class then use the ProMPs' marginal density at the start
    (``likelihood="marginal"``): the paper's conditioned density (Eq. (17)) is the same
    for every ProMP when the via-point is exact (see :func:`alpromp.acquisition.log_likelihoods`).
    A plan is conditioned on the start and, as in the paper, on the nearest grasp-GMM component.
    From here on a batch of proposals spreads out (``batch_selection="spread"``, see
    :class:`~alpromp.learner.ActiveLearner`) instead of being the paper's ``k`` highest; a single
    proposal, all the experiments ask for, is the same either way.
``own-grasp``
    + a plan keeps the ProMP's own grasp instead of conditioning on a grasp-GMM component
    (``grasp_source="promp"``): with few demonstrations a component can average grasps of
    different tilts.
``support-weighted``
    + the plan's ProMP chosen by the Mahalanobis distance weighted by the ProMP's support
    (:math:`d^2 - 2 \\log \\pi_j`). What ``ActiveLearner()`` uses.
``default``
    + the robot checks each plan before it moves (IK, joint velocity, collisions with the object
    where the context says it is: :func:`alpromp.sim.check_plan`, what a planning stack such as
    MoveIt checks) and, if it refuses the plan, takes the next pair in the ranking of
    ``plan_selection`` (up to 5; ``check`` of :meth:`alpromp.learner.ActiveLearner.plan`). The
    paper executes the best pair's plan whatever happens. What the experiments use; the check
    is the robot's, so the learner takes it as an argument of ``plan``.

Hyper-parameters were chosen on pool seed 0 and test seed 1 of ``benchmarks/generalisation.py``;
its reported numbers use other seeds (see README).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["ABLATION", "CONFIGURATIONS", "Configuration", "get_configuration", "learner_configuration"]

FIRST_EXECUTOR = {"ik_check": "every_waypoint", "over_speed": "refuse"}


@dataclass(frozen=True)
class Configuration:
    """One named configuration.

    Attributes
    ----------
    name : str
    description : str
        One line for tables.
    learner_params : dict
        Keyword arguments of :class:`~alpromp.learner.ActiveLearner` (``frame``,
        ``plan_selection``).
    library_params : dict
        Keyword arguments of :class:`~alpromp.library.ProMPLibrary`.
    executor : dict
        Keyword arguments of :func:`alpromp.sim.execute` (``ik_check``, ``over_speed``).
    checks_plans : bool
        Whether the robot checks each plan before it moves (:func:`alpromp.sim.check_plan`
        with the same ``executor`` settings) and falls back to the next-best ProMP
        (``check`` of :meth:`alpromp.learner.ActiveLearner.plan`; the check itself, a callable,
        is :func:`alpromp.experiments.trials.plan_check`'s). Recorded as ``plan_check`` by
        :meth:`to_dict` (the records' and cache keys' spelling).
    """

    name: str
    description: str
    learner_params: dict = field(default_factory=dict)
    library_params: dict = field(default_factory=dict)
    executor: dict = field(default_factory=dict)
    checks_plans: bool = False

    def to_dict(self) -> dict:
        """JSON-safe dictionary (for cache keys and records)."""
        return {
            "name": self.name,
            "learner_params": dict(self.learner_params),
            "library_params": dict(self.library_params),
            "executor": dict(self.executor),
            "plan_check": self.checks_plans,
        }


_PAPER_LEARNER = {
    "frame": "base",
    "plan_selection": "mahalanobis",
    "likelihood": "conditioned",
    "grasp_source": "gmm",
    "batch_selection": "top_k",
}
_PAPER_LIBRARY = {"prior_update": "previous", "map_weight": 0.5}
_FIXED_PRIOR = {"prior_update": "fixed", "map_weight": 0.8}
_DEFAULT_LEARNER = {
    "frame": "object",
    "plan_selection": "weighted_mahalanobis",
    "likelihood": "marginal",
    "grasp_source": "promp",
}

CONFIGURATIONS: dict[str, Configuration] = {
    c.name: c
    for c in (
        Configuration(
            "paper-first-executor",
            "paper's method, first simulated executor (every waypoint within 5 mm / 3 deg, no slow-down)",
            _PAPER_LEARNER,
            _PAPER_LIBRARY,
            FIRST_EXECUTOR,
        ),
        Configuration(
            "paper", "paper's method (executor as the paper's robot)", _PAPER_LEARNER, _PAPER_LIBRARY
        ),
        Configuration(
            "fixed-prior",
            "+ non-decaying prior (Sigma_0 = gamma I at every update, weight 0.8)",
            _PAPER_LEARNER,
            _FIXED_PRIOR,
        ),
        Configuration(
            "object-frame",
            "+ ProMPs in the object frame, conditioned on the start pose (marginal density for LC/MM/ME)",
            {
                "frame": "object",
                "plan_selection": "mahalanobis",
                "likelihood": "marginal",
                "grasp_source": "gmm",
            },
            _FIXED_PRIOR,
        ),
        Configuration(
            "own-grasp",
            "+ the ProMP's own grasp instead of conditioning on the grasp GMM",
            {
                "frame": "object",
                "plan_selection": "mahalanobis",
                "likelihood": "marginal",
                "grasp_source": "promp",
            },
            _FIXED_PRIOR,
        ),
        Configuration(
            "support-weighted",
            "+ plan's ProMP by support-weighted Mahalanobis distance",
            _DEFAULT_LEARNER,
            _FIXED_PRIOR,
        ),
        Configuration(
            "default",
            "+ each plan checked by the robot before it moves, else the next-best ProMP (the default)",
            _DEFAULT_LEARNER,
            _FIXED_PRIOR,
            checks_plans=True,
        ),
    )
}
#: The ablation, from the paper's method to the default, one change at a time.
ABLATION: tuple[str, ...] = tuple(CONFIGURATIONS)


def get_configuration(name: str) -> Configuration:
    """The configuration called ``name``; a clear ``ValueError`` for an unknown name."""
    try:
        return CONFIGURATIONS[name]
    except KeyError:
        raise ValueError(
            f"unknown configuration {name!r}; choose one of {', '.join(CONFIGURATIONS)}"
        ) from None


def learner_configuration(learner_params: Mapping[str, Any]) -> str | None:
    """The named configuration whose learner and library options ``learner_params`` (an
    ``ActiveLearner``'s ``get_params()``, as a session stores it) hold, or None.

    Configurations that differ only in how the simulated robot executes or checks a plan have
    the same learner (``paper-first-executor`` and ``paper``; ``support-weighted`` and
    ``default``): the later name is given, ``paper`` or ``default``. Parameters written before
    ``batch_selection`` existed proposed the paper's batches (``"top_k"``) and count as such.
    """
    from alpromp.library import ProMPLibrary

    library = {
        name: p.default
        for name, p in inspect.signature(ProMPLibrary).parameters.items()
        if p.default is not inspect.Parameter.empty
    }
    library.update(learner_params.get("library_params") or {})
    learner_params = {"batch_selection": "top_k", **learner_params}
    found = None
    for c in CONFIGURATIONS.values():
        if all(learner_params.get(k) == v for k, v in c.learner_params.items()) and all(
            library.get(k) == v for k, v in c.library_params.items()
        ):
            found = c.name
    return found

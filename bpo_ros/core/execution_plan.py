"""
A plan to execute, its checks before anything moves, and the report of what was done.

:class:`ExecutablePlan` is what the execution needs of a plan (from a PlacementPlan
message, ``bpo_ros.nodes.conversions``, or from the planning core, :func:`executable_plan`);
:func:`validate_plan` refuses one this robot cannot execute; :class:`ExecutionReport` and
:class:`PlacementReport` say what happened (bpo_interfaces/msg/PlacementExecution.msg).
"""

from dataclasses import dataclass, field
import math

from bpo_ros.core.coverage_path import CoveragePathOptions
from bpo_ros.core.errors import InputError, InvalidPlanError, PlacementCollisionError
from bpo_ros.core.errors import RobotMismatchError, UnknownJointsError
from bpo_ros.core.placements import polygons_overlap, transform_polygon, validate_keep_out
import numpy as np


@dataclass(frozen=True)
class PlacementTask:
    """One placement of the plan to execute."""

    #: x [m], y [m], yaw [rad] of base_link in the planning frame.
    pose: np.ndarray
    lift_m: float
    disc_indices: np.ndarray
    #: The planner's coverage-path length and cleaning time (0 = not given: recomputed).
    path_length_m: float = 0.0
    cleaning_time_s: float = 0.0


@dataclass(frozen=True)
class ExecutablePlan:
    """A plan as the execution needs it (from a PlacementPlan message or the core's plan)."""

    placements: tuple[PlacementTask, ...]
    centres: np.ndarray
    normals: np.ndarray
    radius_m: float
    robot_hash: str
    coverage_path: CoveragePathOptions = CoveragePathOptions()


def executable_plan(result, robot_hash: str, options=None) -> ExecutablePlan:
    """
    Make the chosen plan of a planning result (:func:`bpo_ros.core.pipeline.plan`) executable.

    :param options: the PlannerOptions it was made with (their coverage-path options are
        the execution's); None = the defaults.
    """
    coverage = getattr(options, 'coverage_path', None) or CoveragePathOptions()
    placements = tuple(PlacementTask(
        pose=np.asarray(p.pose, float).copy(), lift_m=float(p.lift_m),
        disc_indices=np.asarray(p.disc_indices, np.int64),
        path_length_m=float(getattr(p, 'path_length_m', 0.0)),
        cleaning_time_s=float(p.cleaning_time_s) if getattr(p, 'path_length_m', 0.0) else 0.0)
        for p in result.plan.placements)
    return ExecutablePlan(placements=placements, centres=result.discs.centres,
                          normals=result.discs.normals, radius_m=float(result.discs.radii[0]),
                          robot_hash=robot_hash, coverage_path=coverage)


@dataclass
class PlacementReport:
    """What happened at one placement (see bpo_interfaces/msg/PlacementExecution.msg)."""

    planned_pose: np.ndarray
    lift_m: float
    planned_discs: np.ndarray
    reached_pose: np.ndarray | None = None
    cleaned_discs: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    planned_path_length_m: float = 0.0
    executed_path_length_m: float = 0.0
    planned_cleaning_time_s: float = 0.0
    #: The sweep of the placement's own path (comparable with the planned time), and the
    #: sweeps after local corrections.
    cleaning_time_s: float = 0.0
    correction_time_s: float = 0.0
    correction_moves: int = 0

    @property
    def path_coverage(self) -> float:
        """Share of the planned coverage-path length executed, before re-partition [0..1]."""
        if self.planned_path_length_m <= 0.0:
            return 1.0
        return min(1.0, self.executed_path_length_m / self.planned_path_length_m)


@dataclass
class ExecutionReport:
    """The execution so far; complete when :meth:`Execution.run` returns."""

    placements: list[PlacementReport] = field(default_factory=list)
    cleaned: set = field(default_factory=set)
    planned: set = field(default_factory=set)
    started_s: float = 0.0
    finished_s: float = 0.0
    #: Placements a resumed run skipped because the progress record had them finished.
    resumed: list = field(default_factory=list)
    #: Why a resume asked for started anew ('' = resumed, or no resume asked for).
    resume_note: str = ''

    @property
    def path_coverage(self) -> float:
        """Share of the planned path length executed, all placements, before re-partition."""
        planned = sum(p.planned_path_length_m for p in self.placements)
        executed = sum(min(p.executed_path_length_m, p.planned_path_length_m)
                       for p in self.placements)
        return 1.0 if planned <= 0.0 else executed / planned

    @property
    def not_cleaned(self) -> list[int]:
        return sorted(self.planned - self.cleaned)

    @property
    def duration_s(self) -> float:
        return self.finished_s - self.started_s


def validate_plan(plan: ExecutablePlan, robot, keep_out=(), controllers=()) -> None:
    """
    Refuse a plan that cannot be executed by this robot, before anything moves.

    :param controllers: the :class:`JointController` objects that will be commanded.
    :raises InvalidPlanError: (or a subclass) naming what is wrong.
    """
    if plan.robot_hash != robot.description_hash:
        raise RobotMismatchError(
            f'the plan was made for robot description hash {plan.robot_hash or "(none)"!r}; '
            f'this robot ({robot.description_path}) has {robot.description_hash}')
    if not plan.placements:
        raise InvalidPlanError('the plan has no placements')
    count = len(plan.centres)
    if count == 0:
        raise InvalidPlanError('the plan has no discs')
    if np.shape(plan.centres) != (count, 3) or np.shape(plan.normals) != (count, 3):
        raise InvalidPlanError(f'the plan has disc centres of shape {np.shape(plan.centres)} '
                               f'and normals of shape {np.shape(plan.normals)}; expected '
                               f'({count}, 3) each')
    if not np.all(np.isfinite(plan.centres)) or not np.all(np.isfinite(plan.normals)):
        raise InvalidPlanError('a disc of the plan has a centre or a normal that is not finite')
    if np.any(np.linalg.norm(plan.normals, axis=1) < 1e-9):
        raise InvalidPlanError('a disc of the plan has a zero normal')
    if not (math.isfinite(plan.radius_m) and plan.radius_m > 0):
        raise InvalidPlanError(f'disc radius {plan.radius_m!r}; expected > 0')
    low, high = robot.lift_limits_m
    seen = set()
    for k, task in enumerate(plan.placements):
        if task.pose.shape != (3,) or not np.all(np.isfinite(task.pose)):
            raise InvalidPlanError(f'placement {k} pose {task.pose!r} is not finite x, y, yaw')
        if not low - 1e-9 <= task.lift_m <= high + 1e-9:
            raise InvalidPlanError(f'placement {k} lift {task.lift_m} m is outside the lift '
                                   f'range [{low}, {high}] m')
        for name in ('path_length_m', 'cleaning_time_s'):
            value = getattr(task, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InvalidPlanError(f'placement {k} {name} = {value!r}; expected a finite '
                                       'number >= 0 (0: not given)')
        bad = [int(i) for i in task.disc_indices if not 0 <= i < count]
        if bad:
            raise InvalidPlanError(f'placement {k} names discs {bad[:5]} of {count}')
        twice = seen.intersection(int(i) for i in task.disc_indices)
        if twice:
            raise InvalidPlanError(f'discs {sorted(twice)[:5]} are assigned to two placements')
        seen.update(int(i) for i in task.disc_indices)
    try:
        polygons = validate_keep_out(keep_out)
    except InputError as error:
        raise InvalidPlanError(str(error)) from None
    if polygons:
        outlines = transform_polygon(robot.footprint,
                                     np.array([t.pose for t in plan.placements]))
        for index, polygon in enumerate(polygons):
            hit = np.flatnonzero(polygons_overlap(outlines, polygon))
            if len(hit):
                raise PlacementCollisionError(
                    f'placement {int(hit[0])} at {np.round(plan.placements[hit[0]].pose, 3)} '
                    f'puts the footprint into keep-out polygon {index}')
    known = set(robot.arm_joints) | ({robot.lift_joint} if robot.lift_joint else set())
    for controller in controllers:
        unknown = [j for j in controller.joint_names if j not in known]
        if unknown:
            raise UnknownJointsError(f'controller joints {unknown} are not joints of robot '
                                     f'{robot.name} ({sorted(known)})')

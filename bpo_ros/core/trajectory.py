"""
From tool waypoints to a joint trajectory the arm's controller can follow.

:func:`plan_sweep` is the whole computation for a placement, the planner's and the
execution's alike: the map's configurations of the discs, the coverage path over them
(:mod:`~bpo_ros.core.coverage_path`), the IK of every waypoint
(:func:`~bpo_ros.core.trajectory_ik.solve_path_ik`) and the timed trajectory
(:func:`build_arm_trajectory`). That trajectory is a joint-space approach, then for each
strip a straight descent along the normal, the sweep, a straight retract, and a
joint-space transfer to the next strip, each segment time-parameterised with TOPP-RA
(:mod:`~bpo_ros.core.trajectory_timing`) within the URDF's velocity limits, an
acceleration limit, and, from the first descent to the last retract, the tool's speed and
acceleration along its path (the time model of :func:`~bpo_ros.core.coverage_path.
cleaning_time_s`).

The trajectory's types live in :mod:`~bpo_ros.core.trajectory_types`; the names other
modules use (:class:`TrajectoryOptions`, :class:`ArmTrajectory`, :class:`PathSolution`,
:func:`solve_path_ik`, :func:`joint_move`, :func:`split_at_rest`) are importable from
here as well.
"""

from dataclasses import dataclass

from bpo_ros.core.coverage_path import CoveragePath, CoveragePathOptions
from bpo_ros.core.coverage_path import plan_coverage_path
from bpo_ros.core.errors import check_cancelled, InputError
from bpo_ros.core.trajectory_ik import hover, PathSolution, PlacementIk, solve_path_ik
from bpo_ros.core.trajectory_timing import joint_move, line_knots, sample_segments
from bpo_ros.core.trajectory_timing import Segment, ToolKinematics, toppra_segment, trapezoid
from bpo_ros.core.trajectory_types import ArmTrajectory, split_at_rest, TrajectoryOptions
import numpy as np

__all__ = ['ArmTrajectory', 'build_arm_trajectory', 'joint_move', 'PathSolution',
           'plan_sweep', 'solve_path_ik', 'split_at_rest', 'Sweep', 'TrajectoryOptions']

#: Knot spacing of the straight moves along the normal [m] and of joint-space moves [rad].
_HOVER_STEP_M = 0.01
_JOINT_KNOT_RAD = 0.05


def build_arm_trajectory(robot, base_pose, lift_m: float, path: CoveragePath,
                         solution: PathSolution, start_q: np.ndarray,
                         options: TrajectoryOptions = TrajectoryOptions(),
                         cancelled=None) -> ArmTrajectory:
    """
    Build the arm trajectory that sweeps the reachable part of ``path``.

    From ``start_q``: a joint-space approach to ``path.options.transfer_clearance_m``
    above the first kept waypoint, a straight descent along the normal, the sweep of the
    strip, a straight retract, a joint-space transfer above the next strip, ... and a
    retract after the last strip. Waypoints ``solution`` could not reach split their
    strips. Each segment starts and ends at rest and is time-parameterised with toppra
    within the URDF's velocity limits (times ``velocity_scale``) and
    ``max_joint_acceleration_radps2``; from the first descent to the last retract also
    within ``cartesian_speed_mps`` and ``path.options.acceleration_mps2`` along the tool's
    path. The segments are sampled every ``sample_period_s``, each segment's ends and each
    waypoint's instant exactly.

    :param start_q: (n,) the arm's joints now [rad].
    :param cancelled: returns True to stop; looked at before each strip (None: never).
    :raises InputError: no waypoint is reachable, or inputs of the wrong shape.
    :raises PlanningCancelled: ``cancelled()`` said so.
    """
    dof = len(robot.arm_joints)
    start_q = np.asarray(start_q, dtype=float).reshape(-1)
    if start_q.shape != (dof,) or not np.all(np.isfinite(start_q)):
        raise InputError(f'start_q = {start_q.tolist()}; expected {dof} finite joint values')
    reachable = np.asarray(solution.reachable, dtype=bool)
    if reachable.shape != (len(path),) or solution.q.shape != (len(path), dof):
        raise InputError(f'solution for {reachable.shape} waypoints, joints '
                         f'{solution.q.shape}; the path has {len(path)} waypoints')
    kept = np.flatnonzero(reachable)
    if not len(kept):
        raise InputError(f'no waypoint of the {len(path)}-waypoint path is reachable from '
                         f'base pose {np.round(np.asarray(base_pose, float), 3).tolist()} '
                         f'at lift {lift_m} m')
    segments = _Segments(robot, lift_m, path, options)
    segments.sweep_strips(PlacementIk(robot, base_pose, lift_m, options), path.subset(reachable),
                          solution.q[kept], start_q, cancelled)
    check_cancelled(cancelled, "the sweep's timing")
    return sample_segments(tuple(robot.arm_joints), segments.segments, segments.marks, kept,
                           start_q, options.sample_period_s)


class _Segments:
    """The rest-to-rest segments of an arm trajectory as they are made, with waypoint marks."""

    def __init__(self, robot, lift_m: float, path: CoveragePath, options: TrajectoryOptions):
        self.kinematics = ToolKinematics(robot, lift_m)
        self.velocity_limits = robot.arm_joint_velocity_limits * options.velocity_scale
        self.acceleration_limits = np.full(len(robot.arm_joints),
                                           options.max_joint_acceleration_radps2)
        self.tool_speed = options.cartesian_speed_mps
        self.tool_acceleration = path.options.acceleration_mps2
        self.clearance = path.options.transfer_clearance_m
        self.max_step_rad = options.max_joint_step_rad
        #: Segments in order; marks: (segment, local time, kept waypoint index).
        self.segments: list[Segment] = []
        self.marks: list[tuple] = []
        self.contact = 0.0

    def tool_move(self, knots, ss=None) -> Segment | None:
        """Time a move through joint ``knots`` (at path parameters ``ss``; default: chords)."""
        if ss is None:
            ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(knots, axis=0),
                                                                 axis=1))])
        if ss[-1] < 1e-12:
            return None
        return toppra_segment(knots, ss, self.kinematics.tool_length(knots),
                              self.velocity_limits, self.acceleration_limits, self.tool_speed,
                              self.tool_acceleration)

    def add(self, segment: Segment | None, sweeping: bool = False) -> Segment | None:
        """Append ``segment`` (None: nothing to move), in contact if ``sweeping``."""
        if segment is not None:
            segment.contact_offset_m, segment.contact = self.contact, sweeping
            self.segments.append(segment)
        return segment

    def sweep_strips(self, ik: PlacementIk, swept: CoveragePath, q_kept: np.ndarray,
                     start_q: np.ndarray, cancelled=None):
        """Add approach or transfer, descent, sweep and retract of each strip of ``swept``."""
        here = start_q
        lengths = swept.segment_lengths
        for number, strip in enumerate(swept.strip_slices()):
            check_cancelled(cancelled, "the sweep's timing")
            rows = np.arange(strip.start, strip.stop)
            q_strip = ik.strip_turns(q_kept[rows], here)
            first, last = rows[0], rows[-1]
            above_in = hover(ik, swept.positions[first], swept.normals[first], q_strip[0],
                             self.clearance, _HOVER_STEP_M, self.max_step_rad)
            above_out = hover(ik, swept.positions[last], swept.normals[last], q_strip[-1],
                              self.clearance, _HOVER_STEP_M, self.max_step_rad)
            top_in = above_in[-1] if above_in else q_strip[0]
            if number == 0:
                self.add(trapezoid(here, top_in, self.velocity_limits,
                                   self.acceleration_limits))
            else:
                self.add(self.tool_move(line_knots(here, top_in, _JOINT_KNOT_RAD)))
            if above_in:
                self.add(self.tool_move(np.vstack([above_in[::-1], q_strip[:1]])))
            check_cancelled(cancelled, "the sweep's timing")
            if len(rows) > 1:
                ss = np.cumsum(lengths[rows])
                sweep = self.add(self.tool_move(q_strip, ss), sweeping=True)
                self.marks += [(len(self.segments) - 1, t, w)
                               for t, w in zip(sweep.marks_s, rows)]
                self.contact += float(ss[-1])
            else:
                self.marks.append((len(self.segments) - 1, self.segments[-1].duration_s, first)
                                  if self.segments else (-1, 0.0, first))
            if above_out:
                self.add(self.tool_move(np.vstack([q_strip[-1:], above_out])))
            here = above_out[-1] if above_out else q_strip[-1]


@dataclass(frozen=True)
class Sweep:
    """What a placement's arm sweeps: the path, its IK and its timed trajectory."""

    #: The coverage path over the discs the map reaches from the base pose.
    path: CoveragePath
    solution: PathSolution
    trajectory: ArmTrajectory


def _seed_sets(robot, path, lift_m: float, seed_of: dict, map_seeds, seed_poses, options,
               cancelled):
    """Yield the per-waypoint IK seeds (W, n) the sweep is solved from, one set at a time."""
    yield np.array([seed_of[int(d)] for d in path.discs])
    for other in seed_poses:
        check_cancelled(cancelled, "the sweep's IK")
        seeds = {**seed_of, **map_seeds(other)}
        there = np.array([seeds[int(d)] for d in path.discs])
        yield there
        # The path solved at the other pose from the same seeds: a few centimetres away,
        # the IK started from the map's (discrete) configurations can settle on a slower
        # branch than it did there, while the solution found there lies a few hundredths
        # of a radian from the same branch here.
        solved = solve_path_ik(robot, np.asarray(other, float), lift_m, path, there,
                               options, cancelled)
        if solved.reachable.any():
            yield np.where(solved.reachable[:, None], solved.q, there)


def plan_sweep(arm_reach, centres, normals, radius_m: float, base_pose,
               lift_m: float, disc_indices, path_options: CoveragePathOptions,
               options: TrajectoryOptions, start_q=None, seed_poses=(),
               cancelled=None) -> Sweep | None:
    """
    Plan the sweep of a placement's discs from a base pose: map, coverage path, IK, timing.

    The planner times its chosen plan with this and the execution replans with it at the
    pose actually reached, so planned and executed sweeps are the same computation.

    :param base_pose: x [m], y [m], yaw [rad] of base_link in the planning frame.
    :param disc_indices: the discs to sweep (indices into ``centres``).
    :param start_q: the arm's joints before the sweep [rad]; None = already over the
        first waypoint (no approach).
    :param seed_poses: other base poses whose map configurations seed the IK too, and
        the path's IK solved at each of them from those (the execution passes the planned
        pose): a few centimetres move the map's seeds onto another branch of the arm, and
        near a singularity one branch sweeps twice as slowly as another. Of the sweeps
        from each set of seeds, the one that reaches the most discs, then the fastest, is
        kept: a disc is cleaned once any of its waypoints is swept, and ranking by
        waypoints made the execution take a sweep 25-30 % slower for one more waypoint of
        a disc the faster sweep reached too.
    :param cancelled: returns True to stop: looked at every few waypoints of the IK
        (:data:`~bpo_ros.core.trajectory_ik.CANCEL_BLOCK_WAYPOINTS`), after the coverage
        path, before each seed pose's map query, twice in each strip's timing and before
        the sampling, so no stretch between two looks is longer than a few milliseconds
        (the washbasin's placements at poses 2 cm / 2 degrees off, quiet machine: 0.5 ms
        median, 8.9 ms at most, against 17.6 ms with one look per strip; a whole
        plan_sweep 0.2-0.6 s). None: never.
    :raises PlanningCancelled: ``cancelled()`` said so.
    :returns: None when the map reaches none of the discs or IK none of the waypoints.
    """
    robot = arm_reach.robot
    discs = np.asarray(disc_indices, dtype=np.int64)
    if not len(discs):
        return None
    pose = np.asarray(base_pose, dtype=float)

    def map_seeds(at_pose) -> dict:
        answer = arm_reach.query(np.asarray(at_pose, float)[None], centres[discs],
                                 normals[discs], lift_m)
        reachable = answer.reachable[0]
        if not reachable.any():
            return {}
        seeds = arm_reach.joint_configurations(answer.config_index[0, reachable],
                                               answer.first_joint_rad[0, reachable])
        return dict(zip(discs[reachable].tolist(), seeds))

    seed_of = map_seeds(pose)
    if not seed_of:
        return None
    path = plan_coverage_path(centres, normals, radius_m, discs, path_options)
    check_cancelled(cancelled, 'the coverage path')
    usable = np.array([int(d) in seed_of for d in path.discs], dtype=bool)
    if not usable.any():
        return None
    path = path.subset(usable)
    best, best_key = None, None
    for waypoint_seeds in _seed_sets(robot, path, lift_m, seed_of, map_seeds, seed_poses,
                                     options, cancelled):
        solution = solve_path_ik(robot, pose, lift_m, path, waypoint_seeds, options, cancelled)
        if not solution.reachable.any():
            continue
        first_q = solution.q[np.flatnonzero(solution.reachable)[0]]
        trajectory = build_arm_trajectory(robot, pose, lift_m, path, solution,
                                          first_q if start_q is None else start_q, options,
                                          cancelled)
        key = (-len(np.unique(path.discs[solution.reachable])),
               trajectory.cleaning_end_s - trajectory.cleaning_start_s)
        if best_key is None or key < best_key:
            best, best_key = Sweep(path=path, solution=solution, trajectory=trajectory), key
    return best

"""
From a coverage path's tool waypoints to arm joints: IK of every waypoint, no jumps.

:func:`solve_path_ik` solves every waypoint of a :class:`~bpo_ros.core.coverage_path.
CoveragePath` with :class:`~bpo_ros.core.inverse_kinematics.DiscIk` at the base pose
actually reached: a strip starts from the map's configuration of its disc and continues
from the previous waypoint's solution, and a waypoint whose solution would jump is
dropped, so no kept strip jumps. :class:`PlacementIk` is that IK at one placement (base
pose and lift) with targets in the planning frame; :func:`hover` solves the straight
line along the normal above a contact waypoint (the descent and the retract).
"""

from dataclasses import dataclass
import math

from bpo_ros.core.arm_reach import world_T_base
from bpo_ros.core.coverage_path import CoveragePath
from bpo_ros.core.errors import check_cancelled, InputError
from bpo_ros.core.inverse_kinematics import DiscIk, IkOptions
from bpo_ros.core.trajectory_types import TrajectoryOptions
import numba
import numpy as np

#: Other branches of the arm tried for a whole path (besides its first waypoint's seed),
#: and the joint change [rad] that counts as a change of branch.
_BRANCHES = 3
_BRANCH_CHANGE_RAD = 1.0
#: Waypoints solved between two looks at the cancel flag (a few IK solves each: tens of
#: milliseconds).
CANCEL_BLOCK_WAYPOINTS = 8


@dataclass(frozen=True)
class PathSolution:
    """Arm joints for each waypoint of a coverage path."""

    #: (W, n) arm joint values per waypoint [rad]; NaN rows where not reachable.
    q: np.ndarray
    #: (W,) bool: the waypoint has a solution that continues its strip without a jump.
    reachable: np.ndarray


class PlacementIk:
    """
    DiscIk at one base pose and lift, with targets in the planning frame.

    Solutions are polished to a fifth of the tolerance (the solver stops at half of what
    it is asked), so that the tool's path between waypoints is smooth; where that fails,
    the tolerance itself is accepted.
    """

    def __init__(self, robot, base_pose, lift_m: float, options: TrajectoryOptions):
        pose = np.asarray(base_pose, dtype=float).reshape(-1)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise InputError(f'base_pose = {base_pose!r}; expected finite (x, y, yaw)')
        self.base_T_world = np.linalg.inv(world_T_base(pose)[0])
        tolerance, cone = options.position_tolerance_m, options.approach_cone_deg
        self._solver = DiscIk(robot, lift_m, IkOptions(position_tolerance_m=0.2 * tolerance,
                                                       approach_cone_deg=cone))
        self._tolerances = (0.2 * tolerance, tolerance)
        self.low = np.ascontiguousarray(robot.arm_joint_limits[:, 0], dtype=float)
        self.high = np.ascontiguousarray(robot.arm_joint_limits[:, 1], dtype=float)
        # Revolute joints with a turn or more of travel: the same pose a turn apart.
        revolute = np.array([robot.model.joints[robot.model.getJointId(j)].shortname()
                             .startswith('JointModelR') for j in robot.arm_joints])
        self.wraps = revolute & (self.high - self.low >= 2.0 * math.pi - 1e-9)

    def to_base(self, positions: np.ndarray, normals: np.ndarray):
        rotation, offset = self.base_T_world[:3, :3], self.base_T_world[:3, 3]
        return positions @ rotation.T + offset, -(normals @ rotation.T)

    def solve(self, target: np.ndarray, direction: np.ndarray, seed: np.ndarray):
        """Return arm joints for a target (base frame) from one seed, or None; turns near it."""
        # Fine first, else the tolerance itself: one run of the solver answers both.
        solution = self._solver.solve_tiers(target, direction, seed, self._tolerances)
        return None if solution is None else self.nearest_turn(solution.arm_q, seed)

    def strip_turns(self, q_strip: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Shift a strip's freely turning joints by whole turns to start near ``reference``."""
        turns = np.round((reference - q_strip[0]) / (2.0 * math.pi))
        shifted = q_strip + 2.0 * math.pi * turns
        inside = np.all((shifted >= self.low - 1e-9) & (shifted <= self.high + 1e-9), axis=0)
        return np.where(self.wraps & inside, shifted, q_strip)

    def nearest_turn(self, q: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Shift joints that turn freely by whole turns towards ``reference``, within limits."""
        return _nearest_turn(np.asarray(q, dtype=float), np.asarray(reference, dtype=float),
                             self.low, self.high, self.wraps)


@numba.njit(nogil=True, cache=True)
def _nearest_turn(q, reference, low, high, wraps):
    """
    Return ``q`` with each wrapping joint turned by the whole turns nearest ``reference``.

    Compiled: a sweep asks it some 10 000 times, where numpy's passes over six joints cost
    10 us a call. Rounding half to even, as numpy's.
    """
    out = q.copy()
    turn = 2.0 * math.pi
    for k in range(len(q)):
        if wraps[k]:
            shifted = q[k] + turn * np.rint((reference[k] - q[k]) / turn)
            if shifted >= low[k] - 1e-9 and shifted <= high[k] + 1e-9:
                out[k] = shifted
    return out


def hover(ik: PlacementIk, position, normal, q_contact, height_m: float, step_m: float,
          max_step_rad: float) -> list[np.ndarray]:
    """
    IK along the normal from a contact waypoint up to ``height_m`` above it.

    :returns: configurations from just above the contact to the top (each seeded from the
        one below); it stops early where IK fails or would jump.
    """
    pieces = max(1, math.ceil(height_m / step_m - 1e-9)) if height_m > 0 else 0
    out, previous = [], q_contact
    for k in range(1, pieces + 1):
        target, direction = ik.to_base((position + normal * height_m * k / pieces)[None],
                                       normal[None])
        q = ik.solve(target[0], direction[0], previous)
        if q is None or np.max(np.abs(q - previous)) > max_step_rad:
            break
        out.append(q)
        previous = q
    return out


def solve_path_ik(robot, base_pose, lift_m: float, path: CoveragePath, seeds: np.ndarray,
                  options: TrajectoryOptions = TrajectoryOptions(),
                  cancelled=None) -> PathSolution:
    """
    Solve the IK of every waypoint of ``path`` at a base pose and lift.

    The waypoints of a strip are solved in order, each seeded from the previous one's
    solution and then from its own seed ``seeds[w]``; a solution that differs from the
    previous waypoint's by more than ``max_joint_step_rad`` in any joint is not taken.
    Where neither seed gives one, the waypoint is dropped (``reachable`` False) and the
    strip goes on after it as a new run: a kept run never jumps.

    A run (the first waypoint of a strip, or the one after a dropped waypoint) starts from
    ``seeds[w]`` or from the last solution before it, whichever carries the run further,
    ties to the one nearer the last solution: the map's seeds of neighbouring strips may
    lie on other branches of the arm (shoulder, elbow, wrist), and each change of branch
    costs a long joint-space transfer. For the same reason the whole path is solved again
    from up to three strip seeds on other branches, unless the first solution reaches
    every waypoint without changing branch; the most waypoints, then the least joint
    change between runs, win. On the washbasin this avoided a shoulder flip that took
    25 s of a 100 s sweep.

    :param base_pose: x [m], y [m], yaw [rad] of base_link in the planning frame.
    :param lift_m: lift position [m].
    :param seeds: (W, n) per-waypoint seed, e.g. the map's configuration of the
        waypoint's disc; NaN rows: no seed of its own.
    :param cancelled: returns True to stop; looked at before each run and every
        :data:`CANCEL_BLOCK_WAYPOINTS` waypoints of it (None: never).
    :raises PlanningCancelled: ``cancelled()`` said so.
    """
    count, dof = len(path), len(robot.arm_joints)
    seeds = np.asarray(seeds, dtype=float)
    if seeds.shape != (count, dof):
        raise InputError(f'seeds has shape {seeds.shape}; expected ({count}, {dof}): one '
                         'arm configuration per waypoint')
    solver = _PathSolver(PlacementIk(robot, base_pose, lift_m, options), path, seeds,
                         options.max_joint_step_rad, cancelled)
    q, best_key = None, None
    for branch in solver.branches():
        candidate, jumps = solver.solve_all(branch)
        reached = int(np.all(np.isfinite(candidate), axis=1).sum())
        key = (-reached, float(jumps.sum()))
        if best_key is None or key < best_key:
            q, best_key = candidate, key
        if reached == count and np.all(jumps <= _BRANCH_CHANGE_RAD):
            break
    return PathSolution(q, np.all(np.isfinite(q), axis=1))


class _PathSolver:
    """The runs of one path's waypoints at one placement, each solved once."""

    def __init__(self, ik: PlacementIk, path: CoveragePath, seeds: np.ndarray,
                 max_step_rad: float, cancelled=None):
        self.ik, self.path, self.seeds, self.max_step_rad = ik, path, seeds, max_step_rad
        self.cancelled = cancelled
        self.targets, self.directions = ik.to_base(path.positions, path.normals)
        self.own_seed = np.all(np.isfinite(seeds), axis=1)
        # A run depends only on where it starts, where its strip ends and its first seed:
        # the branches solve the same runs from the same map seeds again (half the IK
        # work of a sweep on the washbasin), so each is solved once.
        self._runs: dict[tuple[int, int, bytes], list[np.ndarray]] = {}

    def branches(self) -> list:
        """
        Return the branch seeds the whole path is solved from: None first, then others.

        One branch of the arm throughout is best where it reaches everything: the path is
        solved from its first waypoint's seed, and again from the first few seeds of other
        strips that lie on other branches (until one reaches every waypoint without
        changing branch); the most waypoints, then the least jumping, win.
        """
        ik, seeds = self.ik, self.seeds
        firsts = np.flatnonzero(self.path.strip_starts & self.own_seed)
        branches = [None]
        for w in firsts[1:]:
            if len(branches) > _BRANCHES:
                break
            if all(np.max(np.abs(ik.nearest_turn(seeds[w], other) - other)) >
                   _BRANCH_CHANGE_RAD for other in [seeds[firsts[0]]] + branches[1:]):
                branches.append(seeds[w])
        return branches

    def run_from(self, first: int, stop: int, start_seed: np.ndarray) -> list[np.ndarray]:
        """Solutions of waypoints first, first + 1, ... up to the first that fails."""
        key = (first, stop, np.asarray(start_seed, dtype=float).tobytes())
        if key not in self._runs:
            self._runs[key] = self._solve_run(first, stop, start_seed)
        return self._runs[key]

    def _solve_run(self, first: int, stop: int, start_seed: np.ndarray) -> list[np.ndarray]:
        ik, seeds, targets, directions = self.ik, self.seeds, self.targets, self.directions
        check_cancelled(self.cancelled, "the sweep's IK")
        solution = ik.solve(targets[first], directions[first], start_seed)
        if solution is None:
            return []
        run = [solution]
        for w in range(first + 1, stop):
            if (w - first) % CANCEL_BLOCK_WAYPOINTS == 0:
                check_cancelled(self.cancelled, "the sweep's IK")
            previous, solution = run[-1], None
            for seed in [previous] + ([seeds[w]] if self.own_seed[w] else []):
                candidate = ik.solve(targets[w], directions[w], seed)
                if candidate is not None:
                    candidate = ik.nearest_turn(candidate, previous)
                    if np.max(np.abs(candidate - previous)) <= self.max_step_rad:
                        solution = candidate
                        break
            if solution is None:
                break
            run.append(solution)
        return run

    def solve_all(self, branch: np.ndarray | None):
        """Solve every run, the first one also from ``branch``; return q and the jumps [rad]."""
        seeds, own_seed = self.seeds, self.own_seed
        q = np.full(seeds.shape, np.nan)
        last, jumps = branch, []
        for strip in self.path.strip_slices():
            w = strip.start
            while w < strip.stop:
                best, best_key = [], None
                for start_seed in ([seeds[w]] if own_seed[w] else []) + \
                        ([last] if last is not None else []):
                    run = self.run_from(w, strip.stop, start_seed)
                    if not run:
                        continue
                    jump = 0.0 if last is None else \
                        float(np.max(np.abs(self.ik.nearest_turn(run[0], last) - last)))
                    key = (-len(run), jump)
                    if best_key is None or key < best_key:
                        best, best_key = run, key
                if best:
                    q[w:w + len(best)] = best
                    if w > 0 and np.isfinite(q[:w]).any():
                        jumps.append(best_key[1])
                    last = best[-1]
                # The waypoint after a run failed: dropped, so that the run ends there.
                w += len(best) + 1
        return q, np.array(jumps)

"""
Local fine-tuning of chosen base placements (the paper's local base placement search).

Each placement in turn moves on a finer grid than the candidates' (``step_xy_m``,
``step_yaw_deg``) and over the lift's travel, keeping the others fixed: a move is kept if
it raises the set's coverage, or keeps it and lowers the (estimated) time. The robot's
footprint never enters the fixture's footprint or a keep-out polygon. Repeats until no
placement moves or ``max_rounds`` is reached.

With the robust objective the set is scored on what each placement reaches robustly
(:func:`~bpo_ros.core.placement_query.robust_reachable`), the matrix the search ran on.
:func:`refine_chosen` fine-tunes the chosen plan and adds what the final answer reports:
the robust rows and the share the environment check takes.
"""

from dataclasses import dataclass
import math

from bpo_ros.core.errors import check_cancelled, check_number
from bpo_ros.core.objectives import evaluate, PlacementProblem
from bpo_ros.core.placement_query import robust_reachable, RobustOptions
from bpo_ros.core.placements import collision_free
import numpy as np


@dataclass(frozen=True)
class RefinementOptions:
    """Step sizes and extent of the local search."""

    step_xy_m: float = 0.01
    step_yaw_deg: float = 5.0
    #: Moves tried per axis on each side of the current pose, per round.
    steps: int = 1
    #: Lift positions tried over the lift's travel.
    lift_levels: int = 11
    max_rounds: int = 8

    def __post_init__(self):
        check_number('step_xy_m', self.step_xy_m, 1e-4, 1.0)
        check_number('step_yaw_deg', self.step_yaw_deg, 0.01, 180.0)
        for name, low in (('steps', 1), ('lift_levels', 1), ('max_rounds', 0)):
            check_number(name, getattr(self, name), low, 1000, whole=True)


@dataclass
class RefinedSet:
    """Placements after fine-tuning, with the map's rows for them."""

    poses: np.ndarray           # (k, 3)
    lifts_m: np.ndarray         # (k,)
    reachable: np.ndarray       # (k, M)
    manipulability: np.ndarray  # (k, M)
    config_index: np.ndarray    # (k, M)
    first_joint_rad: np.ndarray  # (k, M)
    moves: int = 0
    #: (k, M) bool: reached from each pose and its perturbed poses; None: not computed.
    robust_reachable: np.ndarray | None = None
    #: Share of the surface the environment check takes from the placements (the map's
    #: answer without it, less with it); None: no check.
    environment_lost_coverage: float | None = None


def _better(candidate: tuple[float, float], current: tuple[float, float]) -> bool:
    """Coverage first (to a part in a million), then time."""
    if candidate[0] > current[0] + 1e-6:
        return True
    return abs(candidate[0] - current[0]) <= 1e-6 and candidate[1] < current[1] - 1e-6


def _scores_replacing(problem: PlacementProblem, poses, reachable, manipulability, slot,
                      candidate_poses, candidate_reachable, candidate_manipulability):
    """(coverage, time) of the set with placement ``slot`` replaced by each candidate."""
    others = [k for k in range(len(poses)) if k != slot]
    count = len(candidate_poses)
    local = PlacementProblem(
        poses=np.vstack([poses[others], candidate_poses]),
        reachable=np.vstack([reachable[others], candidate_reachable]),
        manipulability=np.vstack([manipulability[others], candidate_manipulability]),
        centres=problem.centres, areas=problem.areas, pitch_m=problem.pitch_m,
        arm_speed_mps=problem.arm_speed_mps, base_speed_mps=problem.base_speed_mps,
        mount_offset_m=problem.mount_offset_m)
    genes = np.column_stack([np.tile(np.arange(len(others)), (count, 1)),
                             len(others) + np.arange(count)])
    evaluation = evaluate(local, genes)
    return evaluation.coverage, evaluation.time_s


def _neighbours(pose, lift, stage, robot, options):
    """Poses and lifts to try around one placement: its lift sweep, or its pose grid."""
    if stage == 'lift':
        low, high = robot.lift_limits_m
        if high <= low:
            return np.empty((0, 3)), np.empty(0)
        levels = np.linspace(low, high, options.lift_levels)
        return np.tile(pose, (len(levels), 1)), levels
    steps = np.arange(-options.steps, options.steps + 1)
    dx, dy, dyaw = np.meshgrid(steps * options.step_xy_m, steps * options.step_xy_m,
                               steps * math.radians(options.step_yaw_deg), indexing='ij')
    poses = pose + np.stack([dx.ravel(), dy.ravel(), dyaw.ravel()], axis=1)
    poses[:, 2] = np.arctan2(np.sin(poses[:, 2]), np.cos(poses[:, 2]))
    return poses, np.full(len(poses), lift)


#: The map's per-placement rows fine-tuning keeps.
_ROWS = ('reachable', 'manipulability', 'config_index', 'first_joint_rad')
#: Most (placement, disc) pairs :class:`_MapAnswers` keeps (about 25 bytes each).
_KEPT_PAIRS = 4_000_000


class _MapAnswers:
    """
    The map's rows for (pose, lift) placements, each asked once in a fine-tuning.

    The local search asks again and again for the same placements (the current one in
    each stage, all of a round that moves nothing); the map answers each pair on its own,
    so a row kept is the row a new query would give. Keyed by the pose's and lift's exact
    values; at most :data:`_KEPT_PAIRS` pairs are kept (then rows are asked anew).
    """

    def __init__(self, arm_reach, discs, occupancy, robust, cancelled):
        self._reach, self._discs = arm_reach, discs
        self._occupancy, self._options, self._cancelled = occupancy, robust, cancelled
        self._nominal, self._robust = {}, {}
        self._room = _KEPT_PAIRS // max(1, len(discs))

    @staticmethod
    def _keys(poses, lifts):
        return [(pose.tobytes(), float(lift)) for pose, lift in zip(poses, lifts)]

    def _missing(self, kept, keys) -> np.ndarray:
        return np.array([i for i, key in enumerate(keys) if key not in kept], dtype=np.int64)

    def _keep(self, kept, keys, rows) -> None:
        for key, row in zip(keys, rows):
            if len(self._nominal) + len(self._robust) >= self._room:
                return
            kept[key] = row

    def nominal(self, poses: np.ndarray, lifts: np.ndarray) -> dict:
        """Each placement's map rows (n, M) by name (:data:`_ROWS`)."""
        keys = self._keys(poses, lifts)
        missing = self._missing(self._nominal, keys)
        fresh = {}
        if len(missing):
            answer = self._reach.query(poses[missing], self._discs.centres,
                                       self._discs.normals, lift_heights_m=lifts[missing],
                                       occupancy=self._occupancy)
            fresh = {keys[i]: tuple(getattr(answer, name)[k] for name in _ROWS)
                     for k, i in enumerate(missing)}
            self._keep(self._nominal, fresh.keys(), fresh.values())
        found = [fresh[key] if key in fresh else self._nominal[key] for key in keys]
        return {name: np.array([row[k] for row in found]).reshape(len(keys), len(self._discs))
                for k, name in enumerate(_ROWS)}

    def robust(self, poses: np.ndarray, lifts: np.ndarray, nominal: np.ndarray) -> np.ndarray:
        """Each placement's robust row (n, M) (:func:`robust_reachable` of its map rows)."""
        keys = self._keys(poses, lifts)
        missing = self._missing(self._robust, keys)
        fresh = {}
        if len(missing):
            answer = robust_reachable(self._reach, self._discs, poses[missing],
                                      lifts[missing], nominal[missing], self._options,
                                      self._occupancy, self._cancelled)
            fresh = dict(zip((keys[i] for i in missing), answer))
            self._keep(self._robust, fresh.keys(), fresh.values())
        found = [fresh[key] if key in fresh else self._robust[key] for key in keys]
        return np.array(found, dtype=bool).reshape(len(keys), len(self._discs))


def _best_move(answers, problem: PlacementProblem, poses: np.ndarray, rows: dict, slot: int,
               candidates: np.ndarray, candidate_lifts: np.ndarray, robust):
    """
    Return the best of one stage's candidates for ``slot``, if it beats the current placement.

    :returns: (the candidate's index, its map rows, its searched row), or None.
    """
    result = answers.nominal(candidates, candidate_lifts)
    now_coverage, now_time = _scores_replacing(
        problem, poses, rows['searched'], rows['manipulability'], slot,
        poses[slot:slot + 1], rows['searched'][slot:slot + 1],
        rows['manipulability'][slot:slot + 1])
    searched = result['reachable']
    if robust is not None:
        # Robust rows are subsets of the nominal ones: a candidate whose set falls short
        # of the current coverage even nominally cannot win.
        bound, _ = _scores_replacing(
            problem, poses, rows['searched'], rows['manipulability'], slot,
            candidates, result['reachable'], result['manipulability'])
        hopeful = bound >= now_coverage[0] - 1e-6
        searched = np.zeros_like(result['reachable'])
        searched[hopeful] = answers.robust(candidates[hopeful], candidate_lifts[hopeful],
                                           result['reachable'][hopeful])
    coverage, time_s = _scores_replacing(
        problem, poses, rows['searched'], rows['manipulability'], slot,
        candidates, searched, result['manipulability'])
    best = int(np.lexsort((time_s, -np.round(coverage, 6)))[0])
    if not _better((coverage[best], time_s[best]), (now_coverage[0], now_time[0])):
        return None
    return best, result, searched


def refine(arm_reach, discs, poses: np.ndarray, lifts_m: np.ndarray,
           fixture, keep_out, problem: PlacementProblem, options: RefinementOptions,
           occupancy=None, fine_tune: bool = True,
           robust: RobustOptions | None = None, cancelled=None) -> RefinedSet:
    """
    Fine-tune a set of placements; with ``fine_tune`` False only query them.

    :param problem: gives the speeds and disc data for the objectives.
    :param fixture: the :class:`~bpo_ros.core.placements.FloorFootprint` to keep clear of.
    :param robust: score on robust reachability (the robust objective); None: nominal.
    :param cancelled: returns True to stop; checked before each move's queries.
    """
    poses = np.array(poses, dtype=float)
    lifts = np.array(lifts_m, dtype=float)
    names = _ROWS
    robot = arm_reach.robot
    answers = _MapAnswers(arm_reach, discs, occupancy, robust, cancelled)
    rows = answers.nominal(poses, lifts)
    rows['searched'] = rows['reachable'] if robust is None else \
        answers.robust(poses, lifts, rows['reachable'])
    moves = 0
    for _ in range(options.max_rounds if fine_tune else 0):
        moved = False
        # A placement's pose changes only in its own turn, so every lift stage of the
        # round is known now: one query for all of them (kept for their turns).
        check_cancelled(cancelled, 'fine-tuning')
        sweeps = [_neighbours(poses[slot], lifts[slot], 'lift', robot, options)
                  for slot in range(len(poses))]
        ahead = np.vstack([candidates for candidates, _ in sweeps])
        ahead_lifts = np.concatenate([levels for _, levels in sweeps])
        free = collision_free(ahead, robot.footprint, fixture, keep_out)
        if free.any():
            answers.nominal(ahead[free], ahead_lifts[free])
        for slot in range(len(poses)):
            for stage in ('lift', 'pose'):
                check_cancelled(cancelled, 'fine-tuning')
                candidates, candidate_lifts = _neighbours(poses[slot], lifts[slot], stage,
                                                          robot, options)
                free = collision_free(candidates, robot.footprint, fixture, keep_out)
                candidates, candidate_lifts = candidates[free], candidate_lifts[free]
                if not len(candidates):
                    continue
                move = _best_move(answers, problem, poses, rows, slot, candidates,
                                  candidate_lifts, robust)
                if move is not None:
                    best, result, searched = move
                    poses[slot], lifts[slot] = candidates[best], candidate_lifts[best]
                    for name in names:
                        rows[name][slot] = result[name][best]
                    rows['searched'][slot] = searched[best]
                    moves += 1
                    moved = True
        if not moved:
            break
    return RefinedSet(poses=poses, lifts_m=lifts, reachable=rows['reachable'],
                      manipulability=rows['manipulability'], config_index=rows['config_index'],
                      first_joint_rad=rows['first_joint_rad'], moves=moves,
                      robust_reachable=None if robust is None else rows['searched'])


def refine_chosen(arm_reach, discs, poses: np.ndarray, lifts_m: np.ndarray,
                  fixture, keep_out, problem: PlacementProblem, options: RefinementOptions,
                  robust: RobustOptions, robust_objective: bool, occupancy=None,
                  fine_tune: bool = True, cancelled=None) -> RefinedSet:
    """
    Fine-tune the chosen placements on the searched matrix; add what the plan reports.

    The search and fine-tuning score the robust rows when ``robust_objective`` is set and
    the nominal ones otherwise; either way the result carries both, and with
    ``occupancy`` the share of the surface the environment check takes from the
    placements (the map's answer without the check, less with it).

    :param robust: the placement error of the robust rows.
    :param cancelled: returns True to stop (checked between blocks of work).
    """
    refined = refine(arm_reach, discs, poses, lifts_m, fixture, keep_out, problem, options,
                     occupancy=occupancy, fine_tune=fine_tune,
                     robust=robust if robust_objective else None, cancelled=cancelled)
    if refined.robust_reachable is None:
        refined.robust_reachable = robust_reachable(
            arm_reach, discs, refined.poses, refined.lifts_m, refined.reachable, robust,
            occupancy, cancelled)
    if occupancy is not None:
        unchecked = arm_reach.query(refined.poses, discs.centres, discs.normals,
                                    lift_heights_m=refined.lifts_m)
        lost = discs.areas[unchecked.reachable.any(axis=0)].sum() - \
            discs.areas[refined.reachable.any(axis=0)].sum()
        refined.environment_lost_coverage = float(lost / discs.areas.sum())
    return refined

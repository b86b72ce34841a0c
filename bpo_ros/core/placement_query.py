"""
The map's answers for candidate placements: at the search's lift, and robustly.

Robust reachability (beyond the paper): a disc counts as reached from a placement only if
the map reaches it from the placement's pose and from a handful of poses off it by the
expected localisation error (:class:`RobustOptions`, :func:`robust_reachable`).
"""

from dataclasses import dataclass, replace
import math

from bpo_ros.core.arm_reach import for_each_on_threads
from bpo_ros.core.errors import check_cancelled, check_number
from bpo_ros.core.floor_polygons import transform_polygon
import numpy as np


@dataclass(frozen=True)
class RobustOptions:
    """The base placement error a robustly reached disc must stay reachable under."""

    #: Position error [m] and yaw error [deg] of the perturbed poses; 0 and 0: nominal.
    #: 1.5 sigma of the simulated localisation (2 cm, 2 deg; the paper's real robot lost
    #: 7-13 % path coverage to such errors): with 12 poses, robust plans kept a median
    #: 99.5-99.6 % (washbasin), 100 % (table) and 99.7-99.8 % (L-counter) of their
    #: coverage under sigma 2 cm / 2 deg, two seeds (bench/robustness.py); 4 poses at
    #: 2 cm / 2 deg kept 98.6, 99.1 and 97.0 %, 8 poses at 3 cm / 3 deg 99.5, 99.7 and
    #: 98.8-99.0 %.
    position_error_m: float = 0.03
    yaw_error_deg: float = 3.0
    #: Perturbed poses: on the circle of ``position_error_m`` about the pose, every
    #: 360 / n degrees from the base's x axis, turned by +yaw_error_deg and -yaw_error_deg
    #: in turn (a yaw error moves the arm mount and the arm against the fixture).
    perturbed_poses: int = 12

    def __post_init__(self):
        check_number('position_error_m', self.position_error_m, 0.0, 0.5,
                     prefix='planning.robust.')
        check_number('yaw_error_deg', self.yaw_error_deg, 0.0, 30.0, prefix='planning.robust.')
        check_number('perturbed_poses', self.perturbed_poses, 1, 16, whole=True,
                     prefix='planning.robust.')

    def offsets(self) -> np.ndarray:
        """(k, 3) base-frame offsets of the perturbed poses: dx [m], dy [m], dyaw [rad]."""
        count = self.perturbed_poses
        direction = 2.0 * math.pi * np.arange(count) / count
        turn = np.where(np.arange(count) % 2 == 0, 1.0, -1.0) * math.radians(self.yaw_error_deg)
        return np.column_stack([self.position_error_m * np.cos(direction),
                                self.position_error_m * np.sin(direction), turn])


#: Placements per map query of :func:`robust_reachable`. Only the pairs still standing
#: are checked (the query's ``asked``), so a block's size sets the per-query overhead
#: against the dense (pose, disc) key arrays of its discs' union, cheap beside the checks.
_ROBUST_BLOCK = 128
#: Most (pose, disc) pairs of one query of :func:`robust_reachable` (its arrays' memory).
_ROBUST_PAIRS = 1_000_000
#: Pairs of a block standing above which :func:`robust_reachable` asks the perturbed
#: poses one by one.
_ONE_BY_ONE_ABOVE = 20_000


def perturbed_poses(poses: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Poses (N, 3) moved by base-frame offsets (k, 3): (N, k, 3) in the world."""
    positions = transform_polygon(offsets[:, :2], poses)
    return np.concatenate([positions, (poses[:, None, 2] + offsets[:, 2])[..., None]], axis=-1)


def robust_reachable(arm_reach, discs, poses: np.ndarray, lifts_m,
                     nominal: np.ndarray, options: RobustOptions, occupancy=None,
                     cancelled=None) -> np.ndarray:
    """
    (N, M) bool: the discs each placement reaches from its pose and every perturbed pose.

    :param lifts_m: lift height per placement (N,) or one for all [m].
    :param nominal: (N, M) the map's answer at the poses themselves (same lifts and
        ``occupancy``): only its reached pairs are asked at the perturbed poses, one
        perturbed pose after the other, and each only for the pairs the ones before kept
        (the map answers each pair on its own, so the order changes nothing).
    :param options: the error and the perturbed poses (:meth:`RobustOptions.offsets`).
    :param occupancy: the fixture's voxels (the environment check), or None.
    :param cancelled: returns True to stop (:func:`~bpo_ros.core.errors.check_cancelled`,
        between queries).
    """
    robust = np.array(nominal, dtype=bool)
    offsets = options.offsets()
    if not options.position_error_m and not options.yaw_error_deg:
        return robust
    poses = np.asarray(poses, dtype=float)
    lifts = np.broadcast_to(np.asarray(lifts_m, dtype=float), (len(poses),))
    rows = np.flatnonzero(robust.any(axis=1))
    if not len(rows):
        return robust
    # Blocks of like disc sets (one yaw, the reached discs' mean centre close: 10 cm
    # bins) keep the union of a block's discs, the dense part of each query, small.
    counts = robust[rows].sum(axis=1)[:, None]
    centre = (robust[rows] @ discs.centres[:, :2]) / counts
    rows = rows[np.lexsort((centre[:, 1], np.round(centre[:, 0], 1),
                            np.round(poses[rows, 2], 3)))]
    size = int(max(1, min(_ROBUST_BLOCK, _ROBUST_PAIRS // (len(offsets) * robust.shape[1]))))
    blocks = [rows[start:start + size] for start in range(0, len(rows), size)]
    # On several threads, each takes whole blocks and asks its queries on one (the query's
    # own split leaves the numpy work between its loops on one thread).
    threads = min(arm_reach.threads, len(blocks))

    def check(block):
        # Many pairs: one perturbed pose at a time, each asked only what the ones before
        # kept; few: all at once (a query's fixed cost outweighs the pairs saved).
        one_by_one = robust[block].sum() > _ONE_BY_ONE_ABOVE
        for group in np.split(np.arange(len(offsets)), len(offsets) if one_by_one else 1):
            check_cancelled(cancelled, 'the robust reachability check')
            columns = np.flatnonzero(robust[block].any(axis=0))
            if not len(columns):
                break
            standing = robust[np.ix_(block, columns)]
            reached = arm_reach.reaches(
                perturbed_poses(poses[block], offsets[group]).reshape(-1, 3),
                discs.centres[columns], discs.normals[columns],
                lift_heights_m=np.repeat(lifts[block], len(group)), occupancy=occupancy,
                asked=np.repeat(standing, len(group), axis=0),
                threads=1 if threads > 1 else None)
            kept = reached.reshape(len(block), len(group), -1).all(axis=1)
            robust[np.ix_(block, columns)] = standing & kept
    for_each_on_threads(blocks, check, threads)
    return robust


#: The (placements x discs) arrays of a map answer (QueryResult), stacked or sliced by row.
ANSWER_ARRAYS = ('reachable', 'manipulability', 'config_index', 'first_joint_rad',
                 'approach_angle_deg')


#: Candidates of the sample :func:`search_lift` asks at every level.
SEARCH_LIFT_SAMPLE = 150
#: Lift levels over the lift's travel :func:`search_lift` chooses among.
SEARCH_LIFT_LEVELS = 6


def search_lift(arm_reach, discs, candidates: np.ndarray, occupancy=None,
                robust: RobustOptions | None = None, placement_counts=(2, 3, 4),
                cancelled=None) -> float:
    """
    Return the lift level the search runs at: the one whose sample covers most, greedily.

    A sample of the candidates (a fixed stride, :data:`SEARCH_LIFT_SAMPLE`) is asked at
    every level (:data:`SEARCH_LIFT_LEVELS` over the lift's travel). Each level scores
    the area its sample's rows cover by greedy maximum coverage (1-swap improved),
    summed over ``placement_counts``: robust rows under ``robust``, as the search counts
    them, else the map's. Ties go to the level reaching more pairs, then to the lower.

    Why coverage and not reached pairs (the choice before): the level reaching most pairs
    was 0.4 m on the three bundled scenes, where 0.5 m raises the exact optimum of the
    searched (robust) matrix by 2-6 pp (``bench/lift_levels.py``); pairs count discs
    many placements reach, not the surface few of them cover. Searching (pose, lift)
    candidates of every level together beat the best single level by at most 0.04 pp
    there, for 5-6 times the screening, so the search stays at one level.

    :param cancelled: returns True to stop (between the robust check's queries).
    """
    low, high = arm_reach.robot.lift_limits_m
    if high <= low or not len(candidates):
        return low
    sample = candidates[np.linspace(0, len(candidates) - 1,
                                    min(SEARCH_LIFT_SAMPLE, len(candidates))).astype(int)]
    levels = np.linspace(low, high, SEARCH_LIFT_LEVELS)
    # One query of the sample at every level (the pairs' answers are their own).
    poses, lifts = np.tile(sample, (len(levels), 1)), np.repeat(levels, len(sample))
    reachable = arm_reach.query(poses, discs.centres, discs.normals, lift_heights_m=lifts,
                                occupancy=occupancy).reachable
    if robust is not None:
        reachable = robust_reachable(arm_reach, discs, poses, lifts, reachable, robust,
                                     occupancy, cancelled)
    # Imported here: the optimiser's module loads DEAP and open3d, which the execution
    # node (it imports this module for the robust check) does not need.
    from bpo_ros.core.optimization import greedy_covered_area
    scores = []
    for rows in reachable.reshape(len(levels), len(sample), -1):
        covered = sum(greedy_covered_area(rows, discs.areas, m) for m in placement_counts)
        scores.append((round(covered / float(discs.areas.sum()), 9), int(rows.sum())))
    return float(levels[max(range(len(levels)), key=lambda k: scores[k])])


def select_rows(result, rows: np.ndarray):
    """Return the map answer ``result`` for some of its placements (rows)."""
    return replace(result, **{name: getattr(result, name)[rows] for name in ANSWER_ARRAYS})

"""
The three objectives of the paper's section III-C for sets of base placements.

- f1, coverage: the share of the surface (disc area) reachable from the set, each disc
  counted once.
- f2, time: for each placement, its tour through the discs it cleans over the arm's
  Cartesian speed, plus driving between the placements, in the best visiting order, at
  the base speed (the paper's constant (m - 1) t is the special case of equal distances).
- f3, manipulability: the sum over covered discs of the manipulability they are cleaned
  with.

Partition (the paper's future work): each covered disc is cleaned from exactly one
placement: the nearest one (arm mount to disc centre, on the floor) of those that reach
it. Nearest-first gives each placement a contiguous patch, so its tour is one sweep:
assigning each disc to the placement with the best manipulability instead scatters the
patches where two placements overlap (on the bundled washbasin its tours were 15 % longer,
13.0 m against 11.3 m) for a few percent more of f3.

Inside the optimiser a tour is estimated as (n - 1) * disc pitch (within a few percent of
the optimal open path over grid-like disc centres); the final front gets real tours.
"""

from dataclasses import dataclass
from functools import cached_property
from itertools import permutations

from bpo_ros.core.floor_polygons import transform_polygon
from bpo_ros.core.tour import distances, open_tour
import numba
import numpy as np


@dataclass(frozen=True)
class PlacementProblem:
    """What the optimiser needs: favoured placements x discs, and the robot's speeds."""

    #: (F, 3) favoured placements: x [m], y [m], yaw [rad].
    poses: np.ndarray
    #: (F, M) the map's answer: reachable, and with which manipulability.
    reachable: np.ndarray
    manipulability: np.ndarray
    #: (M, 3) disc centres [m], (M,) disc areas [m^2].
    centres: np.ndarray
    areas: np.ndarray
    #: Spacing of neighbouring disc centres [m].
    pitch_m: float
    arm_speed_mps: float
    base_speed_mps: float
    #: Arm mount position in base_link, on the floor (x, y) [m]: the partition's centre.
    mount_offset_m: tuple = (0.0, 0.0)

    @cached_property
    def mount_gaps(self) -> np.ndarray:
        """(F, M) floor distance from each placement's arm mount to each disc [m]."""
        mounts = self.mount_positions(np.arange(len(self.poses)))
        return distances(mounts, self.centres[:, :2])

    def mount_positions(self, rows: np.ndarray) -> np.ndarray:
        """Floor positions (..., 2) of the arm mount at favoured placements ``rows``."""
        pose = self.poses[rows]
        mount = np.array([self.mount_offset_m], dtype=float)
        return transform_polygon(mount, pose.reshape(-1, 3))[:, 0].reshape(pose.shape[:-1] + (2,))

    @property
    def total_area(self) -> float:
        return float(self.areas.sum())


@dataclass(frozen=True)
class Evaluation:
    """Objectives of P sets of placements (genes: favoured indices, -1 = none)."""

    coverage: np.ndarray        # (P,) [0..1]
    time_s: np.ndarray          # (P,) [s]
    manipulability: np.ndarray  # (P,)
    #: (P, M) which gene cleans each disc (-1: not covered).
    owner: np.ndarray
    #: (P,) driving time in the best visiting order [s], and that order (P, m) of genes.
    driving_s: np.ndarray
    visiting_order: np.ndarray


def _driving(problem: PlacementProblem, genes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shortest open drive through each set's active placements, by enumeration (m <= 6)."""
    m = genes.shape[1]
    active = genes >= 0
    positions = problem.poses[np.where(active, genes, 0), :2]                 # (P, m, 2)
    gap = distances(positions, positions)
    orders = np.array(list(permutations(range(m)))) if m > 1 else np.zeros((1, 1), int)
    # Every order of every set at once (P, O): a loop over the orders cost the optimiser
    # more than the rest of its evaluation.
    on = active[:, orders]                                                   # (P, O, m)
    # Inactive genes must trail the active ones, so each set is counted once.
    valid = np.all(on[:, :, :-1] | ~on[:, :, 1:], axis=2)
    legs = gap[:, orders[:, :-1], orders[:, 1:]] * (on[:, :, :-1] & on[:, :, 1:])
    length = np.where(valid, legs.sum(axis=2), np.inf)
    # The first order within a picometre of the shortest: an order and its reverse drive
    # the same, summed in another order (the last bits may differ).
    best = length.min(axis=1)
    first = np.argmax(length <= best[:, None] + 1e-12, axis=1)
    best_order = orders[first]
    return best / problem.base_speed_mps, np.take_along_axis(genes, best_order, axis=1)


@numba.njit(nogil=True, cache=True)
def _partition(genes: np.ndarray, reachable: np.ndarray, mount_gaps: np.ndarray,
               manipulability: np.ndarray) -> tuple:
    """
    Return each set's owner of each disc (P, M; -1: none), its manipulability, the counts.

    The owner is the gene of the nearest placement that reaches the disc, the first of
    equals. Compiled: in numpy, gathering the (P, m, M) rows of the sets' placements was
    most of an NSGA-II generation's evaluation.
    """
    sets, slots = genes.shape
    discs = reachable.shape[1]
    owner = np.full((sets, discs), -1, dtype=np.int64)
    chosen = np.zeros((sets, discs), dtype=manipulability.dtype)
    counts = np.zeros((sets, slots), dtype=np.int64)
    for p in range(sets):
        for d in range(discs):
            best, best_gap = -1, np.inf
            for k in range(slots):
                gene = genes[p, k]
                if gene < 0 or not reachable[gene, d]:
                    continue
                if best < 0 or mount_gaps[gene, d] < best_gap:
                    best, best_gap = k, mount_gaps[gene, d]
            if best >= 0:
                owner[p, d] = best
                chosen[p, d] = manipulability[genes[p, best], d]
                counts[p, best] += 1
    return owner, chosen, counts


def evaluate(problem: PlacementProblem, genes: np.ndarray) -> Evaluation:
    """Objectives with the in-loop tour estimate, for a batch of gene vectors (P, m)."""
    genes = np.atleast_2d(np.asarray(genes, dtype=np.int64))
    owner, chosen, counts = _partition(genes, problem.reachable, problem.mount_gaps,
                                       problem.manipulability)
    coverage = ((owner >= 0) * problem.areas).sum(axis=1) / problem.total_area
    manipulability = chosen.sum(axis=1)
    tours = np.maximum(counts - 1, 0) * problem.pitch_m
    driving, order = _driving(problem, genes)
    time_s = tours.sum(axis=1) / problem.arm_speed_mps + driving
    return Evaluation(coverage=coverage, time_s=time_s, manipulability=manipulability,
                      owner=owner, driving_s=driving, visiting_order=order)


@dataclass(frozen=True)
class PlacementTour:
    """One placement of a plan: its discs in cleaning order and the tour's length."""

    favoured_index: int
    disc_indices: np.ndarray
    tour_length_m: float
    cleaning_time_s: float
    manipulability: float


class TourCache:
    """
    Real tours per (placement, disc set): front members share most of them.

    :param polish: also run Or-opt (slower, a little shorter): for the chosen plan.
    """

    def __init__(self, problem: PlacementProblem, polish: bool = False):
        self.problem = problem
        self.polish = polish
        self._tours: dict[tuple[int, bytes], tuple[float, np.ndarray]] = {}

    def tour(self, favoured_index: int, discs: np.ndarray) -> tuple[float, np.ndarray]:
        key = (int(favoured_index), np.sort(discs).astype(np.int32).tobytes())
        if key not in self._tours:
            length, order = open_tour(self.problem.centres[discs], polish=self.polish)
            self._tours[key] = (length, np.asarray(discs)[order])
        return self._tours[key]

    def placement_tours(self, genes: np.ndarray, owner: np.ndarray) -> list[PlacementTour]:
        """Tours of one set (genes (m,), owner (M,)), in visiting order of the genes given."""
        result = []
        for slot, gene in enumerate(genes):
            if gene < 0:
                continue
            discs = np.flatnonzero(owner == slot)
            length, ordered = self.tour(gene, discs)
            result.append(PlacementTour(
                favoured_index=int(gene), disc_indices=ordered, tour_length_m=length,
                cleaning_time_s=length / self.problem.arm_speed_mps,
                manipulability=float(self.problem.manipulability[gene, discs].sum())))
        return result

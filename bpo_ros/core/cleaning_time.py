"""
The cleaning-time model of a coverage path: rest-to-rest moves of the tool.

The planner's time objective for a chosen plan and the execution's expectation come from
this one model (and the arm trajectories are timed within the same tool speed and
acceleration, :mod:`~bpo_ros.core.trajectory`): each strip is a move from rest to rest
with a trapezoidal speed profile, each transfer between strips a retract, a move and a
descent.
"""

from bpo_ros.core.coverage_path_types import CoveragePath, CoveragePathOptions
from bpo_ros.core.errors import check_number
import numpy as np


def motion_time_s(length_m, speed_mps: float, acceleration_mps2: float) -> np.ndarray:
    """
    Time to move ``length_m`` from rest to rest at most at a speed and an acceleration [s].

    Trapezoidal speed profile, triangular when the move is too short to reach the speed.
    """
    length = np.maximum(np.asarray(length_m, dtype=float), 0.0)
    ramp_m = speed_mps ** 2 / acceleration_mps2
    return np.where(length >= ramp_m, length / speed_mps + speed_mps / acceleration_mps2,
                    2.0 * np.sqrt(length / acceleration_mps2))


def cleaning_time_s(path: CoveragePath, speed_mps: float,
                    options: CoveragePathOptions = CoveragePathOptions()) -> float:
    """
    Time to sweep ``path`` at the tool speed ``speed_mps`` [s].

    Each strip is swept from rest to rest at ``speed_mps`` with ``options.acceleration_mps2``
    (trapezoid, or triangle when short); each transfer between strips is a retract by
    ``transfer_clearance_m`` along the normal, a straight move between the lifted points
    and a descent, each from rest to rest with the same profile.
    """
    check_number('speed_mps', speed_mps, 1e-6, 100.0)
    if not len(path):
        return 0.0
    acceleration = options.acceleration_mps2
    strips = motion_time_s(path.strip_lengths_m, speed_mps, acceleration).sum()
    starts = np.flatnonzero(path.strip_starts)
    ends = np.append(starts[1:], len(path)) - 1
    clearance = options.transfer_clearance_m
    lifted = path.positions + clearance * path.normals
    moves = np.linalg.norm(lifted[starts[1:]] - lifted[ends[:-1]], axis=1)
    transfers = motion_time_s(moves, speed_mps, acceleration).sum() + \
        2.0 * len(moves) * float(motion_time_s(clearance, speed_mps, acceleration))
    return float(strips + transfers)

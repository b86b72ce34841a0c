"""
The arm trajectory without messages: its options, the sampled joint trajectory, its pieces.

:class:`TrajectoryOptions` holds the IK acceptance and the timing limits of coverage
trajectories; :class:`ArmTrajectory` is what a joint trajectory controller is sent (times,
positions, velocities, accelerations) with the coverage bookkeeping the execution follows
progress by (contact length, waypoint instants, the cleaning interval);
:func:`split_at_rest` cuts a long one into pieces that start and end at rest.
"""

from dataclasses import dataclass
import math

from bpo_ros.core.errors import check_number
import numpy as np


@dataclass(frozen=True)
class TrajectoryOptions:
    """IK and timing of coverage trajectories."""

    #: Tool speed along contact strips and transfers [m/s] (the robot's
    #: arm_cartesian_speed_mps).
    cartesian_speed_mps: float = 0.1
    #: Acceleration limit of every arm joint [rad/s^2] (URDFs carry none).
    max_joint_acceleration_radps2: float = 2.0
    #: Share of the URDF velocity limits used [-].
    velocity_scale: float = 1.0
    #: Larger change of any joint between neighbouring waypoints counts as a jump [rad].
    max_joint_step_rad: float = 0.35
    #: Spacing of the output samples [s].
    sample_period_s: float = 0.05
    #: IK acceptance: largest tool position error [m].
    position_tolerance_m: float = 0.005
    #: IK acceptance: largest angle between the tool's approach and -normal [deg].
    approach_cone_deg: float = 20.0

    def __post_init__(self):
        check_number('cartesian_speed_mps', self.cartesian_speed_mps, 1e-3, 5.0)
        check_number('max_joint_acceleration_radps2', self.max_joint_acceleration_radps2,
                     1e-3, 100.0)
        check_number('velocity_scale', self.velocity_scale, 1e-3, 1.0)
        check_number('max_joint_step_rad', self.max_joint_step_rad, 1e-3, math.pi)
        check_number('sample_period_s', self.sample_period_s, 1e-3, 1.0)
        check_number('position_tolerance_m', self.position_tolerance_m, 1e-4, 0.1)
        check_number('approach_cone_deg', self.approach_cone_deg, 0.1, 90.0)


@dataclass(frozen=True)
class ArmTrajectory:
    """A sampled joint trajectory, at rest at both ends, with its coverage bookkeeping."""

    joint_names: tuple[str, ...]
    #: (T,) sample times from the start [s]: 0 first, strictly increasing.
    times_s: np.ndarray
    #: (T, n) joint positions [rad or m], velocities, accelerations.
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    #: (T,) contact (cleaning) path length swept when sample t is reached [m].
    contact_length_m: np.ndarray
    #: (K,) indices into the coverage path of the waypoints the trajectory passes through.
    waypoint_indices: np.ndarray
    #: (K,) when each of them is reached [s].
    waypoint_times_s: np.ndarray
    #: When the tool reaches the first and leaves the last contact waypoint [s].
    cleaning_start_s: float
    cleaning_end_s: float

    @property
    def duration_s(self) -> float:
        """Time from the first sample to the last [s]."""
        return float(self.times_s[-1] - self.times_s[0])

    def position_at(self, t_s) -> np.ndarray:
        """
        Return the positions at time(s) ``t_s`` [s], linearly interpolated.

        Before the start and after the end the first and last positions hold.

        :returns: (n,) for a scalar time, (N, n) for N times.
        """
        times = np.asarray(t_s, dtype=float)
        flat = np.atleast_1d(times)
        positions = np.column_stack([np.interp(flat, self.times_s, column)
                                     for column in self.positions.T])
        return positions[0] if times.ndim == 0 else positions


def split_at_rest(trajectory: ArmTrajectory, longest_s: float) -> list[ArmTrajectory]:
    """
    Cut a trajectory where it is at rest into pieces of at most ``longest_s`` where possible.

    A controller is better sent a long sweep piece by piece: a message of thousands of
    points takes long to serialise (the controller would start it late), and each piece
    starts and ends at rest, so sending the next one when the last has finished changes
    nothing but a pause. Each piece's times start at 0; waypoint times and the cleaning
    interval are its own; ``contact_length_m`` stays cumulative over the whole trajectory.
    A stretch longer than ``longest_s`` without rest stays whole.
    """
    times = trajectory.times_s
    at_rest = np.flatnonzero(np.all(trajectory.velocities == 0.0, axis=1))
    if times[-1] <= longest_s or len(at_rest) < 2 or at_rest[-1] != len(times) - 1:
        return [trajectory]
    cuts, previous = [0], 0
    for index in at_rest[1:]:
        if times[index] - times[cuts[-1]] > longest_s:
            cuts.append(previous if previous > cuts[-1] else index)
        previous = index
    if cuts[-1] != len(times) - 1:
        cuts.append(len(times) - 1)
    pieces = []
    for first, last in zip(cuts[:-1], cuts[1:]):
        offset = times[first]
        window = slice(first, last + 1)
        inside = (trajectory.waypoint_times_s >= offset - 1e-9) & \
            (trajectory.waypoint_times_s <= times[last] + 1e-9)
        # A waypoint on a cut belongs to the piece that reaches it.
        if pieces:
            inside &= trajectory.waypoint_times_s > offset + 1e-9
        start_s = min(max(trajectory.cleaning_start_s - offset, 0.0), times[last] - offset)
        end_s = min(max(trajectory.cleaning_end_s - offset, 0.0), times[last] - offset)
        pieces.append(ArmTrajectory(
            joint_names=trajectory.joint_names, times_s=times[window] - offset,
            positions=trajectory.positions[window], velocities=trajectory.velocities[window],
            accelerations=trajectory.accelerations[window],
            contact_length_m=trajectory.contact_length_m[window],
            waypoint_indices=trajectory.waypoint_indices[inside],
            waypoint_times_s=trajectory.waypoint_times_s[inside] - offset,
            cleaning_start_s=start_s, cleaning_end_s=end_s))
    return pieces

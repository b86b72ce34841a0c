"""
The robot as the execution sees it: small interfaces, one per part it commands or reads.

- :class:`Clock` — the time the robot runs on (sim time in simulation);
- :class:`BaseDriver` — velocity commands out, odometry in (diff_drive_controller);
- :class:`Localiser` — ask for a fix, read the latest (AMCL);
- :class:`JointController` — stream a joint trajectory (joint_trajectory_controller);
- :class:`JointStateSource` — measured joint positions by name (joint_states).

``bpo_ros.nodes.execution`` adapts them to ROS topics; the unit tests implement them with
in-process fakes, so the sequence (:mod:`bpo_ros.core.execution`) runs without a robot.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass

from bpo_ros.core.errors import ExecutionFault
import numpy as np


class ClockStalled(ExecutionFault):
    """The robot's clock stopped advancing (e.g. the simulator died)."""


class Clock(ABC):
    """The time the robot runs on [s]."""

    @abstractmethod
    def now(self) -> float:
        """Return the current time [s]."""

    @abstractmethod
    def sleep_until(self, time_s: float) -> None:
        """
        Return once ``now() >= time_s``.

        :raises ClockStalled: the clock stopped advancing.
        """


@dataclass(frozen=True)
class PoseSample:
    """A base pose (x [m], y [m], yaw [rad]) measured at ``stamp_s``."""

    stamp_s: float
    pose: np.ndarray


@dataclass(frozen=True)
class PoseFix(PoseSample):
    """A localisation fix in the planning frame, with its standard deviations."""

    std_xy_m: float = 0.0
    std_yaw_rad: float = 0.0


class BaseDriver(ABC):
    """A differential base: velocity commands, odometry in the ``odom`` frame."""

    @abstractmethod
    def command(self, linear_mps: float, angular_radps: float) -> None:
        """Command a twist (stamped now by the adapter)."""

    @abstractmethod
    def odometry(self) -> PoseSample | None:
        """Return the latest odometry pose, or None before any."""


class Localiser(ABC):
    """A localiser such as AMCL: on request, a fresh fix of the base in the planning frame."""

    @abstractmethod
    def request_update(self) -> None:
        """Ask for a fix at the current pose (AMCL's request_nomotion_update)."""

    @abstractmethod
    def latest(self) -> PoseFix | None:
        """Return the latest fix, or None before any."""


class JointController(ABC):
    """A joint trajectory controller for some of the robot's joints."""

    joint_names: tuple[str, ...]

    @abstractmethod
    def send(self, trajectory) -> None:
        """Start ``trajectory`` (an ArmTrajectory) now, replacing any running one."""


@dataclass(frozen=True)
class JointStateSample:
    """Measured joint positions by name at ``stamp_s``."""

    stamp_s: float
    positions: dict


class JointStateSource(ABC):
    """The robot's joint states (any order, by name)."""

    @abstractmethod
    def latest(self) -> JointStateSample | None:
        """Return the latest joint states, or None before any."""


@dataclass
class RobotInterfaces:
    """What the execution talks to; ``localiser`` None = no relocalisation."""

    clock: Clock
    base: BaseDriver
    arm: JointController
    lift: JointController | None
    joint_states: JointStateSource
    localiser: Localiser | None

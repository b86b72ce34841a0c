"""
The robot-facing stages of an execution: relocalise, drive, stow, lift, follow, hold.

:class:`PlacementStages` runs each stage over the small interfaces of
:mod:`bpo_ros.core.robot_interfaces` and raises the typed fault that ends it
(:mod:`bpo_ros.core.errors`); :mod:`bpo_ros.core.execution` strings the stages into the
sequence of a plan. Every wait goes through :meth:`PlacementStages.tick`, which checks for
a cancel once per control period, so a cancel is answered within one period of the
robot's clock (and at once after a stage that does not wait, such as replanning).
"""

from dataclasses import dataclass
import math

from bpo_ros.core.base_control import DriveOptions, PoseController
from bpo_ros.core.errors import ArmFailed, ConfigurationError, ControllerTimeout, DriveFailed
from bpo_ros.core.errors import ExecutionCancelled, JointStatesTimeout, OdometryTimeout
from bpo_ros.core.errors import RelocalizationFailed, UnknownJointsError
from bpo_ros.core.floor_pose import compose_floor_poses, invert_floor_pose
from bpo_ros.core.robot_interfaces import ClockStalled, JointController, RobotInterfaces
from bpo_ros.core.trajectory import ArmTrajectory, joint_move, TrajectoryOptions
import numpy as np

STAGE_DRIVING = 'driving'
STAGE_RELOCALIZING = 'relocalizing'
STAGE_REPLANNING = 'replanning'
STAGE_LIFTING = 'lifting'
STAGE_CLEANING = 'cleaning'
STAGE_CORRECTING = 'correcting'


@dataclass(frozen=True)
class ExecutionOptions:
    """How the execution drives, waits and checks; times in the robot's clock [s]."""

    drive: DriveOptions = DriveOptions()
    trajectory: TrajectoryOptions = TrajectoryOptions()
    #: Period of base commands and of progress checks (>= 20 Hz for diff_drive_controller).
    control_period_s: float = 0.05
    #: Longest silence of odometry while driving, of joint states while moving.
    odometry_timeout_s: float = 0.5
    joint_states_timeout_s: float = 0.5
    #: Longest drive to one placement.
    drive_timeout_s: float = 60.0
    #: Longest wait for a fix newer than the request, and the largest accepted spread.
    localization_timeout_s: float = 5.0
    localization_max_std_m: float = 0.05
    localization_max_std_yaw_rad: float = 0.1
    #: A fix farther than this from where odometry since the last fix puts the base is a
    #: localisation jump (a wrong fix would drive the base into the fixture).
    localization_max_jump_m: float = 0.25
    #: Fixes averaged at each relocalisation (the base stands still meanwhile).
    localization_fixes: int = 3
    #: A reached pose farther than this from the placement is driven to once more.
    redrive_distance_m: float = 0.05
    redrive_yaw_rad: float = 0.087
    #: Largest joint error while following (0 = unchecked) and at the end of a trajectory.
    arm_path_tolerance_rad: float = 0.3
    arm_goal_tolerance_rad: float = 0.02
    lift_path_tolerance_m: float = 0.0
    lift_goal_tolerance_m: float = 0.005
    #: A trajectory must end within its duration + this + 10 % of its duration.
    goal_time_margin_s: float = 2.0
    #: Longest piece of a sweep sent as one trajectory (cut where the arm is at rest).
    longest_trajectory_s: float = 30.0
    #: Longest delay between sending a trajectory and the controller starting it.
    start_latency_s: float = 1.0
    lift_speed_mps: float = 0.1
    lift_acceleration_mps2: float = 0.2
    #: Arm joints while the base drives [rad] (empty = leave the arm where it is).
    stow_arm_positions: tuple = ()
    #: Local base search for discs no later placement reaches: step, rounds.
    correction_step_m: float = 0.03
    correction_step_yaw_rad: float = 0.05
    correction_rounds: int = 2

    def __post_init__(self):
        for name in ('control_period_s', 'odometry_timeout_s', 'joint_states_timeout_s',
                     'drive_timeout_s', 'localization_timeout_s', 'localization_max_std_m',
                     'localization_max_std_yaw_rad', 'localization_max_jump_m',
                     'goal_time_margin_s', 'start_latency_s', 'longest_trajectory_s',
                     'lift_speed_mps', 'lift_acceleration_mps2'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigurationError(f'execution option {name} = {value!r}; expected a '
                                         'number > 0')


class PlacementStages:
    """
    The stages at one placement, over the robot's interfaces.

    :param feedback: ``feedback(placement_index, stage, stage_progress, path_coverage,
        base_pose)``, called as stages start and while driving and cleaning.
    :param cancelled: returns True to stop.
    :param path_coverage: returns the path coverage so far, for the feedback.
    """

    def __init__(self, robot, interfaces: RobotInterfaces, options: ExecutionOptions,
                 feedback=None, cancelled=None, path_coverage=None):
        self.robot = robot
        self.io = interfaces
        self.options = options
        self._feedback = feedback
        self._cancelled = cancelled or (lambda: False)
        self._path_coverage = path_coverage or (lambda: 0.0)
        self._odom_T_world = None      # from the last fix: planning frame -> odom frame
        self.estimate = None
        #: The placement worked on (visiting order) and the current stage.
        self.index = 0
        self.stage = ''

    # -- waiting and reading ----------------------------------------------------------------

    def notify(self, stage: str, progress: float = 0.0):
        """Enter (or report progress in) ``stage``."""
        self.stage = stage
        if self._feedback is not None:
            self._feedback(self.index, stage, float(progress), self._path_coverage(),
                           None if self.estimate is None else self.estimate.copy())

    def cancel_requested(self) -> bool:
        """Tell whether a cancel was asked for (for computations that stop themselves)."""
        return bool(self._cancelled())

    def check_cancel(self):
        """Raise ExecutionCancelled if a cancel was asked for."""
        if self._cancelled():
            raise ExecutionCancelled(f'cancelled while {self.stage or "starting"}')

    def tick(self, until_s: float):
        """Wait until ``until_s`` on the robot's clock, checking for a cancel first."""
        self.check_cancel()
        try:
            self.io.clock.sleep_until(until_s)
        except ClockStalled as error:
            # Without a clock nothing fresh arrives: say which input the stage waited on.
            kind = {STAGE_DRIVING: OdometryTimeout, STAGE_CORRECTING: OdometryTimeout,
                    STAGE_RELOCALIZING: RelocalizationFailed}.get(self.stage,
                                                                  JointStatesTimeout)
            raise kind(f'{error} while {self.stage or "starting"}') from None

    def joint_positions(self, names, timeout_s: float = None) -> np.ndarray:
        """Measured positions of ``names``, waiting for fresh joint states."""
        clock = self.io.clock
        timeout_s = self.options.joint_states_timeout_s if timeout_s is None else timeout_s
        deadline = clock.now() + timeout_s
        while True:
            sample = self.io.joint_states.latest()
            if sample is not None and clock.now() - sample.stamp_s <= timeout_s:
                missing = [n for n in names if n not in sample.positions]
                if missing:
                    raise UnknownJointsError(f'joint_states has no joints {missing}; it has '
                                             f'{sorted(sample.positions)}')
                return np.array([sample.positions[n] for n in names], dtype=float)
            if clock.now() >= deadline:
                age = '' if sample is None else \
                    f' (the last is {clock.now() - sample.stamp_s:.2f} s old)'
                raise JointStatesTimeout(f'no joint_states within {timeout_s} s{age}')
            self.tick(clock.now() + self.options.control_period_s)

    def base_estimate(self) -> np.ndarray:
        """Return the base pose in the planning frame: odometry since the last fix."""
        odometry = self.io.base.odometry()
        now = self.io.clock.now()
        if odometry is None or now - odometry.stamp_s > self.options.odometry_timeout_s:
            self.io.base.command(0.0, 0.0)
            age = 'none received' if odometry is None else \
                f'the last is {now - odometry.stamp_s:.2f} s old'
            raise OdometryTimeout(f'no odometry within {self.options.odometry_timeout_s} s '
                                  f'({age})')
        self.estimate = compose_floor_poses(invert_floor_pose(self._odom_T_world),
                                            odometry.pose)
        return self.estimate

    # -- relocalisation ---------------------------------------------------------------------

    def _fresh_fix(self):
        """Ask for a fix and wait for one newer than the request and certain enough."""
        options, clock = self.options, self.io.clock
        requested = clock.now()
        self.io.localiser.request_update()
        deadline = requested + options.localization_timeout_s
        last = None
        while clock.now() < deadline:
            fix = self.io.localiser.latest()
            if fix is not None and fix.stamp_s > requested:
                last = fix
                if fix.std_xy_m <= options.localization_max_std_m and \
                        fix.std_yaw_rad <= options.localization_max_std_yaw_rad:
                    return fix
            self.tick(clock.now() + options.control_period_s)
        if last is None:
            raise RelocalizationFailed(f'no localisation fix newer than the request within '
                                       f'{options.localization_timeout_s} s')
        raise RelocalizationFailed(
            f'the newest fix has std {last.std_xy_m:.3f} m / {last.std_yaw_rad:.3f} rad; '
            f'expected <= {options.localization_max_std_m} m / '
            f'{options.localization_max_std_yaw_rad} rad')

    def relocalise(self) -> np.ndarray:
        """Get a fresh fix of the base; from then on odometry is read relative to it."""
        self.notify(STAGE_RELOCALIZING)
        options = self.options
        if self.io.localiser is None:
            if self._odom_T_world is None:
                # No localiser: odometry's origin is taken as the planning frame's.
                self._odom_T_world = np.zeros(3)
            return self.base_estimate()
        # The base stands still: the mean of a few fixes is steadier than one.
        poses = np.array([self._fresh_fix().pose for _ in range(options.localization_fixes)])
        pose = np.array([poses[:, 0].mean(), poses[:, 1].mean(),
                         math.atan2(np.sin(poses[:, 2]).mean(), np.cos(poses[:, 2]).mean())])
        spread = float(np.max(np.hypot(*(poses[:, :2] - pose[:2]).T)))
        if spread > options.localization_max_jump_m:
            raise RelocalizationFailed(
                f'the localisation jumped: fixes taken where the base stood still lie '
                f'{spread:.2f} m from their mean (at most {options.localization_max_jump_m} m)')
        odometry = self.io.base.odometry()
        if odometry is None:
            raise OdometryTimeout('no odometry to anchor the localisation fix to')
        if self._odom_T_world is not None:
            predicted = compose_floor_poses(invert_floor_pose(self._odom_T_world),
                                            odometry.pose)
            jump = float(np.hypot(*(pose[:2] - predicted[:2])))
            if jump > options.localization_max_jump_m:
                raise RelocalizationFailed(
                    f'the localisation jumped {jump:.2f} m from where odometry puts the base '
                    f'(at most {options.localization_max_jump_m} m): fix {np.round(pose, 3)}, '
                    f'odometry {np.round(predicted, 3)}')
        self._odom_T_world = compose_floor_poses(odometry.pose, invert_floor_pose(pose))
        self.estimate = pose.copy()
        return pose

    # -- the base ---------------------------------------------------------------------------

    def drive(self, goal: np.ndarray, stage: str = STAGE_DRIVING):
        """Drive to ``goal`` (x, y, yaw) on odometry corrected by the last fix."""
        self.notify(stage)
        options, clock = self.options, self.io.clock
        controller = PoseController(goal, options.drive)
        start = clock.now()
        distance = float(np.linalg.norm(goal[:2] - self.base_estimate()[:2]))
        previous = start
        while True:
            now = clock.now()
            pose = self.base_estimate()
            linear, angular = controller.update(pose, max(now - previous, 1e-3))
            previous = now
            self.io.base.command(linear, angular)
            if controller.done:
                break
            if now - start > options.drive_timeout_s:
                self.io.base.command(0.0, 0.0)
                raise DriveFailed(
                    f'placement {self.index} not reached within {options.drive_timeout_s} s '
                    f'(at {np.round(pose, 3)}, goal {np.round(goal, 3)})')
            left = float(np.linalg.norm(goal[:2] - pose[:2]))
            self.notify(stage, 0.0 if distance < 1e-6 else 1.0 - left / distance)
            self.tick(now + options.control_period_s)
        self.io.base.command(0.0, 0.0)

    # -- the arm and the lift ---------------------------------------------------------------

    def follow(self, controller: JointController, trajectory: ArmTrajectory,
               path_tolerance: float, goal_tolerance: float, stage: str,
               progress=None, total_s=None) -> float:
        """
        Send a trajectory and follow it on the joint states.

        :param progress: ``progress(followed_s)``, called each control period.
        :param total_s: (offset, duration) of this piece in a longer trajectory, for the
            stage progress fed back.
        :returns: how far along it the joints got [s of trajectory time].
        """
        options, clock = self.options, self.io.clock
        names = trajectory.joint_names
        self.joint_positions(names)
        # The time before the send: the controller starts the trajectory at or after it,
        # so the trajectory's time at a sample is at most the sample's time since then. Taken
        # after the send, a sender descheduled as the controller started (tenths of a
        # second of sim time at a real-time factor of 10) saw the arm ahead of its path.
        start = clock.now()
        controller.send(trajectory)
        duration = trajectory.duration_s
        bound = duration + options.goal_time_margin_s + 0.1 * duration
        followed = 0.0
        while True:
            now = clock.now()
            elapsed = now - start
            sample = self.io.joint_states.latest()
            if sample is None or now - sample.stamp_s > options.joint_states_timeout_s:
                self.hold()
                raise JointStatesTimeout(
                    f'no joint_states for {options.joint_states_timeout_s} s while {stage}')
            actual = np.array([sample.positions[n] for n in names])
            at, error = self._matching_instant(trajectory, actual, sample.stamp_s - start)
            if path_tolerance > 0 and error > path_tolerance:
                self.hold()
                # Which joint, where, and how old its sample: enough to tell a lagging
                # joint from a sample that does not belong to this trajectory.
                expected = trajectory.position_at(np.array([at]))[0]
                worst = int(np.argmax(np.abs(expected - actual)))
                raise ArmFailed(f'{", ".join(names)} {error:.3f} from the trajectory at '
                                f'{at:.2f} s of {duration:.2f} s while {stage} (path tolerance '
                                f'{path_tolerance}; {names[worst]} at {actual[worst]:.3f} '
                                f'against {expected[worst]:.3f}, in joint states stamped '
                                f'{sample.stamp_s - start:.3f} s after the send)')
            followed = max(followed, at)
            if progress is not None:
                progress(followed)
            offset, whole = total_s if total_s is not None else (0.0, duration)
            self.notify(stage, (offset + followed) / whole if whole > 0 else 1.0)
            final_error = float(np.max(np.abs(actual - trajectory.positions[-1])))
            if elapsed >= duration and final_error <= goal_tolerance:
                return duration
            if elapsed > bound:
                self.hold()
                raise ControllerTimeout(
                    f'{", ".join(names)} not at the end of the trajectory {bound:.1f} s after '
                    f'its start (error {final_error:.3f}, goal tolerance {goal_tolerance}) '
                    f'while {stage}')
            self.tick(now + options.control_period_s)

    def _matching_instant(self, trajectory: ArmTrajectory, actual: np.ndarray,
                          since_sent_s: float) -> tuple[float, float]:
        """
        Return (instant [s], joint error) of the trajectory that best matches ``actual``.

        The controller starts the trajectory when it arrives, some time after the send
        began (a long one takes tens of milliseconds to serialise): compare with the best
        matching instant of a bounded window before the sample's time since then
        (``since_sent_s``, an upper bound of the trajectory's time at the sample).
        """
        latest = min(max(since_sent_s, 0.0), trajectory.duration_s)
        window = np.linspace(max(latest - self.options.start_latency_s, 0.0), latest, 21)
        errors = np.max(np.abs(trajectory.position_at(window) - actual), axis=1)
        best = int(np.argmin(errors[::-1]))          # the latest among equals
        return float(window[::-1][best]), float(errors[::-1][best])

    def hold(self):
        """Zero twist; arm and lift held where they are."""
        self.io.base.command(0.0, 0.0)
        sample = self.io.joint_states.latest()
        if sample is None:
            return
        for controller in (self.io.arm, self.io.lift):
            if controller is None or not all(n in sample.positions
                                             for n in controller.joint_names):
                continue
            q = np.array([sample.positions[n] for n in controller.joint_names])
            controller.send(hold_trajectory(controller.joint_names, q))

    def move_lift(self, lift_m: float):
        """Raise or lower the lift to ``lift_m`` (nothing without a lift)."""
        if self.io.lift is None or self.robot.lift_joint is None:
            return
        self.notify(STAGE_LIFTING)
        options = self.options
        names = self.io.lift.joint_names
        current = self.joint_positions(names)
        if abs(current[0] - lift_m) <= options.lift_goal_tolerance_m:
            return
        trajectory = joint_move(names, current, np.array([lift_m]),
                                np.array([options.lift_speed_mps]),
                                np.array([options.lift_acceleration_mps2]),
                                options.trajectory.sample_period_s)
        self.follow(self.io.lift, trajectory, options.lift_path_tolerance_m,
                    options.lift_goal_tolerance_m, STAGE_LIFTING)

    def stow(self, stage: str = STAGE_DRIVING):
        """Arm to its travel configuration before the base moves (part of ``stage``)."""
        options = self.options
        target = options.stow_arm_positions
        if not len(target):
            return
        names = self.io.arm.joint_names
        current = self.joint_positions(names)
        target = np.asarray(target, float)
        if np.max(np.abs(current - target)) <= options.arm_goal_tolerance_rad:
            return
        # Half the joints' speed limits: a move at the limits leaves a controller that
        # clamps velocities no margin (a benchmark run left the path tolerance so).
        limits = 0.5 * self.robot.arm_joint_velocity_limits * options.trajectory.velocity_scale
        trajectory = joint_move(names, current, target, limits,
                                np.full(len(names),
                                        options.trajectory.max_joint_acceleration_radps2),
                                options.trajectory.sample_period_s)
        self.follow(self.io.arm, trajectory, options.arm_path_tolerance_rad,
                    options.arm_goal_tolerance_rad, stage)


def hold_trajectory(names, q: np.ndarray) -> ArmTrajectory:
    """Make a one-segment trajectory to where the joints are now: the controller holds."""
    q = np.asarray(q, float)
    return ArmTrajectory(
        joint_names=tuple(names), times_s=np.array([0.0, 0.1]), positions=np.stack([q, q]),
        velocities=np.zeros((2, len(q))), accelerations=np.zeros((2, len(q))),
        contact_length_m=np.zeros(2), waypoint_indices=np.zeros(0, np.int64),
        waypoint_times_s=np.zeros(0), cleaning_start_s=0.0, cleaning_end_s=0.0)

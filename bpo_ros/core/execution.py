"""
Executing a plan: drive to each base placement, relocalise, replan, lift, clean.

The paper's execution (section IV) as a sequence over the small interfaces of
:mod:`bpo_ros.core.robot_interfaces`, so it runs the same against ROS controllers
(``bpo_ros.nodes.execution``) and against in-process fakes (the unit tests); the plan and
the report are in :mod:`bpo_ros.core.execution_plan`.

For each placement, in visiting order: drive there with
:class:`~bpo_ros.core.base_control.PoseController` on odometry corrected by the last
localisation fix; relocalise and use the pose actually reached from then on; ask the map
which of the placement's discs are still reachable from it, build the coverage path over
them (:mod:`~bpo_ros.core.coverage_path`), solve it with IK and time it
(:mod:`~bpo_ros.core.trajectory`); raise the lift, then clean, following progress on the
joint states. Discs lost to the placement error move to a later placement that reaches
them; those no later placement reaches get a short local base search (the paper's, which
took its real robot from 87 %/93 % to 100 %) before they are given up.
"""

from dataclasses import dataclass
import math

from bpo_ros.core.base_control import DriveOptions, PoseController, wrap_angle
from bpo_ros.core.coverage_path import cleaning_time_s, plan_coverage_path
from bpo_ros.core.errors import ArmFailed, ConfigurationError, ControllerTimeout, DriveFailed
from bpo_ros.core.errors import ExecutionCancelled, ExecutionFault, InputError
from bpo_ros.core.errors import JointStatesTimeout, OdometryTimeout, RelocalizationFailed
from bpo_ros.core.errors import UnknownJointsError
from bpo_ros.core.execution_plan import ExecutablePlan, ExecutionReport, PlacementReport
from bpo_ros.core.execution_plan import PlacementTask, validate_plan
from bpo_ros.core.placements import polygons_overlap, transform_polygon, validate_keep_out
from bpo_ros.core.robot_interfaces import ClockStalled, JointController, RobotInterfaces
from bpo_ros.core.trajectory import ArmTrajectory, joint_move, plan_sweep, split_at_rest
from bpo_ros.core.trajectory import TrajectoryOptions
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


# -- the sequence ------------------------------------------------------------------------


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Floor pose a ∘ b: b (in a's frame) expressed in a's parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
                     wrap_angle(a[2] + b[2])])


def _inverse(a: np.ndarray) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2]])


class Execution:
    """
    One run of a plan on a robot; :meth:`run` does it, :attr:`report` tells what was done.

    :param reachability_map: the robot's map (for the discs reachable from a reached pose
        and the IK seeds).
    :param feedback: ``feedback(placement_index, stage, stage_progress, path_coverage,
        base_pose)``, called as stages start and while driving and cleaning.
    :param cancelled: returns True to stop (base to zero, arm and lift held).
    """

    def __init__(self, robot, reachability_map, plan: ExecutablePlan,
                 interfaces: RobotInterfaces, options: ExecutionOptions = ExecutionOptions(),
                 keep_out=(), feedback=None, cancelled=None, log=None):
        self.robot = robot
        self.map = reachability_map
        self.plan = plan
        self.io = interfaces
        self.options = options
        self.keep_out = validate_keep_out(keep_out)
        self._feedback = feedback
        self._cancelled = cancelled or (lambda: False)
        self._log = log or (lambda text: None)
        self.report = ExecutionReport()
        self._odom_T_world = None      # from the last fix: planning frame -> odom frame
        self._estimate = None
        self._index = 0
        self._stage = ''

    # -- helpers --------------------------------------------------------------------------

    def _notify(self, stage: str, progress: float = 0.0):
        self._stage = stage
        if self._feedback is not None:
            self._feedback(self._index, stage, float(progress), self.report.path_coverage,
                           None if self._estimate is None else self._estimate.copy())

    def _tick(self, until_s: float):
        if self._cancelled():
            raise ExecutionCancelled(f'cancelled while {self._stage or "starting"}')
        try:
            self.io.clock.sleep_until(until_s)
        except ClockStalled as error:
            # Without a clock nothing fresh arrives: say which input the stage waited on.
            kind = {STAGE_DRIVING: OdometryTimeout, STAGE_CORRECTING: OdometryTimeout,
                    STAGE_RELOCALIZING: RelocalizationFailed}.get(self._stage,
                                                                  JointStatesTimeout)
            raise kind(f'{error} while {self._stage or "starting"}') from None

    def _joint_positions(self, names, timeout_s: float) -> np.ndarray:
        """Measured positions of ``names``, waiting for fresh joint states."""
        clock = self.io.clock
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
            self._tick(clock.now() + self.options.control_period_s)

    def _base_estimate(self) -> np.ndarray:
        odometry = self.io.base.odometry()
        now = self.io.clock.now()
        if odometry is None or now - odometry.stamp_s > self.options.odometry_timeout_s:
            self.io.base.command(0.0, 0.0)
            age = 'none received' if odometry is None else \
                f'the last is {now - odometry.stamp_s:.2f} s old'
            raise OdometryTimeout(f'no odometry within {self.options.odometry_timeout_s} s '
                                  f'({age})')
        self._estimate = _compose(_inverse(self._odom_T_world), odometry.pose)
        return self._estimate

    # -- stages ---------------------------------------------------------------------------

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
            self._tick(clock.now() + options.control_period_s)
        if last is None:
            raise RelocalizationFailed(f'no localisation fix newer than the request within '
                                       f'{options.localization_timeout_s} s')
        raise RelocalizationFailed(
            f'the newest fix has std {last.std_xy_m:.3f} m / {last.std_yaw_rad:.3f} rad; '
            f'expected <= {options.localization_max_std_m} m / '
            f'{options.localization_max_std_yaw_rad} rad')

    def _relocalise(self) -> np.ndarray:
        """Get a fresh fix of the base; from then on odometry is read relative to it."""
        self._notify(STAGE_RELOCALIZING)
        options = self.options
        if self.io.localiser is None:
            if self._odom_T_world is None:
                # No localiser: odometry's origin is taken as the planning frame's.
                self._odom_T_world = np.zeros(3)
            return self._base_estimate()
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
            predicted = _compose(_inverse(self._odom_T_world), odometry.pose)
            jump = float(np.hypot(*(pose[:2] - predicted[:2])))
            if jump > options.localization_max_jump_m:
                raise RelocalizationFailed(
                    f'the localisation jumped {jump:.2f} m from where odometry puts the base '
                    f'(at most {options.localization_max_jump_m} m): fix {np.round(pose, 3)}, '
                    f'odometry {np.round(predicted, 3)}')
        self._odom_T_world = _compose(odometry.pose, _inverse(pose))
        self._estimate = pose.copy()
        return pose

    def _drive(self, goal: np.ndarray):
        """Drive to ``goal`` (x, y, yaw) on odometry corrected by the last fix."""
        self._notify(STAGE_DRIVING)
        options, clock = self.options, self.io.clock
        controller = PoseController(goal, options.drive)
        start = clock.now()
        distance = float(np.linalg.norm(goal[:2] - self._base_estimate()[:2]))
        previous = start
        while True:
            now = clock.now()
            pose = self._base_estimate()
            linear, angular = controller.update(pose, max(now - previous, 1e-3))
            previous = now
            self.io.base.command(linear, angular)
            if controller.done:
                break
            if now - start > options.drive_timeout_s:
                self.io.base.command(0.0, 0.0)
                raise DriveFailed(
                    f'placement {self._index} not reached within {options.drive_timeout_s} s '
                    f'(at {np.round(pose, 3)}, goal {np.round(goal, 3)})')
            left = float(np.linalg.norm(goal[:2] - pose[:2]))
            self._notify(STAGE_DRIVING, 0.0 if distance < 1e-6 else 1.0 - left / distance)
            self._tick(now + options.control_period_s)
        self.io.base.command(0.0, 0.0)

    def _follow(self, controller: JointController, trajectory: ArmTrajectory,
                path_tolerance: float, goal_tolerance: float, stage: str,
                progress=None, total_s=None) -> float:
        """
        Send a trajectory and follow it on the joint states.

        :param total_s: (offset, duration) of this piece in a longer trajectory, for the
            stage progress fed back.
        :returns: how far along it the joints got [s of trajectory time].
        """
        options, clock = self.options, self.io.clock
        names = trajectory.joint_names
        self._joint_positions(names, options.joint_states_timeout_s)
        controller.send(trajectory)
        start = clock.now()
        duration = trajectory.duration_s
        bound = duration + options.goal_time_margin_s + 0.1 * duration
        followed = 0.0
        while True:
            now = clock.now()
            elapsed = now - start
            sample = self.io.joint_states.latest()
            if sample is None or now - sample.stamp_s > options.joint_states_timeout_s:
                self._hold_all()
                raise JointStatesTimeout(
                    f'no joint_states for {options.joint_states_timeout_s} s while {stage}')
            actual = np.array([sample.positions[n] for n in names])
            # The controller starts the trajectory when it arrives, some time after it was
            # sent (a long one takes tens of milliseconds to serialise): compare with the
            # best matching instant of a bounded window before the sample's time.
            latest = min(max(sample.stamp_s - start, 0.0), duration)
            window = np.linspace(max(latest - options.start_latency_s, 0.0), latest, 21)
            errors = np.max(np.abs(trajectory.position_at(window) - actual), axis=1)
            best = int(np.argmin(errors[::-1]))          # the latest among equals
            at, error = float(window[::-1][best]), float(errors[::-1][best])
            if path_tolerance > 0 and error > path_tolerance:
                self._hold_all()
                raise ArmFailed(f'{", ".join(names)} {error:.3f} from the trajectory at '
                                f'{at:.2f} s of {duration:.2f} s while {stage} (path tolerance '
                                f'{path_tolerance})')
            followed = max(followed, at)
            if progress is not None:
                progress(followed)
            offset, whole = total_s if total_s is not None else (0.0, duration)
            self._notify(stage, (offset + followed) / whole if whole > 0 else 1.0)
            final_error = float(np.max(np.abs(actual - trajectory.positions[-1])))
            if elapsed >= duration and final_error <= goal_tolerance:
                return duration
            if elapsed > bound:
                self._hold_all()
                raise ControllerTimeout(
                    f'{", ".join(names)} not at the end of the trajectory {bound:.1f} s after '
                    f'its start (error {final_error:.3f}, goal tolerance {goal_tolerance}) '
                    f'while {stage}')
            self._tick(now + options.control_period_s)

    def _hold_all(self):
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
            controller.send(_hold_trajectory(controller.joint_names, q))

    def stop(self):
        """Command the robot to rest (after a cancel or a fault)."""
        self._hold_all()

    def _move_lift(self, lift_m: float):
        if self.io.lift is None or self.robot.lift_joint is None:
            return
        self._notify(STAGE_LIFTING)
        names = self.io.lift.joint_names
        current = self._joint_positions(names, self.options.joint_states_timeout_s)
        goal = np.array([lift_m])
        if abs(current[0] - lift_m) <= self.options.lift_goal_tolerance_m:
            return
        trajectory = joint_move(names, current, goal, np.array([self.options.lift_speed_mps]),
                                np.array([self.options.lift_acceleration_mps2]),
                                self.options.trajectory.sample_period_s)
        self._follow(self.io.lift, trajectory, self.options.lift_path_tolerance_m,
                     self.options.lift_goal_tolerance_m, STAGE_LIFTING)

    def _stow(self):
        """Arm to its travel configuration before the base moves."""
        target = self.options.stow_arm_positions
        if not len(target):
            return
        names = self.io.arm.joint_names
        current = self._joint_positions(names, self.options.joint_states_timeout_s)
        target = np.asarray(target, float)
        if np.max(np.abs(current - target)) <= self.options.arm_goal_tolerance_rad:
            return
        # Half the joints' speed limits: a move at the limits leaves a controller that
        # clamps velocities no margin (a benchmark run left the path tolerance so).
        limits = 0.5 * self.robot.arm_joint_velocity_limits * \
            self.options.trajectory.velocity_scale
        trajectory = joint_move(names, current, target, limits,
                                np.full(len(names),
                                        self.options.trajectory.max_joint_acceleration_radps2),
                                self.options.trajectory.sample_period_s)
        self._follow(self.io.arm, trajectory, self.options.arm_path_tolerance_rad,
                     self.options.arm_goal_tolerance_rad, self._stage or STAGE_DRIVING)

    def _reachable(self, pose: np.ndarray, lift_m: float, discs: np.ndarray):
        """Map query of ``discs`` from one base pose: (reachable mask, IK seeds per disc)."""
        if not len(discs):
            return np.zeros(0, bool), np.zeros((0, len(self.robot.arm_joints)))
        answer = self.map.query(self.robot, pose[None], self.plan.centres[discs],
                                self.plan.normals[discs], lift_m)
        reachable = answer.reachable[0]
        seeds = np.full((len(discs), len(self.robot.arm_joints)), np.nan)
        if reachable.any():
            seeds[reachable] = self.map.joint_configurations(
                answer.config_index[0, reachable], answer.first_joint_rad[0, reachable])
        return reachable, seeds

    def _clean(self, report: PlacementReport, pose: np.ndarray, lift_m: float,
               discs: np.ndarray, correction: bool = False) -> np.ndarray:
        """
        Replan the coverage path over ``discs`` for the pose reached and sweep it.

        :returns: the discs cleaned.
        """
        self._notify(STAGE_REPLANNING)
        options = self.options
        # The arm stays stowed while the lift moves: its joints now are the sweep's start.
        start_q = self._joint_positions(self.io.arm.joint_names, options.joint_states_timeout_s)
        planned = self.plan.placements[self._index].pose
        sweep = plan_sweep(self.robot, self.map, self.plan.centres, self.plan.normals,
                           self.plan.radius_m, pose, lift_m, discs, self.plan.coverage_path,
                           options.trajectory, start_q,
                           seed_poses=() if np.allclose(pose, planned) else (planned,))
        if sweep is None:
            return np.zeros(0, np.int64)
        self._move_lift(lift_m)
        path, trajectory = sweep.path, sweep.trajectory
        waypoint_discs = path.discs[trajectory.waypoint_indices]
        segment = path.segment_lengths[trajectory.waypoint_indices]
        own = np.isin(waypoint_discs, report.planned_discs)
        done = {'t': 0.0}
        executed_before = report.executed_path_length_m

        def progress(followed_s):
            done['t'] = followed_s
            passed = trajectory.waypoint_times_s <= followed_s + 1e-9
            report.executed_path_length_m = executed_before + float(segment[passed & own].sum())

        try:
            # Piece by piece, each from rest to rest: a long sweep as one message would
            # reach the controller late.
            offset = 0.0
            for piece in split_at_rest(trajectory, options.longest_trajectory_s):
                self._follow(self.io.arm, piece, options.arm_path_tolerance_rad,
                             options.arm_goal_tolerance_rad, STAGE_CLEANING,
                             lambda followed_s, offset=offset: progress(offset + followed_s),
                             total_s=(offset, trajectory.duration_s))
                offset += piece.duration_s
        finally:
            followed = done['t']
            swept_s = max(0.0, min(followed, trajectory.cleaning_end_s) -
                          trajectory.cleaning_start_s)
            if correction:
                report.correction_time_s += swept_s
            else:
                report.cleaning_time_s += swept_s
            # A disc is clean once the sweep has passed its last waypoint.
            last_time = {}
            for disc, time_s in zip(waypoint_discs, trajectory.waypoint_times_s):
                last_time[int(disc)] = max(last_time.get(int(disc), 0.0), time_s)
            cleaned = np.array(sorted(d for d, t in last_time.items() if t <= followed + 1e-9),
                               dtype=np.int64)
            report.cleaned_discs = np.union1d(report.cleaned_discs, cleaned)
            self.report.cleaned.update(int(d) for d in cleaned)
        return cleaned

    def _planned_path(self, task: PlacementTask) -> tuple[float, float]:
        """Return the planner's path length and cleaning time of a placement (or compute)."""
        if task.path_length_m > 0:
            return task.path_length_m, task.cleaning_time_s
        if not len(task.disc_indices):
            return 0.0, 0.0
        path = plan_coverage_path(self.plan.centres, self.plan.normals, self.plan.radius_m,
                                  task.disc_indices, self.plan.coverage_path)
        return path.contact_length_m, cleaning_time_s(path, self.robot.arm_cartesian_speed_mps,
                                                      self.plan.coverage_path)

    def _correction_poses(self, pose: np.ndarray) -> np.ndarray:
        """Poses of the local base search around ``pose``, nearest first, footprint clear."""
        options = self.options
        steps = np.arange(-2, 3)
        dx, dy, dyaw = np.meshgrid(steps * options.correction_step_m,
                                   steps * options.correction_step_m,
                                   np.arange(-1, 2) * options.correction_step_yaw_rad,
                                   indexing='ij')
        offsets = np.column_stack([dx.ravel(), dy.ravel(), dyaw.ravel()])
        offsets = offsets[np.any(offsets != 0, axis=1)]
        offsets = offsets[np.argsort(np.hypot(offsets[:, 0], offsets[:, 1]) +
                                     0.1 * np.abs(offsets[:, 2]), kind='stable')]
        poses = np.array([_compose(pose, o) for o in offsets])
        if self.keep_out:
            outlines = transform_polygon(self.robot.footprint, poses)
            clear = np.ones(len(poses), bool)
            for polygon in self.keep_out:
                clear &= ~polygons_overlap(outlines, polygon)
            poses = poses[clear]
        # Keep the footprint off the fixture: no pose nearer to the discs than the plan's.
        centres = self.plan.centres[:, :2]
        nearest = np.min(np.linalg.norm(poses[:, None, :2] - centres[None], axis=-1), axis=1)
        planned = float(np.min(np.linalg.norm(centres - pose[:2], axis=1)))
        return poses[nearest >= planned - 1e-9]

    def _correct(self, report: PlacementReport, lift_m: float, remaining: np.ndarray,
                 reached: np.ndarray) -> np.ndarray:
        """Search locally around the base (the paper's) for discs no later placement reaches."""
        pose = reached
        for _ in range(self.options.correction_rounds):
            if not len(remaining):
                break
            self._notify(STAGE_CORRECTING)
            candidates = self._correction_poses(pose)
            if not len(candidates):
                break
            answer = self.map.query(self.robot, candidates, self.plan.centres[remaining],
                                    self.plan.normals[remaining], lift_m)
            gains = answer.reachable.sum(axis=1)
            best = int(np.argmax(gains))       # nearest first among equals
            if gains[best] == 0:
                break
            self._stow()
            self._drive(candidates[best])
            pose = self._relocalise()
            report.correction_moves += 1
            cleaned = self._clean(report, pose, lift_m, remaining, correction=True)
            remaining = np.setdiff1d(remaining, cleaned)
        return remaining

    def run(self) -> ExecutionReport:
        """
        Execute the plan.

        :raises ExecutionFault: (a subclass) naming what failed; the robot is at rest.
        :raises ExecutionCancelled: after stopping the robot.
        """
        validate_plan(self.plan, self.robot, self.keep_out,
                      [c for c in (self.io.arm, self.io.lift) if c is not None])
        report = self.report
        report.started_s = self.io.clock.now()
        tasks = self.plan.placements
        for task in tasks:
            report.planned.update(int(i) for i in task.disc_indices)
        carried: dict[int, np.ndarray] = {k: np.zeros(0, np.int64) for k in range(len(tasks))}
        try:
            self._joint_positions(self.io.arm.joint_names, self.options.joint_states_timeout_s)
            self._relocalise()
            for index, task in enumerate(tasks):
                self._index = index
                planned_length, planned_time = self._planned_path(task)
                placement = PlacementReport(
                    planned_pose=task.pose.copy(), lift_m=task.lift_m,
                    planned_discs=np.asarray(task.disc_indices, np.int64),
                    planned_path_length_m=planned_length,
                    planned_cleaning_time_s=planned_time)
                report.placements.append(placement)
                self._stow()
                self._drive(task.pose)
                reached = self._relocalise()
                error = reached - task.pose
                if math.hypot(error[0], error[1]) > self.options.redrive_distance_m or \
                        abs(wrap_angle(error[2])) > self.options.redrive_yaw_rad:
                    self._log(f'placement {index}: reached {np.round(reached, 3)}, '
                              f'{math.hypot(error[0], error[1]):.3f} m off: driving again')
                    self._drive(task.pose)
                    reached = self._relocalise()
                placement.reached_pose = reached
                discs = np.union1d(placement.planned_discs, carried[index])
                cleaned = self._clean(placement, reached, task.lift_m, discs)
                lost = np.setdiff1d(discs, cleaned)
                lost = self._repartition(index, lost, carried)
                if len(lost):
                    lost = self._correct(placement, task.lift_m, lost, reached)
                if len(lost):
                    self._log(f'placement {index}: {len(lost)} discs given up: '
                              f'{lost[:10].tolist()}')
            self._stow()
        except (ExecutionFault, ExecutionCancelled, InputError):
            self.stop()
            raise
        finally:
            report.finished_s = self.io.clock.now()
        return report

    def _repartition(self, index: int, lost: np.ndarray, carried: dict) -> np.ndarray:
        """Move lost discs to the first later placement that reaches them; return the rest."""
        tasks = self.plan.placements
        for later in range(index + 1, len(tasks)):
            if not len(lost):
                break
            reachable, _ = self._reachable(tasks[later].pose, tasks[later].lift_m, lost)
            carried[later] = np.union1d(carried[later], lost[reachable])
            lost = lost[~reachable]
        return lost


def _hold_trajectory(names, q: np.ndarray) -> ArmTrajectory:
    """Make a one-segment trajectory to where the joints are now: the controller holds."""
    q = np.asarray(q, float)
    return ArmTrajectory(
        joint_names=tuple(names), times_s=np.array([0.0, 0.1]), positions=np.stack([q, q]),
        velocities=np.zeros((2, len(q))), accelerations=np.zeros((2, len(q))),
        contact_length_m=np.zeros(2), waypoint_indices=np.zeros(0, np.int64),
        waypoint_times_s=np.zeros(0), cleaning_start_s=0.0, cleaning_end_s=0.0)

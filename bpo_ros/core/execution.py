"""
Executing a plan: drive to each base placement, relocalise, replan, lift, clean.

The paper's execution (section IV) as a sequence over the small interfaces of
:mod:`bpo_ros.core.robot_interfaces`, so it runs the same against ROS controllers
(``bpo_ros.nodes.execution``) and against in-process fakes (the unit tests); the plan and
the report are in :mod:`bpo_ros.core.execution_plan`, the stages that talk to the robot
in :mod:`bpo_ros.core.execution_stages`.

For each placement, in visiting order: drive there with
:class:`~bpo_ros.core.base_control.PoseController` on odometry corrected by the last
localisation fix; relocalise and use the pose actually reached from then on; ask the map
which of the placement's discs are still reachable from it, build the coverage path over
them (:mod:`~bpo_ros.core.coverage_path`), solve it with IK and time it
(:mod:`~bpo_ros.core.trajectory`); raise the lift, then clean, following progress on the
joint states. Discs lost to the placement error move to a later placement that reaches
them; those no later placement reaches get a short local base search
(:mod:`~bpo_ros.core.local_base_search`, the paper's, which took its real robot from
87 %/93 % to 100 %) before they are given up.

Progress (:mod:`~bpo_ros.core.execution_progress`) is recorded after each swept piece
and each finished placement, and when a run stops; a run with ``resume`` continues the
recorded run of the same plan: it skips the placements that run finished and cleans no
disc it cleaned. A run that succeeds removes the record.
"""

import math

from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.coverage_path import cleaning_time_s, plan_coverage_path
from bpo_ros.core.errors import ExecutionCancelled, ExecutionFault, InputError
from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.core.execution_plan import ExecutablePlan, ExecutionReport, PlacementReport
from bpo_ros.core.execution_plan import PlacementTask, validate_plan
from bpo_ros.core.execution_progress import plan_key, ProgressRecord, ProgressStore
from bpo_ros.core.execution_stages import ExecutionOptions, PlacementStages, STAGE_CLEANING
from bpo_ros.core.execution_stages import STAGE_CORRECTING, STAGE_REPLANNING
from bpo_ros.core.floor_pose import wrap_angle
from bpo_ros.core.local_base_search import best_correction, repartition
from bpo_ros.core.placements import validate_keep_out
from bpo_ros.core.robot_interfaces import RobotInterfaces
from bpo_ros.core.trajectory import plan_sweep, split_at_rest
import numpy as np

__all__ = ['Execution', 'ExecutionOptions']


class Execution:
    """
    One run of a plan on a robot; :meth:`run` does it, :attr:`report` tells what was done.

    :param reachability_map: the robot's map; with ``robot``, the :class:`ArmReach` that
        says which discs a reached pose reaches and seeds the sweep's IK.
    :param feedback: ``feedback(placement_index, stage, stage_progress, path_coverage,
        base_pose)``, called as stages start and while driving and cleaning.
    :param cancelled: returns True to stop (base to zero, arm and lift held).
    :param progress: where progress is recorded (None = nowhere: no resume possible).
    :param resume: continue the recorded run of this plan, if there is one.
    """

    def __init__(self, robot, reachability_map, plan: ExecutablePlan,
                 interfaces: RobotInterfaces, options: ExecutionOptions = ExecutionOptions(),
                 keep_out=(), feedback=None, cancelled=None, log=None,
                 progress: ProgressStore | None = None, resume: bool = False):
        self.robot = robot
        self.arm_reach = ArmReach(robot, reachability_map)
        self.plan = plan
        self.io = interfaces
        self.options = options
        self.keep_out = validate_keep_out(keep_out)
        self._log = log or (lambda text: None)
        self.report = ExecutionReport()
        self.stages = PlacementStages(robot, interfaces, options, feedback, cancelled,
                                      lambda: self.report.path_coverage)
        self.progress = progress
        self.resume = resume
        self._record = None
        self._record_failed = False
        self._durability_failed = False

    def stop(self):
        """Command the robot to rest (after a cancel or a fault)."""
        self.stages.hold()

    def run(self) -> ExecutionReport:
        """
        Execute the plan.

        :raises ExecutionFault: (a subclass) naming what failed; the robot is at rest.
        :raises ExecutionCancelled: after stopping the robot.
        """
        validate_plan(self.plan, self.robot, self.keep_out,
                      [c for c in (self.io.arm, self.io.lift) if c is not None])
        report, stages = self.report, self.stages
        report.started_s = self.io.clock.now()
        for task in self.plan.placements:
            report.planned.update(int(i) for i in task.disc_indices)
        self._record = record = self._start_record()
        succeeded = False
        # Feedback names the first placement to work on from the first fix on.
        stages.index = min(set(range(len(self.plan.placements))) - set(record.finished),
                           default=0)
        try:
            stages.joint_positions(self.io.arm.joint_names)
            stages.relocalise()
            for index, task in enumerate(self.plan.placements):
                if index in record.finished:
                    continue
                self._execute_placement(index, task)
                record.finished.append(index)
                self._record_progress()
            stages.stow()
            succeeded = True
        except (ExecutionFault, ExecutionCancelled, InputError):
            self.stop()
            raise
        finally:
            report.finished_s = self.io.clock.now()
            if succeeded:
                self._clear_progress()
            else:
                self._record_progress()
        return report

    # -- one placement ----------------------------------------------------------------------

    def _execute_placement(self, index: int, task: PlacementTask):
        """Drive to a placement, relocalise, clean its discs; pass on what it lost."""
        report, stages, options = self.report, self.stages, self.options
        stages.index = index
        if index < len(report.placements):
            placement = report.placements[index]        # interrupted in the resumed run
        else:
            planned_length, planned_time = self._planned_path(task)
            placement = PlacementReport(
                planned_pose=task.pose.copy(), lift_m=task.lift_m,
                planned_discs=np.asarray(task.disc_indices, np.int64),
                planned_path_length_m=planned_length, planned_cleaning_time_s=planned_time)
            report.placements.append(placement)
        carried = self._record.carried.get(index, np.zeros(0, np.int64))
        todo = np.union1d(placement.planned_discs, carried)
        # Never clean a disc twice: a resumed run skips what the record has clean.
        discs = np.setdiff1d(todo, np.fromiter(report.cleaned, np.int64, len(report.cleaned)))
        if len(todo) and not len(discs):
            return
        stages.stow()
        stages.drive(task.pose)
        reached = stages.relocalise()
        error = reached - task.pose
        if math.hypot(error[0], error[1]) > options.redrive_distance_m or \
                abs(wrap_angle(error[2])) > options.redrive_yaw_rad:
            self._log(f'placement {index}: reached {np.round(reached, 3)}, '
                      f'{math.hypot(error[0], error[1]):.3f} m off: driving again')
            stages.drive(task.pose)
            reached = stages.relocalise()
        placement.reached_pose = reached
        cleaned = self._clean(placement, reached, task.lift_m, discs)
        lost = np.setdiff1d(discs, cleaned)
        lost = repartition(self.arm_reach, self.plan, index, lost, self._record.carried)
        if len(lost):
            lost = self._correct(placement, task.lift_m, lost, reached)
        if len(lost):
            self._log(f'placement {index}: {len(lost)} discs given up: {lost[:10].tolist()}')

    def _clean(self, placement: PlacementReport, pose: np.ndarray, lift_m: float,
               discs: np.ndarray, correction: bool = False) -> np.ndarray:
        """
        Replan the coverage path over ``discs`` for the pose reached and sweep it.

        :returns: the discs cleaned.
        """
        stages, options = self.stages, self.options
        stages.notify(STAGE_REPLANNING)
        # The arm stays stowed while the lift moves: its joints now are the sweep's start.
        start_q = stages.joint_positions(self.io.arm.joint_names)
        planned = self.plan.placements[stages.index].pose
        try:
            # The replanning looks at the cancel every few IK waypoints (it takes seconds).
            sweep = plan_sweep(self.arm_reach, self.plan.centres, self.plan.normals,
                               self.plan.radius_m, pose, lift_m, discs,
                               self.plan.coverage_path, options.trajectory, start_q,
                               seed_poses=() if np.allclose(pose, planned) else (planned,),
                               cancelled=stages.cancel_requested)
        except PlanningCancelled:
            raise ExecutionCancelled(f'cancelled while {STAGE_REPLANNING}') from None
        stages.check_cancel()
        if sweep is None:
            return np.zeros(0, np.int64)
        stages.move_lift(lift_m)
        swept = _SweptSoFar(placement, sweep, correction)
        trajectory = sweep.trajectory
        try:
            # Piece by piece, each from rest to rest: a long sweep as one message would
            # reach the controller late.
            offset = 0.0
            for piece in split_at_rest(trajectory, options.longest_trajectory_s):
                stages.follow(self.io.arm, piece, options.arm_path_tolerance_rad,
                              options.arm_goal_tolerance_rad, STAGE_CLEANING,
                              lambda followed_s, offset=offset: swept.update(offset + followed_s),
                              total_s=(offset, trajectory.duration_s))
                offset += piece.duration_s
                swept.update(offset)              # the joints reached the piece's end
                self._note_cleaned(placement, swept.cleaned())
                self._record_progress()
        finally:
            self._note_cleaned(placement, swept.cleaned())
        return swept.cleaned()

    def _note_cleaned(self, placement: PlacementReport, cleaned: np.ndarray):
        placement.cleaned_discs = np.union1d(placement.cleaned_discs, cleaned)
        self.report.cleaned.update(int(d) for d in cleaned)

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

    def _correct(self, placement: PlacementReport, lift_m: float, remaining: np.ndarray,
                 reached: np.ndarray) -> np.ndarray:
        """Search locally around the base (the paper's) for discs no later placement reaches."""
        stages, options = self.stages, self.options
        pose = reached
        for _ in range(options.correction_rounds):
            if not len(remaining):
                break
            stages.notify(STAGE_CORRECTING)
            target = best_correction(self.arm_reach, self.plan, pose, lift_m, remaining,
                                     options.correction_step_m,
                                     options.correction_step_yaw_rad, self.keep_out)
            if target is None:
                break
            stages.stow(STAGE_CORRECTING)
            stages.drive(target)
            pose = stages.relocalise()
            placement.correction_moves += 1
            cleaned = self._clean(placement, pose, lift_m, remaining, correction=True)
            remaining = np.setdiff1d(remaining, cleaned)
        return remaining

    # -- the progress record ----------------------------------------------------------------

    def _start_record(self) -> ProgressRecord:
        """Resume the recorded run of this plan, or start a new record."""
        key = plan_key(self.plan)
        report = self.report
        if not self.resume:
            self._clear_progress()
            return ProgressRecord(plan_key=key, placements=report.placements)
        found, note = (None, 'the node keeps no progress record') if self.progress is None \
            else self.progress.load(self.plan, key)
        if found is None:
            report.resume_note = f'nothing to resume ({note}): started anew'
            self._log(f'resume: {report.resume_note}')
            return ProgressRecord(plan_key=key, placements=report.placements)
        report.placements.extend(found.placements)
        found.placements = report.placements
        report.cleaned.update(found.cleaned)
        report.resumed = sorted(found.finished)
        self._log(f'resume: placements {report.resumed} finished and {len(report.cleaned)} '
                  f'discs cleaned by the recorded run ({self.progress.path}): continuing')
        return found

    def _record_progress(self):
        if self.progress is None or self._record is None:
            return
        try:
            self.progress.save(self._record)
        except OSError as error:
            if not self._record_failed:     # once: the execution goes on without a record
                self._log(f'progress not recorded in {self.progress.directory}: {error}')
            self._record_failed = True
            return
        error = self.progress.durability_error      # of an earlier save, found by its fsync
        if error is not None and not self._durability_failed:
            self._log(f'progress recorded in {self.progress.directory} but not made durable '
                      f'(a power loss may lose it): {error}')
            self._durability_failed = True

    def _clear_progress(self):
        if self.progress is None:
            return
        try:
            self.progress.clear()
        except OSError as error:
            self._log(f'progress record {self.progress.path} not removed: {error}')


class _SweptSoFar:
    """What the tool has swept of one sweep, written into its placement's report."""

    def __init__(self, placement: PlacementReport, sweep, correction: bool):
        trajectory = sweep.trajectory
        self._placement, self._trajectory = placement, trajectory
        self._time_field = 'correction_time_s' if correction else 'cleaning_time_s'
        self._time_before = getattr(placement, self._time_field)
        self._length_before = placement.executed_path_length_m
        waypoint_discs = sweep.path.discs[trajectory.waypoint_indices]
        segment = sweep.path.segment_lengths[trajectory.waypoint_indices]
        # Path coverage is the placement's own path: carried discs do not count in it.
        self._own_length = np.where(np.isin(waypoint_discs, placement.planned_discs),
                                    segment, 0.0)
        self._times = trajectory.waypoint_times_s
        # A disc is clean once the sweep has passed its last waypoint.
        self._discs, inverse = np.unique(waypoint_discs.astype(np.int64), return_inverse=True)
        self._last_s = np.zeros(len(self._discs))
        np.maximum.at(self._last_s, inverse, self._times)
        self.followed_s = 0.0

    def update(self, followed_s: float):
        """Record that the joints got ``followed_s`` along the trajectory."""
        self.followed_s = max(self.followed_s, followed_s)
        passed = self._times <= self.followed_s + 1e-9
        self._placement.executed_path_length_m = self._length_before + \
            float(self._own_length[passed].sum())
        trajectory = self._trajectory
        swept_s = max(0.0, min(self.followed_s, trajectory.cleaning_end_s) -
                      trajectory.cleaning_start_s)
        setattr(self._placement, self._time_field, self._time_before + swept_s)

    def cleaned(self) -> np.ndarray:
        """Return the discs whose last waypoint the sweep has passed."""
        return self._discs[self._last_s <= self.followed_s + 1e-9]

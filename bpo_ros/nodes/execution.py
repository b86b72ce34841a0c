"""
execution_node: drive the robot through a plan's base placements and clean from each.

The sequence is :class:`bpo_ros.core.execution.Execution`; this node adapts its small
interfaces to the controllers a real robot has (names relative to the node's namespace):

- action ``execute_base_placements`` (bpo_interfaces/action/ExecuteBasePlacements);
  goal: a PlacementPlan, or none for the last one latched on ``placement_plan``
- base: ``diff_drive_controller/cmd_vel`` (geometry_msgs/TwistStamped, stamped now, every
  control period while driving) and ``diff_drive_controller/odom`` (nav_msgs/Odometry)
- localisation: ``request_nomotion_update`` (std_srvs/Empty) and ``amcl_pose``
  (geometry_msgs/PoseWithCovarianceStamped, transient-local), as Nav2's AMCL offers them
- arm and lift: ``arm_controller/joint_trajectory`` and ``lift_controller/joint_trajectory``
  (trajectory_msgs/JointTrajectory, stamp 0 = start now, last velocities exactly 0),
  followed on ``joint_states`` (by joint name)
- ``~/summary`` (std_msgs/String, YAML, transient-local): the last execution's figures

Run it with ``use_sim_time:=true`` against ``sim_robot``: it has no other shortcut for
simulation. One execution at a time; a goal meanwhile is aborted with BUSY.

SIGINT or SIGTERM stops a running execution as a cancel would (base commanded to zero, arm
and lift held, progress recorded), aborts its goal with CANCELLED and "the execution node
is shutting down", and the process exits within ``SHUTDOWN_GRACE_S`` plus a fraction of a
second whatever a callback is doing.

Progress is recorded in ``data_directory`` (one file, ``execution_progress.json``,
written atomically after each swept piece, each finished placement and when a run stops
for any reason; removed when a run succeeds; nothing is written elsewhere). A goal with
``resume: true`` and the same plan (same placements, discs and robot hash) continues the
recorded run: the placements it finished are skipped and listed in
``resumed_placement_indices``, and no disc it cleaned is cleaned again. The result covers
both runs: ``placements`` holds the recorded reports of the skipped placements (and the
interrupted one continues its own), the discs the record has cleaned count as cleaned,
and path coverage is taken over what this run executed plus what the record says. With no
record, or a record of another plan, the goal starts anew and ``error_msg`` says so (the
log too). A goal without ``resume`` starts anew and replaces any record.
"""

import sys
import threading
import traceback

from bpo_interfaces.action import ExecuteBasePlacements
from bpo_interfaces.msg import PlacementPlan
from bpo_ros.core.errors import ArmFailed, BpoError, ConfigurationError, ControllerTimeout
from bpo_ros.core.errors import DriveFailed, ExecutionCancelled, InvalidPlanError
from bpo_ros.core.errors import JointStatesTimeout, OdometryTimeout, PlacementCollisionError
from bpo_ros.core.errors import ReachabilityMapError, RelocalizationFailed
from bpo_ros.core.errors import RobotDescriptionError, RobotMismatchError, UnknownJointsError
from bpo_ros.core.execution import Execution
from bpo_ros.core.execution_config import execution_options, EXECUTION_PARAMETERS
from bpo_ros.core.execution_progress import default_progress_directory, ProgressStore
from bpo_ros.core.parameters import resolve_path
from bpo_ros.core.reachability import ArmReach, ReachabilityMap
from bpo_ros.core.reachability_format import reachability_map_path
from bpo_ros.core.robot import load_robot, robot_description_path
from bpo_ros.core.robot_interfaces import RobotInterfaces
from bpo_ros.nodes.conversions import execution_result, message_to_executable_plan
from bpo_ros.nodes.conversions import polygons_to_arrays, yaw_pose
from bpo_ros.nodes.execution_interfaces import LATCHED, Latest, other_end, RosBase, RosClock
from bpo_ros.nodes.execution_interfaces import RosJointController, RosJointStates, RosLocaliser
from bpo_ros.nodes.parameters import declare_table, refusing_on_error
from bpo_ros.nodes.shutdown import exit_now, init_with_stop_signals, spin_until
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String
import yaml

Result = ExecuteBasePlacements.Result
#: How long a stopping node waits for the running execution to bring the robot to rest [s]
#: (the stages check for a cancel every control period, and a sweep's replanning per block).
SHUTDOWN_GRACE_S = 1.2
#: The interpreter's thread switch interval in this node [s] (CPython's default: 0.005).
#: The sweep's replanning is seconds of Python-level IK in the goal's thread; every time
#: an executor thread gives the interpreter lock up (each call into rcl) it waited up to a
#: whole interval to get it back, and a cancel's dozens of such calls took 0.20 s median,
#: 0.45 s at most, to be answered during a replanning (bench/execution_cancel.py
#: --replanning, idle machine), against 0.04 s while driving.
SWITCH_INTERVAL_S = 0.0005


def error_code(error: BaseException) -> int:
    """Map an exception to the action's error code (the one place)."""
    table = [(RobotMismatchError, Result.ROBOT_MISMATCH),
             (PlacementCollisionError, Result.PLACEMENT_IN_COLLISION),
             (UnknownJointsError, Result.UNKNOWN_JOINTS), (InvalidPlanError, Result.INVALID_PLAN),
             (RelocalizationFailed, Result.RELOCALIZATION_FAILED),
             (OdometryTimeout, Result.ODOMETRY_TIMEOUT),
             (JointStatesTimeout, Result.JOINT_STATES_TIMEOUT),
             (ControllerTimeout, Result.CONTROLLER_TIMEOUT), (DriveFailed, Result.DRIVE_FAILED),
             (ArmFailed, Result.ARM_FAILED), (ExecutionCancelled, Result.CANCELLED)]
    for kind, code in table:
        if isinstance(error, kind):
            return code
    return Result.INTERNAL_ERROR


class ExecutionNode(Node):
    """The ROS face of :class:`bpo_ros.core.execution.Execution`."""

    def __init__(self, **kwargs):
        super().__init__('execution_node', **kwargs)
        self._values = declare_table(self, EXECUTION_PARAMETERS)
        values = self._values
        self._robot = load_robot(robot_description_path(values['robot_description']))
        map_path = reachability_map_path(values['reachability_map'], self._robot)
        self._map = ReachabilityMap.load(map_path, self._robot)
        # The robust check of a reached pose queries the map: its kernels loaded now, not
        # in a goal's first replanning (where a cancel waits for them).
        ArmReach(self._robot, self._map).warm_up()
        self._options = execution_options(values, self._robot)
        self._progress = ProgressStore(resolve_path(values['data_directory'])
                                       if values['data_directory']
                                       else default_progress_directory())
        arm_joints = [j for j in values['arm.joints'] if j] or list(self._robot.arm_joints)
        lift_joints = [j for j in values['lift.joints'] if j] or \
            ([self._robot.lift_joint] if self._robot.lift_joint else [])
        inputs = ReentrantCallbackGroup()
        self._interfaces = RobotInterfaces(
            clock=RosClock(self, values['clock_timeout_s']),
            base=RosBase(self, values['base.cmd_vel_topic'], values['base.odom_topic'], inputs),
            arm=RosJointController(self, values['arm.controller'], arm_joints),
            lift=RosJointController(self, values['lift.controller'], lift_joints)
            if values['lift.controller'] and lift_joints else None,
            joint_states=RosJointStates(self, values['joint_states_topic'], inputs),
            localiser=RosLocaliser(self, values['localization.pose_topic'],
                                   values['localization.update_service'], inputs)
            if values['localization.pose_topic'] else None)
        self._busy = threading.Lock()
        self._stopping = threading.Event()
        self._latest_plan = Latest()
        self.create_subscription(PlacementPlan, 'placement_plan', self._latest_plan.put,
                                 LATCHED, callback_group=inputs)
        self._summary_publisher = self.create_publisher(String, '~/summary', LATCHED)
        self._action_server = ActionServer(
            self, ExecuteBasePlacements, 'execute_base_placements', self._execute,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda goal_handle: CancelResponse.ACCEPT,
            callback_group=MutuallyExclusiveCallbackGroup())
        self.add_on_set_parameters_callback(
            refusing_on_error(self._on_set_parameters, self.get_logger()))
        self.get_logger().info(
            f'robot {self._robot.name}, map {map_path}; arm {arm_joints} on '
            f'{values["arm.controller"]}, lift {lift_joints} on {values["lift.controller"]}; '
            f'progress recorded in {self._progress.directory}; '
            'ready: action execute_base_placements')

    # rclpy gives every publisher and subscription QoS-event handlers (they log a warning
    # when a peer's QoS cannot match), each a waitable that the executor puts into a new
    # wait set at every wake-up, and this node wakes for every odometry, joint_states and
    # /clock message: with them (18 here), at sim time x 10 (1 500 messages/s) the node
    # took 104 % of a core and a cancel during a replanning 0.10 s median, 0.24-0.28 s at
    # most; without them 74 % and 0.03 s (bench/execution_cancel.py --replanning). They
    # are off for every entity of the node, rclpy's own included (this override is called
    # for /parameter_events and /clock too); a timeout's message says instead what they
    # would have logged (other_end).
    def create_publisher(self, *args, event_callbacks=None, **kwargs):
        """Create a publisher without the default QoS-event handlers (see above)."""
        return super().create_publisher(
            *args, event_callbacks=event_callbacks
            or PublisherEventCallbacks(use_default_callbacks=False), **kwargs)

    def create_subscription(self, *args, event_callbacks=None, **kwargs):
        """Create a subscription without the default QoS-event handlers (see above)."""
        return super().create_subscription(
            *args, event_callbacks=event_callbacks
            or SubscriptionEventCallbacks(use_default_callbacks=False), **kwargs)

    def _silent_inputs(self, error: BaseException) -> str:
        """Name the inputs or controllers behind a timeout that nobody (matching) serves."""
        io = self._interfaces
        ends = {OdometryTimeout: [(io.base.odometry_topic, True)],
                JointStatesTimeout: [(io.joint_states.topic, True)],
                RelocalizationFailed: [(io.localiser.fix_topic, True)] if io.localiser else [],
                ControllerTimeout: [(c.topic, False) for c in (io.arm, io.lift) if c]}
        ends = next((v for kind, v in ends.items() if isinstance(error, kind)), None)
        if ends is None:
            return ''
        if self.get_parameter('use_sim_time').value:
            ends.append(('/clock', True))           # the time source's subscription
        return '; '.join(filter(None, (other_end(self, *end) for end in ends)))

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        proposed = dict(self._values)
        try:
            for parameter in parameters:
                if parameter.name == 'use_sim_time':
                    continue
                value = parameter.value
                if hasattr(value, 'tolist') or isinstance(value, tuple):
                    value = list(value)
                proposed[parameter.name] = EXECUTION_PARAMETERS.check(parameter.name, value)
            options = execution_options(proposed, self._robot)
        except ConfigurationError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self._values, self._options = proposed, options
        return SetParametersResult(successful=True)

    def _execute(self, goal_handle):
        result = Result()
        if self._stopping.is_set() or not self._busy.acquire(blocking=False):
            result.error_code, result.error_msg = (
                (Result.CANCELLED, 'the execution node is shutting down')
                if self._stopping.is_set()
                else (Result.BUSY, 'another execution is running; cancel it or wait'))
            goal_handle.abort()
            return result
        try:
            execution = self._run(goal_handle, result)
        finally:
            self._busy.release()
        if execution is not None:
            self._report(execution, result)
        if result.error_code == Result.NONE:
            goal_handle.succeed()
        elif result.error_code == Result.CANCELLED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            if self._stopping.is_set() and result.error_code == Result.CANCELLED:
                result.error_msg = f'the execution node is shutting down: {result.error_msg}'
            goal_handle.abort()     # a goal not asked to cancel cannot end canceled
        return result

    def _run(self, goal_handle, result) -> Execution | None:
        """Execute the goal's plan; fill ``result``'s code; the execution, if one began."""
        message = goal_handle.request.plan
        if not message.placements:
            message = self._latest_plan.get()
            if message is None or not message.placements:
                result.error_code = Result.NO_PLAN
                result.error_msg = 'the goal has no plan and none was received on placement_plan'
                return None
        execution = None
        try:
            plan = message_to_executable_plan(message)

            def feedback(index, stage, progress, coverage, pose):
                fb = ExecuteBasePlacements.Feedback(
                    placement_index=int(index), placement_count=len(plan.placements),
                    stage=stage, stage_progress=float(progress), path_coverage=float(coverage))
                if pose is not None:
                    fb.base_pose = yaw_pose(*pose)
                goal_handle.publish_feedback(fb)

            execution = Execution(self._robot, self._map, plan, self._interfaces,
                                  self._options,
                                  keep_out=polygons_to_arrays(goal_handle.request.keep_out),
                                  feedback=feedback,
                                  cancelled=lambda: (goal_handle.is_cancel_requested
                                                     or self._stopping.is_set()),
                                  log=lambda text: self.get_logger().info(text),
                                  progress=self._progress, resume=goal_handle.request.resume)
            self.get_logger().info(f'executing a plan of {len(plan.placements)} placements')
            self._interfaces.clock.wait_running()
            execution.run()
            result.error_code = Result.NONE
        except Exception as error:   # every failure becomes an error code; the node serves on
            result.error_code = error_code(error)
            result.error_msg = str(error) or type(error).__name__
            silent = self._silent_inputs(error)
            if silent:
                result.error_msg = f'{result.error_msg} ({silent})'
            if result.error_code == Result.INTERNAL_ERROR:
                self.get_logger().error(f'execution failed: {traceback.format_exc()}')
                if execution is not None:
                    execution.stop()
            else:
                self.get_logger().warn(f'execution ended ({result.error_code}): '
                                       f'{result.error_msg}')
        return execution

    def _report(self, execution, result) -> None:
        """Fill the result with the execution's figures and publish the summary."""
        execution_result(execution.report, result)
        result.resumed_placement_indices = [int(i) for i in execution.report.resumed]
        note = execution.report.resume_note
        if note:
            result.error_msg = f'{result.error_msg} ({note})' if result.error_msg else note
        self._summary_publisher.publish(String(data=yaml.safe_dump(
            _summary(execution.report, result), sort_keys=False)))

    def begin_shutdown(self) -> None:
        """Stop a running execution as a cancel would; new goals are refused meanwhile."""
        self._stopping.set()

    def executing(self) -> bool:
        """Whether an execution is still running (it releases the lock when at rest)."""
        return self._busy.locked()

    def progress_durable(self, timeout_s: float) -> bool:
        """Wait at most ``timeout_s`` for the progress record's background fsyncs to end."""
        return self._progress is None or self._progress.wait_durable(timeout_s)

    def command_rest(self) -> None:
        """Command the base to zero (once more, for a controller that missed the last one)."""
        self._interfaces.base.command(0.0, 0.0)


def _summary(report, result) -> dict:
    """Sum up what a person wants from ``ros2 topic echo /execution_node/summary``."""
    return {
        'error_code': int(result.error_code), 'error_msg': result.error_msg,
        'path_coverage': round(report.path_coverage, 4),
        'discs_cleaned': len(report.cleaned), 'discs_not_cleaned': report.not_cleaned,
        'duration_s': round(report.duration_s, 1),
        'resumed_placements': [int(i) for i in report.resumed],
        'placements': [{
            'planned': [round(float(v), 3) for v in p.planned_pose],
            'reached': None if p.reached_pose is None
            else [round(float(v), 3) for v in p.reached_pose],
            'path_coverage': round(p.path_coverage, 4),
            'discs_cleaned': int(len(p.cleaned_discs)),
            'planned_cleaning_time_s': round(p.planned_cleaning_time_s, 1),
            'cleaning_time_s': round(p.cleaning_time_s, 1),
            'correction_moves': p.correction_moves} for p in report.placements],
    }


def main(args=None):
    """Run the node until SIGINT or SIGTERM; leave at once (see exit_now)."""
    exit_now(_run(args))


def _run(args) -> int:
    stop = init_with_stop_signals(args)
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    try:
        node = ExecutionNode()
    except (ReachabilityMapError, RobotDescriptionError, ConfigurationError, BpoError) as error:
        rclpy.logging.get_logger('execution_node').fatal(f'cannot start: {error}')
        rclpy.try_shutdown()
        sys.exit(1)
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        node.get_logger().info('stopping: the robot to rest, the running goal aborted')
        node.begin_shutdown()
        spin_until(executor, lambda: not node.executing(), SHUTDOWN_GRACE_S)
        node.command_rest()
        spin_until(executor, lambda: False, 0.2)      # let the last answers leave
        if not node.progress_durable(0.0):
            # The exit loses nothing (the kernel writes the renamed record back); only a
            # power loss before that would.
            node.get_logger().warn('stopping before the progress record was fsynced')
    except ExternalShutdownException:
        pass
    finally:
        executor.shutdown(timeout_sec=0.5)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0            # the robot is commanded to rest: no callback is waited for


if __name__ == '__main__':
    main()

"""
planner_node: compute base placements over a service and an action; publish the plan.

Interfaces (names relative to the node's namespace):

- service ``compute_base_placements`` (bpo_interfaces/srv/ComputeBasePlacements)
- action ``plan_base_placements`` (bpo_interfaces/action/PlanBasePlacements): the same,
  with feedback per stage and NSGA-II generation, and cancellation
- subscription ``target_cloud`` (sensor_msgs/PointCloud2): the latest good one is kept
- publications, transient-local (a late subscriber gets the last plan):
  ``base_placements`` (geometry_msgs/PoseArray), ``placement_plan``
  (bpo_interfaces/msg/PlacementPlan), ``~/summary`` (std_msgs/String, YAML) and
  ``~/markers`` (visualization_msgs/MarkerArray, for RViz users)

One planning runs at a time (DEAP and the map's scratch state are per process), in a
process of its own started with the node (parameter ``planning_worker``: ``process``, or
``thread`` for a thread of the node's process); the service and action callbacks only
wait for it, so a request that arrives meanwhile is answered at once with error code BUSY
(:mod:`~bpo_ros.nodes.planner_worker`). A cancelled planning that does not stop within
a quarter of a second has its process ended and a fresh one started
(:mod:`~bpo_ros.nodes.planner_process`). A failed request publishes nothing and leaves the
last good plan in place. The last good plan is also kept in ``data_directory`` (written
atomically) and republished when the node starts again
(:mod:`~bpo_ros.nodes.planner_outputs`). SIGINT or SIGTERM cancel the planning, answer
the waiting callers with CANCELLED (goals are aborted) and end the node within about a
second (:func:`main`). A request's cloud, options and error codes:
:mod:`~bpo_ros.nodes.planner_requests`.
"""

from pathlib import Path
import sys
import threading
import traceback

from bpo_interfaces.action import PlanBasePlacements
from bpo_interfaces.msg import PlacementPlan
from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.core.config import planner_options, PLANNER_PARAMETERS
from bpo_ros.core.config import resolve_path
from bpo_ros.core.errors import BpoError, ConfigurationError, PlanningCancelled
from bpo_ros.core.errors import ReachabilityMapError, RobotDescriptionError
from bpo_ros.core.parameters import cache_root, data_directory
from bpo_ros.core.placements import validate_keep_out
from bpo_ros.core.robot import load_robot, robot_description_path
from bpo_ros.core.surface import check_cloud, load_cloud
from bpo_ros.nodes.conversions import placements_to_pose_array, plan_to_message
from bpo_ros.nodes.conversions import polygons_to_arrays, timings_to_messages
from bpo_ros.nodes.parameters import declare_table, refusing_on_error
from bpo_ros.nodes.planner_outputs import LastPlanStore, plan_markers, UnusableLastPlan
from bpo_ros.nodes.planner_process import load_arm_reach, PlanningJob
from bpo_ros.nodes.planner_requests import check_node_value, Codes, error_code, error_message
from bpo_ros.nodes.planner_requests import NoCloudError, points_in_planning_frame
from bpo_ros.nodes.planner_requests import request_options
from bpo_ros.nodes.planner_worker import PlanningWorker, ProcessPlanningWorker
from bpo_ros.nodes.planner_worker import SHUTDOWN_GRACE_S
from bpo_ros.nodes.shutdown import exit_now, init_with_stop_signals, spin_until
from geometry_msgs.msg import PoseArray
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header, String
from visualization_msgs.msg import MarkerArray
import yaml

#: Requests a service keeps queued before DDS drops the oldest (rclpy's default is 10):
#: a burst of callers must all get an answer, BUSY at least.
REQUEST_QUEUE_DEPTH = 256
#: Executor threads: one waits for the planning, the others answer everything else.
EXECUTOR_THREADS = 6


def default_data_directory() -> Path:
    """``$BPO_ROS_CACHE/planner_node`` (default ``~/.cache/bpo_ros/planner_node``)."""
    return cache_root() / 'planner_node'


def checked_data_directory(text: str) -> Path:
    """
    Resolve the ``data_directory`` parameter ('' for the default); it may not exist yet.

    Checked before anything starts, so that a wrong path stops the node at once.

    :raises ConfigurationError: it names something that is not a directory.
    """
    return data_directory(resolve_path(text) if text else default_data_directory(),
                          f'parameter data_directory = {text!r}:')


class PlannerNode(Node):
    """The ROS face of :func:`bpo_ros.core.pipeline.plan`."""

    def __init__(self, **kwargs):
        super().__init__('planner_node', **kwargs)
        self._values = self._declare_parameters()
        plan_directory = checked_data_directory(self._values['data_directory'])
        self._mode = self._values['planning_worker']
        sources = (self._values['robot_description'], self._values['reachability_map'],
                   self._values['query_threads'])
        if self._mode == 'process':
            # The process loads robot and map itself; the node keeps the robot only (its
            # footprint and hash), not a second copy of the map.
            self._worker = ProcessPlanningWorker(self.get_logger(), *sources)
            self._robot = load_robot(robot_description_path(sources[0]))
            facts = self._worker.facts
        else:
            arm_reach, map_path = load_arm_reach(*sources)
            self._worker = PlanningWorker(self.get_logger(), arm_reach)
            self._robot = arm_reach.robot
            facts = {'map_path': map_path, 'content_hash': arm_reach.content_hash,
                     'configurations': arm_reach.reachability_map.stored_configurations}
        self.get_logger().info(
            f'robot {self._robot.name}, reachability map {facts["map_path"]} '
            f'({facts["configurations"]} configurations), planning in a {self._mode}, '
            f'{self._values["query_threads"]} thread(s) per map query')
        self._last_plan = LastPlanStore(plan_directory, self._robot.description_hash,
                                        facts['content_hash'])
        self._cloud_lock = threading.Lock()
        self._latest_cloud = None
        self._tf_buffer = self._make_tf_buffer()

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        requests = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=REQUEST_QUEUE_DEPTH,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        self._placements_publisher = self.create_publisher(PoseArray, 'base_placements', latched)
        self._plan_publisher = self.create_publisher(PlacementPlan, 'placement_plan', latched)
        self._summary_publisher = self.create_publisher(String, '~/summary', latched)
        self._markers_publisher = self.create_publisher(MarkerArray, '~/markers', latched)
        self._republish_last_plan()
        self._cloud_subscription = self.create_subscription(
            PointCloud2, 'target_cloud', self._on_cloud, 1,
            callback_group=MutuallyExclusiveCallbackGroup())
        # Reentrant: while one callback waits for the planning, the others answer BUSY.
        requests_group = ReentrantCallbackGroup()
        self._service = self.create_service(
            ComputeBasePlacements, 'compute_base_placements', self._on_compute,
            qos_profile=requests, callback_group=requests_group)
        self._action_server = ActionServer(
            self, PlanBasePlacements, 'plan_base_placements', self._execute_plan,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda goal_handle: CancelResponse.ACCEPT,
            callback_group=requests_group, goal_service_qos_profile=requests,
            result_service_qos_profile=requests, cancel_service_qos_profile=requests)
        self.add_on_set_parameters_callback(
            refusing_on_error(self._on_set_parameters, self.get_logger()))
        self.get_logger().info('ready: service compute_base_placements, action '
                               'plan_base_placements')

    # -- parameters ------------------------------------------------------------------------

    def _declare_parameters(self) -> dict:
        values = declare_table(self, PLANNER_PARAMETERS, any_array_type=True)
        for name, value in values.items():
            check_node_value(name, value)
        planner_options(values)       # cross-field rules, e.g. min <= max placements
        return values

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        proposed = dict(self._values)
        try:
            for parameter in parameters:
                value = parameter.value
                if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
                    value = list(value)
                proposed[parameter.name] = PLANNER_PARAMETERS.check(parameter.name, value,
                                                                    'parameter')
                check_node_value(parameter.name, proposed[parameter.name])
            planner_options(proposed)
        except ConfigurationError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self._values = proposed
        return SetParametersResult(successful=True)

    # -- inputs ----------------------------------------------------------------------------

    def _make_tf_buffer(self):
        try:
            import tf2_ros
        except ImportError:
            return None
        buffer = tf2_ros.Buffer()
        self._tf_listener = tf2_ros.TransformListener(buffer, self)
        return buffer

    def _on_cloud(self, cloud: PointCloud2):
        try:
            points = check_cloud(self._points_in_planning_frame(cloud))
        except BpoError as error:
            self.get_logger().warn(f'target_cloud ignored, the last good cloud is kept: '
                                   f'{error_message(error)}')
            return
        with self._cloud_lock:
            self._latest_cloud = points
        self.get_logger().info(f'target_cloud: {len(points)} points kept')

    def _points_in_planning_frame(self, cloud: PointCloud2):
        return points_in_planning_frame(cloud, self._values['planning_frame'],
                                        self.get_clock(), self._tf_buffer, self.get_logger())

    def _request_cloud(self, request) -> np.ndarray:
        if request.cloud.width * request.cloud.height > 0 or len(request.cloud.data):
            return self._points_in_planning_frame(request.cloud)
        with self._cloud_lock:
            latest = self._latest_cloud
        if latest is not None:
            return latest
        if self._values['default_cloud']:
            return load_cloud(resolve_path(self._values['default_cloud']))
        raise NoCloudError('no cloud: the request has none, nothing was received on '
                           'target_cloud, and the default_cloud parameter is empty')

    # -- planning --------------------------------------------------------------------------

    def _job(self, request, values) -> PlanningJob:
        """Prepare one request's planning: its options, keep-out polygons and cloud."""
        options = request_options(request, values)
        keep_out = validate_keep_out(polygons_to_arrays(request.keep_out))
        return PlanningJob(self._request_cloud(request), options, int(request.seed), keep_out)

    def _answer(self, request, response, progress=None, cancelled=None) -> bool:
        """Fill ``response`` (service response or action result); True on success."""
        values = dict(self._values)      # the parameters as they are now, for this request
        result, error = self._worker.plan(lambda: self._job(request, values), progress,
                                          cancelled)
        stopping = self._worker.stopping
        if error is None and stopping.is_set():
            error = PlanningCancelled('planner_node is shutting down; the plan is not '
                                      'published')
        elif isinstance(error, PlanningCancelled) and stopping.is_set():
            error = PlanningCancelled(f'planner_node is shutting down; the planning was '
                                      f'cancelled ({error})')
        if error is None:
            try:
                self._fill(request, result, response)
            except Exception as failure:   # a conversion failure must not kill the node
                self.get_logger().error(f'plan conversion failed: {traceback.format_exc()}')
                error = failure
        if error is not None:
            response.error_code = error_code(error)
            response.error_msg = error_message(error)
            if response.error_code != Codes.INTERNAL_ERROR:
                self.get_logger().warn(f'request refused ({response.error_code}): '
                                       f'{response.error_msg}')
            return False
        return True

    def _fill(self, request, result, response):
        header = Header(frame_id=self._values['planning_frame'],
                        stamp=self.get_clock().now().to_msg())
        plan_message = plan_to_message(result.plan, result.discs, header, result.provenance)
        placements = placements_to_pose_array(result.plan, header)
        summary = String(data=yaml.safe_dump(result.summary(), sort_keys=False))
        markers = plan_markers(result, header, self._robot.footprint)
        if not request.omit_pareto_front:
            response.pareto_front = [plan_to_message(p, result.discs, header, None,
                                                     with_discs=False) for p in result.front]
        response.timings = timings_to_messages(result.timings)
        response.plan = plan_message
        response.placements = placements
        response.error_code = Codes.NONE
        response.error_msg = ''
        self._publish(plan_message, placements, summary, markers)
        self._save_last_plan({'placement_plan': plan_message, 'base_placements': placements,
                              'summary': summary, 'markers': markers})
        chosen = result.plan
        self.get_logger().info(
            f'plan: {len(chosen.placements)} placements, coverage {100 * chosen.coverage:.1f} '
            f'%, time {chosen.time_s:.0f} s, in {result.timings["total"]:.2f} s')

    def _publish(self, plan_message, placements, summary, markers):
        self._plan_publisher.publish(plan_message)
        self._placements_publisher.publish(placements)
        self._summary_publisher.publish(summary)
        self._markers_publisher.publish(markers)

    # -- the last good plan, kept over restarts --------------------------------------------

    def _save_last_plan(self, messages: dict):
        try:
            self._last_plan.save(messages)
        except OSError as error:
            self.get_logger().warn(f'the plan is published but not kept in '
                                   f'{self._last_plan.directory}: {error}')

    def _republish_last_plan(self):
        try:
            kept = self._last_plan.load()
        except UnusableLastPlan as reason:
            self.get_logger().warn(f'last plan {self._last_plan.path} not republished: '
                                   f'{reason}')
            return
        if kept is None:
            return
        messages, saved_at = kept
        self._publish(messages['placement_plan'], messages['base_placements'],
                      messages['summary'], messages['markers'])
        self.get_logger().info(f'last plan republished from {self._last_plan.path} (saved '
                               f'{saved_at})')

    # -- service and action ----------------------------------------------------------------

    def waiting_callers(self) -> int:
        """Service calls and goals being worked on now."""
        return self._worker.waiting_callers()

    def _on_compute(self, request, response):
        with self._worker.caller():
            if self._worker.refusal(response):
                return response
            try:
                self._answer(request, response)
            finally:
                self._worker.release()
            return response

    def _execute_plan(self, goal_handle):
        result = PlanBasePlacements.Result()
        with self._worker.caller():
            if self._worker.refusal(result):
                goal_handle.abort()
                return result
            try:
                def progress(stage, info):
                    goal_handle.publish_feedback(PlanBasePlacements.Feedback(
                        stage=stage, generation=int(info.get('generation', 0)),
                        generations=int(info.get('generations', 0)),
                        placements=int(info.get('placements', 0)),
                        best_coverage=float(info.get('best_coverage', 0.0)),
                        front_size=int(info.get('front_size', 0))))

                ok = self._answer(goal_handle.request, result, progress=progress,
                                  cancelled=lambda: goal_handle.is_cancel_requested)
            finally:
                self._worker.release()
            if ok:
                goal_handle.succeed()
            elif result.error_code == Codes.CANCELLED and goal_handle.is_cancel_requested:
                goal_handle.canceled()
            else:
                goal_handle.abort()
            return result

    # -- shutdown --------------------------------------------------------------------------

    def begin_shutdown(self):
        """Cancel the planning; waiting callers are answered CANCELLED, new ones too."""
        self._worker.begin_shutdown()

    def planning_alive(self) -> bool:
        """Tell whether a planning thread is still running (it ignored the cancel)."""
        return self._worker.planning_alive()

    def destroy_node(self):
        """End the planning process (if any), then destroy the node."""
        self._worker.close()
        super().destroy_node()


def main(args=None):
    """Run the node until SIGINT or SIGTERM; leave at once (see exit_now)."""
    exit_now(_run(args))


def _run(args) -> int:
    stop = init_with_stop_signals(args)
    try:
        node = PlannerNode()
    except (ReachabilityMapError, RobotDescriptionError, ConfigurationError) as error:
        hint = '. Build the default map with: build_reachability_map' if isinstance(
            error, ReachabilityMapError) and 'build_reachability_map' not in str(error) else ''
        rclpy.logging.get_logger('planner_node').fatal(f'cannot start: {error}{hint}')
        rclpy.try_shutdown()
        sys.exit(1)
    executor = MultiThreadedExecutor(num_threads=EXECUTOR_THREADS)
    executor.add_node(node)
    abandoned = False
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        node.get_logger().info('stopping: cancelling the planning, answering waiting callers')
        node.begin_shutdown()
        spin_until(executor, lambda: node.waiting_callers() == 0, SHUTDOWN_GRACE_S + 0.5)
        spin_until(executor, lambda: False, 0.2)      # let the last answers leave
        abandoned = node.planning_alive()
    except ExternalShutdownException:
        pass
    finally:
        executor.shutdown(timeout_sec=0.5)
        node.destroy_node()
        rclpy.try_shutdown()
    if abandoned:
        node.get_logger().warn('the planning was inside a step without a cancel check: '
                               'not waiting for it')
    return 0


if __name__ == '__main__':
    main()

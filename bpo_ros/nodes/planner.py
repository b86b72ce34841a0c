"""
planner_node: compute base placements over a service and an action; publish the plan.

Interfaces (names relative to the node's namespace):

- service ``compute_base_placements`` (bpo_interfaces/srv/ComputeBasePlacements)
- action ``plan_base_placements`` (bpo_interfaces/action/PlanBasePlacements): the same,
  with feedback per stage and NSGA-II generation, and cancellation
- subscription ``target_cloud`` (sensor_msgs/PointCloud2): the latest is kept
- publications, transient-local (a late subscriber gets the last plan):
  ``base_placements`` (geometry_msgs/PoseArray), ``placement_plan``
  (bpo_interfaces/msg/PlacementPlan), ``~/summary`` (std_msgs/String, YAML) and
  ``~/markers`` (visualization_msgs/MarkerArray, for RViz users)

One planning runs at a time (DEAP and the map's scratch state are per process); a request
that arrives meanwhile is answered at once with error code BUSY. A failed request
publishes nothing and leaves the last good plan in place.
"""

import ctypes
import ctypes.util
import sys
import threading
import traceback

from bpo_interfaces.action import PlanBasePlacements
from bpo_interfaces.msg import PlacementPlan
from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.core.config import check_value, defaults, planner_options, PLANNER_PARAMETERS
from bpo_ros.core.config import resolve_path
from bpo_ros.core.errors import BpoError, CloudError, ConfigurationError
from bpo_ros.core.errors import InfeasibleRequestError, InputError, NoFavouredPlacementError
from bpo_ros.core.errors import PlanningCancelled, ReachabilityMapError, RobotDescriptionError
from bpo_ros.core.pipeline import plan
from bpo_ros.core.reachability import default_map_path, ReachabilityMap
from bpo_ros.core.robot import load_robot, REFERENCE_ROBOT
from bpo_ros.core.surface import load_cloud
from bpo_ros.nodes.conversions import cloud_to_points, placements_to_pose_array
from bpo_ros.nodes.conversions import plan_to_message, polygons_to_arrays, timings_to_messages
from bpo_ros.nodes.conversions import yaw_pose
from geometry_msgs.msg import Point, PoseArray
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import ParameterType, SetParametersResult
import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import ColorRGBA, Header, String
from visualization_msgs.msg import Marker, MarkerArray
import yaml

Codes = ComputeBasePlacements.Response


class NoCloudError(BpoError):
    """No cloud in the request, none received, no default cloud."""


class TransformError(BpoError):
    """The cloud's frame cannot be brought into the planning frame."""


def error_code(error: BaseException) -> int:
    """Map an exception to the service's and action's error code (the one place)."""
    table = [(NoCloudError, Codes.NO_CLOUD), (CloudError, Codes.INVALID_CLOUD),
             (TransformError, Codes.TRANSFORM_FAILED),
             (NoFavouredPlacementError, Codes.NO_FAVOURED_PLACEMENT),
             (InfeasibleRequestError, Codes.INFEASIBLE), (PlanningCancelled, Codes.CANCELLED),
             (ConfigurationError, Codes.INVALID_REQUEST), (InputError, Codes.INVALID_REQUEST)]
    for kind, code in table:
        if isinstance(error, kind):
            return code
    return Codes.INTERNAL_ERROR


def _descriptor(spec) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    default = spec.default
    if isinstance(default, bool):
        descriptor.type = ParameterType.PARAMETER_BOOL
    elif isinstance(default, int):
        descriptor.type = ParameterType.PARAMETER_INTEGER
        if spec.low is not None:
            descriptor.integer_range = [IntegerRange(from_value=int(spec.low),
                                                     to_value=int(spec.high), step=0)]
    elif isinstance(default, float):
        descriptor.type = ParameterType.PARAMETER_DOUBLE
        if spec.low is not None:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    elif isinstance(default, list):
        descriptor.type = ParameterType.PARAMETER_DOUBLE_ARRAY
    else:
        descriptor.type = ParameterType.PARAMETER_STRING
        if spec.choices:
            descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return descriptor


class PlannerNode(Node):
    """The ROS face of :func:`bpo_ros.core.pipeline.plan`."""

    def __init__(self, **kwargs):
        super().__init__('planner_node', **kwargs)
        self._values = self._declare_parameters()
        self._robot = load_robot(resolve_path(self._values['robot_description'])
                                 if self._values['robot_description'] else REFERENCE_ROBOT)
        map_path = resolve_path(self._values['reachability_map']) \
            if self._values['reachability_map'] else default_map_path(self._robot)
        self._map = ReachabilityMap.load(map_path, self._robot)
        self.get_logger().info(
            f'robot {self._robot.name}, reachability map {map_path} '
            f'({self._map.metadata["stored_configurations"]} configurations)')
        self._busy = threading.Lock()
        self._cloud_lock = threading.Lock()
        self._latest_cloud = None
        self._tf_buffer = self._make_tf_buffer()

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self._placements_publisher = self.create_publisher(PoseArray, 'base_placements', latched)
        self._plan_publisher = self.create_publisher(PlacementPlan, 'placement_plan', latched)
        self._summary_publisher = self.create_publisher(String, '~/summary', latched)
        self._markers_publisher = self.create_publisher(MarkerArray, '~/markers', latched)
        self._cloud_subscription = self.create_subscription(
            PointCloud2, 'target_cloud', self._on_cloud, 1,
            callback_group=MutuallyExclusiveCallbackGroup())
        self._service = self.create_service(
            ComputeBasePlacements, 'compute_base_placements', self._on_compute,
            callback_group=MutuallyExclusiveCallbackGroup())
        self._action_server = ActionServer(
            self, PlanBasePlacements, 'plan_base_placements', self._execute_plan,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda goal_handle: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup())
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info('ready: service compute_base_placements, action '
                               'plan_base_placements')

    # -- parameters ------------------------------------------------------------------------

    def _declare_parameters(self) -> dict:
        values = defaults()
        for spec in PLANNER_PARAMETERS:
            descriptor = _descriptor(spec)
            if isinstance(spec.default, list):
                # An empty list says nothing of its type: declare the type, then read.
                parameter = self.declare_parameter(spec.name, rclpy.Parameter.Type.DOUBLE_ARRAY,
                                                   descriptor)
                value = parameter.value
                value = list(spec.default) if value is None else list(value)
            else:
                value = self.declare_parameter(spec.name, spec.default, descriptor).value
            values[spec.name] = check_value(spec.name, value, 'parameter')
        planner_options(values)       # cross-field rules, e.g. min <= max placements
        return values

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        proposed = dict(self._values)
        try:
            for parameter in parameters:
                value = parameter.value
                if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
                    value = list(value)
                proposed[parameter.name] = check_value(parameter.name, value, 'parameter')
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
            points = self._points_in_planning_frame(cloud)
        except BpoError as error:
            self.get_logger().warn(f'target_cloud ignored: {error}')
            return
        with self._cloud_lock:
            self._latest_cloud = points
        self.get_logger().info(f'target_cloud: {len(points)} points kept')

    def _points_in_planning_frame(self, cloud: PointCloud2) -> np.ndarray:
        points = cloud_to_points(cloud)
        frame = self._values['planning_frame']
        source = cloud.header.frame_id
        if source in ('', frame):
            return points
        if self._tf_buffer is None:
            raise TransformError(
                f'the cloud is in frame {source!r}, not the planning frame {frame!r}, and '
                'tf2_ros is not available to transform it: publish it in the planning frame')
        try:
            transform = self._tf_buffer.lookup_transform(
                frame, source, rclpy.time.Time(), timeout=rclpy.duration.Duration(seconds=0.5))
        except Exception as error:   # tf2 raises several unrelated exception types
            raise TransformError(f'no transform from {source!r} to {frame!r}: {error}') from None
        t, q = transform.transform.translation, transform.transform.rotation
        x, y, z, w = q.x, q.y, q.z, q.w
        rotation = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        return points @ rotation.T + [t.x, t.y, t.z]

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

    def _request_options(self, request):
        values = dict(self._values)
        if request.min_placements:
            values['planning.min_placements'] = int(request.min_placements)
        if request.max_placements:
            values['planning.max_placements'] = int(request.max_placements)
        if request.selection_policy:
            values['planning.selection_policy'] = request.selection_policy
        if request.target_coverage:
            values['planning.target_coverage'] = float(request.target_coverage)
        if request.skip_fine_tuning:
            values['planning.fine_tune'] = False
        try:
            return planner_options(values)
        except ConfigurationError as error:
            raise ConfigurationError(str(error).replace('parameter: ', 'request: ')) from None

    # -- planning --------------------------------------------------------------------------

    def _plan(self, request, response, progress=None, cancelled=None):
        """Fill ``response`` (service response or action result); True on success."""
        try:
            options = self._request_options(request)
            points = self._request_cloud(request)
            keep_out = polygons_to_arrays(request.keep_out)
            result = plan(points, self._robot, self._map, options, seed=int(request.seed),
                          keep_out=keep_out, progress=progress, cancelled=cancelled)
        except Exception as error:  # every failure becomes an error code; the node serves on
            response.error_code = error_code(error)
            response.error_msg = str(error) or type(error).__name__
            if response.error_code == Codes.INTERNAL_ERROR:
                self.get_logger().error(f'planning failed: {traceback.format_exc()}')
            else:
                self.get_logger().warn(f'request refused ({response.error_code}): '
                                       f'{response.error_msg}')
            return False
        header = Header(frame_id=self._values['planning_frame'],
                        stamp=self.get_clock().now().to_msg())
        response.error_code = Codes.NONE
        response.error_msg = ''
        response.plan = plan_to_message(result.plan, result.discs, header, result.provenance)
        response.pareto_front = [plan_to_message(p, result.discs, header, None,
                                                 with_discs=False) for p in result.front]
        response.placements = placements_to_pose_array(result.plan, header)
        response.timings = timings_to_messages(result.timings)
        self._publish(result, response, header)
        return True

    def _publish(self, result, response, header):
        self._plan_publisher.publish(response.plan)
        self._placements_publisher.publish(response.placements)
        summary_yaml = yaml.safe_dump(result.summary(), sort_keys=False)
        self._summary_publisher.publish(String(data=summary_yaml))
        self._markers_publisher.publish(_markers(result, header, self._robot.footprint))
        summary = result.plan
        self.get_logger().info(
            f'plan: {len(summary.placements)} placements, coverage {100 * summary.coverage:.1f} '
            f'%, time {summary.time_s:.0f} s, in {result.timings["total"]:.2f} s')

    def _on_compute(self, request, response):
        if not self._busy.acquire(blocking=False):
            response.error_code = Codes.BUSY
            response.error_msg = 'another planning is running; try again when it is done'
            return response
        try:
            self._plan(request, response)
        finally:
            self._busy.release()
            _release_freed_memory()
        return response

    def _execute_plan(self, goal_handle):
        result = PlanBasePlacements.Result()
        if not self._busy.acquire(blocking=False):
            result.error_code = Codes.BUSY
            result.error_msg = 'another planning is running; try again when it is done'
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

            ok = self._plan(goal_handle.request, result, progress=progress,
                            cancelled=lambda: goal_handle.is_cancel_requested)
        finally:
            self._busy.release()
            _release_freed_memory()
        if ok:
            goal_handle.succeed()
        elif result.error_code == Codes.CANCELLED:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return result


_LIBC = ctypes.CDLL(ctypes.util.find_library('c')) if ctypes.util.find_library('c') else None


def _release_freed_memory():
    """
    Hand freed heap pages back to the system after a planning (glibc ``malloc_trim``).

    A planning allocates and frees a few hundred MB of numpy arrays; without this, the
    node's resident size steps up now and then and stays there on a long-running robot.
    """
    if _LIBC is not None and hasattr(_LIBC, 'malloc_trim'):
        _LIBC.malloc_trim(0)


def _markers(result, header, footprint: np.ndarray) -> MarkerArray:
    """Discs coloured by placement and robot footprints, for users with RViz."""
    palette = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
               (0.58, 0.4, 0.74), (0.55, 0.34, 0.29)]
    markers = MarkerArray(markers=[Marker(header=header, action=Marker.DELETEALL)])
    discs = result.discs
    for k, placement in enumerate(result.plan.placements):
        r, g, b = palette[k % len(palette)]
        spheres = Marker(header=header, ns='discs', id=k, type=Marker.SPHERE_LIST,
                         action=Marker.ADD, color=ColorRGBA(r=r, g=g, b=b, a=0.8))
        spheres.pose.orientation.w = 1.0
        spheres.scale.x = spheres.scale.y = spheres.scale.z = float(2 * discs.radii[0])
        spheres.points = [Point(x=float(c[0]), y=float(c[1]), z=float(c[2]))
                          for c in discs.centres[placement.disc_indices]]
        outline = Marker(header=header, ns='footprints', id=k, type=Marker.LINE_STRIP,
                         action=Marker.ADD, color=ColorRGBA(r=r, g=g, b=b, a=1.0))
        outline.pose = yaw_pose(*placement.pose)
        outline.scale.x = 0.02
        outline.points = [Point(x=float(x), y=float(y), z=0.0)
                          for x, y in np.vstack([footprint, footprint[:1]])]
        markers.markers.extend([spheres, outline])
    return markers


def main(args=None):
    rclpy.init(args=args)
    try:
        node = PlannerNode()
    except (ReachabilityMapError, RobotDescriptionError, ConfigurationError) as error:
        rclpy.logging.get_logger('planner_node').fatal(
            f'cannot start: {error}. Build the default map with: build_reachability_map')
        rclpy.try_shutdown()
        sys.exit(1)
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()

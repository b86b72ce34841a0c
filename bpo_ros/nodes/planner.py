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
thread of its own; the service and action callbacks only wait for it, so a request that
arrives meanwhile is answered at once with error code BUSY. A failed request publishes
nothing and leaves the last good plan in place. The last good plan is also kept in
``data_directory`` (written atomically) and republished when the node starts again.
SIGINT or SIGTERM cancel the planning, answer the waiting callers with CANCELLED (goals
are aborted) and end the node within about a second.

A cloud's stamp matters only when its frame is not the planning frame: it is then
transformed with tf2 as it was at that stamp (0 = the latest transform), and a stamp more
than :data:`FUTURE_STAMP_TOLERANCE_S` ahead of the node's clock is refused
(``INVALID_CLOUD``, naming the stamp and the clock): no transform exists yet for it, and a
sensor clock that far ahead is a clock problem (``use_sim_time`` on one side only) the
caller must see. A cloud in the planning frame needs no transform: a fixture does not
move, so its stamp, future or not, changes nothing (a warning is logged).
"""

import ctypes
import ctypes.util
import json
import os
from pathlib import Path
import re
import signal
import sys
import tempfile
import threading
import time
import traceback

from bpo_interfaces.action import PlanBasePlacements
from bpo_interfaces.msg import PlacementPlan
from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.core.config import planner_options, PLANNER_PARAMETERS, reachability_map_path
from bpo_ros.core.config import resolve_path
from bpo_ros.core.errors import BpoError, CloudError, ConfigurationError
from bpo_ros.core.errors import InfeasibleRequestError, InputError, NoFavouredPlacementError
from bpo_ros.core.errors import PlanningCancelled, ReachabilityMapError, RobotDescriptionError
from bpo_ros.core.parameters import cache_root
from bpo_ros.core.pipeline import plan
from bpo_ros.core.placements import validate_keep_out
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.robot import load_robot, REFERENCE_ROBOT
from bpo_ros.core.surface import check_cloud, load_cloud
from bpo_ros.nodes.conversions import cloud_to_points, placements_to_pose_array
from bpo_ros.nodes.conversions import plan_to_message, polygons_to_arrays, timings_to_messages
from bpo_ros.nodes.conversions import yaw_pose
from bpo_ros.nodes.parameters import declare_table
from geometry_msgs.msg import Point, PoseArray
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import ColorRGBA, Header, String
from visualization_msgs.msg import Marker, MarkerArray
import yaml

Codes = ComputeBasePlacements.Response

#: Requests a service keeps queued before DDS drops the oldest (rclpy's default is 10):
#: a burst of callers must all get an answer, BUSY at least.
REQUEST_QUEUE_DEPTH = 256
#: Executor threads: one waits for the planning, the others answer everything else.
EXECUTOR_THREADS = 6
#: After SIGINT/SIGTERM, how long the planning may take to notice the cancel [s].
SHUTDOWN_GRACE_S = 0.5
#: The file in ``data_directory`` that holds the last good plan.
LAST_PLAN_FILE = 'last_plan.npz'
LAST_PLAN_FORMAT = 1
#: How far a cloud's stamp may be ahead of the node's clock when it must be transformed [s]
#: (clocks synchronised by NTP or chrony agree within milliseconds).
FUTURE_STAMP_TOLERANCE_S = 1.0

_ESCAPES = re.compile(r'\x1b\[[0-9;?]*[ -/]*[@-~]|\x1b.|[\x00-\x08\x0b-\x1f\x7f]')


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


def error_message(error: BaseException) -> str:
    """
    Say what went wrong, in plain text: no terminal escapes, no library internals.

    The core's own errors are worded for users; anything else is an internal error whose
    text (open3d's, numpy's) would not help a caller, so it is named by type only.
    """
    if isinstance(error, BpoError):
        text = str(error) or type(error).__name__
    else:
        text = f'internal error ({type(error).__name__}); the node log has the details'
    text = _ESCAPES.sub('', text)
    return text if len(text) <= 2000 else text[:2000] + '...'


def check_node_value(name: str, value) -> None:
    """
    Check the node-level parameters the planning core does not read.

    :raises ConfigurationError: naming the parameter, its value and what was expected.
    """
    if name == 'planning_frame' and (
            not value or value.startswith('/') or not value.isprintable() or
            any(c.isspace() for c in value)):
        raise ConfigurationError(
            f'parameter: planning_frame = {value!r}; expected a frame id such as "map" '
            '(not empty, no leading /, no spaces)')


def default_data_directory() -> Path:
    """``$BPO_ROS_CACHE/planner_node`` (default ``~/.cache/bpo_ros/planner_node``)."""
    return cache_root() / 'planner_node'


class PlannerNode(Node):
    """The ROS face of :func:`bpo_ros.core.pipeline.plan`."""

    def __init__(self, **kwargs):
        super().__init__('planner_node', **kwargs)
        self._values = self._declare_parameters()
        self._robot = load_robot(resolve_path(self._values['robot_description'])
                                 if self._values['robot_description'] else REFERENCE_ROBOT)
        map_path = reachability_map_path(self._values['reachability_map'], self._robot)
        self._map = ReachabilityMap.load(map_path, self._robot)
        self.get_logger().info(
            f'robot {self._robot.name}, reachability map {map_path} '
            f'({self._map.stored_configurations} configurations)')
        self._data_directory = (resolve_path(self._values['data_directory'])
                                if self._values['data_directory']
                                else default_data_directory()).resolve()
        self._busy = threading.Lock()
        self._stopping = threading.Event()
        self._waiting = 0
        self._waiting_lock = threading.Lock()
        self._planning_thread = None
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
        self.add_on_set_parameters_callback(self._on_set_parameters)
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

    def _points_in_planning_frame(self, cloud: PointCloud2) -> np.ndarray:
        points = cloud_to_points(cloud)
        if len(points) > 1 and not np.ptp(points, axis=0).any():
            # Outlier removal would drop them all and blame itself: say what is wrong.
            where = ', '.join(f'{v:.6g}' for v in points[0])
            raise CloudError(f'all {len(points)} points are at ({where}); expected the points '
                             'of a surface')
        frame = self._values['planning_frame']
        source = cloud.header.frame_id
        # In nanoseconds by hand: rclpy's Time refuses a negative sec field.
        stamp_ns = cloud.header.stamp.sec * 1_000_000_000 + cloud.header.stamp.nanosec
        now_ns = self.get_clock().now().nanoseconds
        ahead = (stamp_ns - now_ns) * 1e-9
        if source in ('', frame):
            if stamp_ns and ahead > FUTURE_STAMP_TOLERANCE_S:
                self.get_logger().warn(
                    f'the cloud is stamped {ahead:.1f} s ahead of the node clock; it is '
                    f'in the planning frame {frame!r}, so no transform is needed and it is '
                    'used as it is')
            return points
        if stamp_ns < 0:
            raise CloudError(f'the cloud in frame {source!r} has a negative stamp '
                             f'({cloud.header.stamp.sec} s); expected a time to look the '
                             f'transform to {frame!r} up at, or 0 for the latest')
        if stamp_ns and ahead > FUTURE_STAMP_TOLERANCE_S:
            raise CloudError(
                f'the cloud in frame {source!r} is stamped {stamp_ns * 1e-9:.3f} s, '
                f'{ahead:.3f} s ahead of the node clock ({now_ns * 1e-9:.3f} s); expected '
                f'at most {FUTURE_STAMP_TOLERANCE_S:g} s ahead: no transform to {frame!r} '
                'exists for that time (do the sensor and this node use the same clock, '
                'use_sim_time?)')
        if self._tf_buffer is None:
            raise TransformError(
                f'the cloud is in frame {source!r}, not the planning frame {frame!r}, and '
                'tf2_ros is not available to transform it: publish it in the planning frame')
        try:
            # At the cloud's stamp (a sensor on a moving robot); stamp 0 = the latest.
            transform = self._tf_buffer.lookup_transform(
                frame, source, rclpy.time.Time(nanoseconds=stamp_ns),
                timeout=rclpy.duration.Duration(seconds=0.5))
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

    def _request_options(self, request, values: dict):
        values = dict(values)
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

    def _compute(self, request, values, progress, cancelled):
        """Run the core planning for one request (in the planning thread)."""
        options = self._request_options(request, values)
        keep_out = validate_keep_out(polygons_to_arrays(request.keep_out))
        points = self._request_cloud(request)
        return plan(points, self._robot, self._map, options, seed=int(request.seed),
                    keep_out=keep_out, progress=progress, cancelled=cancelled)

    def _run_planning(self, request, progress=None, cancelled=None):
        """
        Plan in a thread of its own and wait for it, or for the node to shut down.

        :returns: (result, None) or (None, the exception).
        """
        values = dict(self._values)      # the parameters as they are now, for this request
        outcome = {}
        done = threading.Event()

        def stop():
            return self._stopping.is_set() or (cancelled is not None and cancelled())

        def report(stage, info):
            if progress is not None and not self._stopping.is_set():
                progress(stage, info)

        def work():
            try:
                outcome['result'] = self._compute(request, values, report, stop)
            except BaseException as error:   # handed to the waiting callback, which names it
                outcome['error'] = error
                outcome['trace'] = traceback.format_exc()
            finally:
                done.set()

        self._planning_thread = threading.Thread(target=work, name='planning', daemon=True)
        self._planning_thread.start()
        while not done.wait(0.05):
            if self._stopping.is_set() and not done.wait(SHUTDOWN_GRACE_S):
                return None, PlanningCancelled('planner_node is shutting down; the planning '
                                               'was cancelled')
        if 'error' in outcome:
            if error_code(outcome['error']) == Codes.INTERNAL_ERROR:
                self.get_logger().error(f'planning failed: {outcome["trace"]}')
            return None, outcome['error']
        return outcome['result'], None

    def _answer(self, request, response, progress=None, cancelled=None) -> bool:
        """Fill ``response`` (service response or action result); True on success."""
        result, error = self._run_planning(request, progress, cancelled)
        if error is None and self._stopping.is_set():
            error = PlanningCancelled('planner_node is shutting down; the plan is not '
                                      'published')
        elif isinstance(error, PlanningCancelled) and self._stopping.is_set():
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
        markers = _markers(result, header, self._robot.footprint)
        if not request.omit_pareto_front:
            response.pareto_front = [plan_to_message(p, result.discs, header, None,
                                                     with_discs=False) for p in result.front]
        response.timings = timings_to_messages(result.timings)
        response.plan = plan_message
        response.placements = placements
        response.error_code = Codes.NONE
        response.error_msg = ''
        self._publish(plan_message, placements, summary, markers)
        self._save_last_plan(plan_message, placements, summary, markers)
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

    def _save_last_plan(self, plan_message, placements, summary, markers):
        """Write the published messages to data_directory atomically (temp file + rename)."""
        directory = self._data_directory
        temporary = None
        try:
            directory.mkdir(parents=True, exist_ok=True)
            header = {'format': LAST_PLAN_FORMAT, 'robot_hash': self._robot.description_hash,
                      'reachability_map_hash': self._map.content_hash,
                      'saved_at': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}
            arrays = {'header': json.dumps(header).encode()}
            for name, message in (('placement_plan', plan_message),
                                  ('base_placements', placements), ('summary', summary),
                                  ('markers', markers)):
                arrays[name] = serialize_message(message)
            descriptor, temporary = tempfile.mkstemp(dir=directory, prefix='.last_plan.',
                                                     suffix='.partial')
            with os.fdopen(descriptor, 'wb') as stream:
                np.savez(stream, **{k: np.frombuffer(v, dtype=np.uint8)
                                    for k, v in arrays.items()})
                stream.flush()
                os.fsync(stream.fileno())
            os.replace(temporary, directory / LAST_PLAN_FILE)
            temporary = None
        except OSError as error:
            self.get_logger().warn(f'the plan is published but not kept in {directory}: '
                                   f'{error}')
        finally:
            if temporary is not None:
                Path(temporary).unlink(missing_ok=True)

    def _republish_last_plan(self):
        path = self._data_directory / LAST_PLAN_FILE
        if not path.is_file():
            return
        kinds = {'placement_plan': PlacementPlan, 'base_placements': PoseArray,
                 'summary': String, 'markers': MarkerArray}
        try:
            with np.load(path, allow_pickle=False) as archive:
                header = json.loads(archive['header'].tobytes().decode())
                messages = {name: deserialize_message(archive[name].tobytes(), kind)
                            for name, kind in kinds.items()}
        except Exception as error:   # a damaged file is reported and ignored, never fatal
            self.get_logger().warn(f'last plan {path} not republished: unreadable '
                                   f'({type(error).__name__})')
            return
        if header.get('robot_hash') != self._robot.description_hash or \
                header.get('reachability_map_hash') != self._map.content_hash:
            self.get_logger().warn(f'last plan {path} not republished: it was made for '
                                   'another robot description or reachability map')
            return
        self._publish(*(messages[name] for name in kinds))
        self.get_logger().info(f'last plan republished from {path} (saved '
                               f'{header.get("saved_at")})')

    # -- service and action ----------------------------------------------------------------

    def _enter(self):
        with self._waiting_lock:
            self._waiting += 1

    def _leave(self):
        with self._waiting_lock:
            self._waiting -= 1

    def waiting_callers(self) -> int:
        """Service calls and goals being worked on now."""
        with self._waiting_lock:
            return self._waiting

    def _refusal(self, response) -> bool:
        """Answer at once when shutting down or busy; True if answered."""
        if self._stopping.is_set():
            response.error_code = Codes.CANCELLED
            response.error_msg = 'planner_node is shutting down'
            return True
        if not self._busy.acquire(blocking=False):
            response.error_code = Codes.BUSY
            response.error_msg = 'another planning is running; try again when it is done'
            return True
        return False

    def _on_compute(self, request, response):
        self._enter()
        try:
            if self._refusal(response):
                return response
            try:
                self._answer(request, response)
            finally:
                self._busy.release()
                _release_freed_memory()
            return response
        finally:
            self._leave()

    def _execute_plan(self, goal_handle):
        result = PlanBasePlacements.Result()
        self._enter()
        try:
            if self._refusal(result):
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
                self._busy.release()
                _release_freed_memory()
            if ok:
                goal_handle.succeed()
            elif result.error_code == Codes.CANCELLED and goal_handle.is_cancel_requested:
                goal_handle.canceled()
            else:
                goal_handle.abort()
            return result
        finally:
            self._leave()

    # -- shutdown --------------------------------------------------------------------------

    def begin_shutdown(self):
        """Cancel the planning; waiting callers are answered CANCELLED, new ones too."""
        self._stopping.set()

    def planning_alive(self) -> bool:
        """Tell whether a planning thread is still running (it ignored the cancel)."""
        thread = self._planning_thread
        return thread is not None and thread.is_alive()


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


def _spin_until(executor, done, timeout_s: float):
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)


def main(args=None):
    # Our own SIGINT/SIGTERM handlers: rclpy's would shut the context down at once, and
    # the waiting callers could no longer be answered.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: stop.set())
    try:
        node = PlannerNode()
    except (ReachabilityMapError, RobotDescriptionError, ConfigurationError) as error:
        rclpy.logging.get_logger('planner_node').fatal(
            f'cannot start: {error}. Build the default map with: build_reachability_map')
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
        _spin_until(executor, lambda: node.waiting_callers() == 0, SHUTDOWN_GRACE_S + 0.5)
        _spin_until(executor, lambda: False, 0.2)      # let the last answers leave
        abandoned = node.planning_alive()
    except ExternalShutdownException:
        pass
    finally:
        executor.shutdown(timeout_sec=0.5)
        node.destroy_node()
        rclpy.try_shutdown()
    if abandoned:
        # The planning is inside a step that does not check for a cancel: do not wait.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)


if __name__ == '__main__':
    main()

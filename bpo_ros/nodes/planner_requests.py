"""
planner_node's requests: their cloud in the planning frame, their options, error codes.

A request's fields override the node's parameters (:func:`request_options`); its cloud
(or the latest on ``target_cloud``) is brought into the planning frame
(:func:`points_in_planning_frame`). Every failure is one of the core's typed errors or
:class:`NoCloudError` / :class:`TransformError`, and :func:`error_code` maps it to the
service's and action's error code, :func:`error_message` to the text the caller gets.

A cloud's stamp matters only when its frame is not the planning frame: it is then
transformed with tf2 as it was at that stamp (0 = the latest transform), and a stamp more
than :data:`FUTURE_STAMP_TOLERANCE_S` ahead of the node's clock is refused
(``INVALID_CLOUD``, naming the stamp and the clock): no transform exists yet for it, and a
sensor clock that far ahead is a clock problem (``use_sim_time`` on one side only) the
caller must see. A cloud in the planning frame needs no transform: a fixture does not
move, so its stamp, future or not, changes nothing (a warning is logged).
"""

import re

from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.core.config import planner_options
from bpo_ros.core.errors import BpoError, CloudError, ConfigurationError
from bpo_ros.core.errors import InfeasibleRequestError, InputError, NoFavouredPlacementError
from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.nodes.conversions import cloud_to_points
import numpy as np
import rclpy
import rclpy.duration
import rclpy.time

Codes = ComputeBasePlacements.Response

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


def request_options(request, values: dict):
    """Return the planner options of the node's parameter ``values`` with the request's own."""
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


def points_in_planning_frame(cloud, frame: str, clock, tf_buffer, logger) -> np.ndarray:
    """
    Return the cloud's points in the planning ``frame``, transformed with tf2 if need be.

    :param clock: the node's clock, against which the stamp is checked (read after the
        conversion, which takes seconds for millions of points).
    :param tf_buffer: a ``tf2_ros.Buffer``, or None where tf2_ros is not importable.
    :raises CloudError: all points in one place, a negative or future stamp.
    :raises TransformError: no tf2, or no transform from the cloud's frame.
    """
    points = cloud_to_points(cloud)
    if len(points) > 1 and not np.ptp(points, axis=0).any():
        # Outlier removal would drop them all and blame itself: say what is wrong.
        where = ', '.join(f'{v:.6g}' for v in points[0])
        raise CloudError(f'all {len(points)} points are at ({where}); expected the points '
                         'of a surface')
    source = cloud.header.frame_id
    # In nanoseconds by hand: rclpy's Time refuses a negative sec field.
    stamp_ns = cloud.header.stamp.sec * 1_000_000_000 + cloud.header.stamp.nanosec
    now_ns = clock.now().nanoseconds
    ahead = (stamp_ns - now_ns) * 1e-9
    if source in ('', frame):
        if stamp_ns and ahead > FUTURE_STAMP_TOLERANCE_S:
            logger.warn(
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
    if tf_buffer is None:
        raise TransformError(
            f'the cloud is in frame {source!r}, not the planning frame {frame!r}, and '
            'tf2_ros is not available to transform it: publish it in the planning frame')
    try:
        # At the cloud's stamp (a sensor on a moving robot); stamp 0 = the latest.
        transform = tf_buffer.lookup_transform(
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

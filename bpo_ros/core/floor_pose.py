"""
Poses on the floor, (x [m], y [m], yaw [rad]), and a base's motion between them.

Wrapping, composing, inverting and checking them, and a base's motion along the arc of a
constant twist within its limits. The pose controller (:mod:`~bpo_ros.core.base_control`),
the simulated base (:mod:`~bpo_ros.core.simulation`), localisation anchoring and the local
base search share them; placement positions go through the core's one planar transform
of base-frame points, :func:`~bpo_ros.core.floor_polygons.transform_polygon`.
"""

import math

from bpo_ros.core.errors import InputError
from bpo_ros.core.floor_polygons import transform_polygon
import numpy as np


def wrap_angle(angle_rad: float) -> float:
    """Return an angle wrapped into [-pi, pi) [rad]."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def arc(pose, v_mps: float, w_radps: float, dt_s: float) -> tuple[float, float, float]:
    """
    Move a pose along the exact arc of a constant twist for ``dt_s``.

    The chord of the arc has length ``2 (v / w) sin(w dt / 2) = v dt sinc(w dt / 2)`` and
    points along the mean heading.
    """
    x, y, yaw = pose
    turn = w_radps * dt_s
    half = 0.5 * turn
    sinc = math.sin(half) / half if half != 0.0 else 1.0
    chord = v_mps * dt_s * sinc
    heading = yaw + half
    return x + chord * math.cos(heading), y + chord * math.sin(heading), wrap_angle(yaw + turn)


def limited(target: float, previous: float, max_change: float, max_abs: float) -> float:
    """Return ``target`` within ``±max_abs`` and within ``max_change`` of ``previous``."""
    target = min(max(target, -max_abs), max_abs)
    return min(max(target, previous - max_change), previous + max_change)


def limited_twist(target, previous, limits, dt_s: float) -> tuple[float, float]:
    """
    Return the twist (v [m/s], w [rad/s]) nearest ``target`` within a base's limits.

    :param limits: ``max_linear_speed_mps``, ``max_angular_speed_radps`` and the two
        accelerations (``max_linear_acceleration_mps2``, ``max_angular_acceleration_radps2``)
        that bound the change from ``previous`` over ``dt_s`` [s].
    """
    return (limited(target[0], previous[0], limits.max_linear_acceleration_mps2 * dt_s,
                    limits.max_linear_speed_mps),
            limited(target[1], previous[1], limits.max_angular_acceleration_radps2 * dt_s,
                    limits.max_angular_speed_radps))


def compose_floor_poses(a_T_b, b_T_c) -> np.ndarray:
    """
    Return the floor pose a_T_c = a_T_b ∘ b_T_c, each (x [m], y [m], yaw [rad]).

    The position is b_T_c's placed at a_T_b by the core's one planar transform
    (:func:`~bpo_ros.core.floor_polygons.transform_polygon`).
    """
    a_T_b, b_T_c = np.asarray(a_T_b, dtype=float), np.asarray(b_T_c, dtype=float)
    x, y = transform_polygon(b_T_c[None, :2], a_T_b[None])[0, 0]
    return np.array([x, y, wrap_angle(a_T_b[2] + b_T_c[2])])


def invert_floor_pose(a_T_b) -> np.ndarray:
    """Return b_T_a for a floor pose a_T_b (x [m], y [m], yaw [rad])."""
    c, s = math.cos(a_T_b[2]), math.sin(a_T_b[2])
    return np.array([-c * a_T_b[0] - s * a_T_b[1], s * a_T_b[0] - c * a_T_b[1], -a_T_b[2]])


def checked_floor_pose(value, what: str) -> tuple[float, float, float]:
    """Return ``value`` as three finite floats; InputError naming ``what`` otherwise."""
    try:
        x, y, yaw = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(f'{what} = {value!r}; expected (x [m], y [m], yaw [rad])') from None
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise InputError(f'{what} = {value!r}; expected finite numbers')
    return x, y, yaw

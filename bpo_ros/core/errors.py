"""
Exceptions of the planning core.

Each names what was wrong, the value and what was expected. Nodes map them to the
error codes of their services and actions in one place.
"""

import math

import numpy as np


class BpoError(Exception):
    """Base of every error the core raises on purpose."""


class ConfigurationError(BpoError, ValueError):
    """An option or a configuration file is out of range, of the wrong type or missing."""


class RobotDescriptionError(BpoError, ValueError):
    """A robot description (URDF or robot.yaml) cannot be used."""


class ReachabilityMapError(BpoError, ValueError):
    """A reachability map file is missing, corrupt, or made for another robot or format."""


class InputError(BpoError, ValueError):
    """Query or planning input (poses, discs, clouds) is malformed: NaN, wrong shape, ..."""


class CloudError(InputError):
    """The point cloud cannot be made into a surface: empty, NaN only, degenerate, ..."""


class NoFavouredPlacementError(InputError):
    """No candidate placement is collision-free and within reach of the surface."""


class InfeasibleRequestError(InputError):
    """The request cannot be met, e.g. more placements than there are favoured placements."""


class PlanningCancelled(BpoError):
    """The caller asked the planning to stop."""


def check_cancelled(cancelled, where: str) -> None:
    """
    Raise :class:`PlanningCancelled` if ``cancelled()`` says so (None: never).

    Long stages call it between blocks of work, so a cancel is answered within a block
    (a fraction of a second), not at the end of the stage.
    """
    if cancelled is not None and cancelled():
        raise PlanningCancelled(f'cancelled during {where}')


class InvalidPlanError(InputError):
    """A plan handed to the execution cannot be executed as it is (named in the message)."""


class RobotMismatchError(InvalidPlanError):
    """The plan was made for another robot description."""


class PlacementCollisionError(InvalidPlanError):
    """A placement's footprint enters a keep-out polygon."""


class UnknownJointsError(InvalidPlanError):
    """A controller names joints the robot does not have, or joint states lack some."""


class ExecutionFault(BpoError):
    """The robot did not do what it was told while executing a plan."""


class DriveFailed(ExecutionFault):
    """The base did not reach a placement in time."""


class ArmFailed(ExecutionFault):
    """The arm or lift left its trajectory beyond the path tolerance."""


class RelocalizationFailed(ExecutionFault):
    """No fresh, certain enough localisation fix arrived in time."""


class OdometryTimeout(ExecutionFault):
    """Odometry stopped arriving while the base was driven."""


class JointStatesTimeout(ExecutionFault):
    """Joint states stopped arriving (or never came) while the arm or lift moved."""


class ControllerTimeout(ExecutionFault):
    """A joint trajectory was not finished within its goal-time bound."""


class ExecutionCancelled(BpoError):
    """The caller asked the execution to stop."""


def check_number(name: str, value, low: float, high: float, whole: bool = False,
                 prefix: str = '') -> None:
    """
    Refuse a setting that is not a finite number in [low, high] (whole if asked).

    :raises ConfigurationError: naming the setting, its value and the range.
    """
    kind = 'a whole number' if whole else 'a number'
    if isinstance(value, bool) or not isinstance(value, int if whole else (int, float)) or \
            not math.isfinite(value) or not low <= value <= high:
        raise ConfigurationError(f'{prefix}{name} = {value!r}; expected {kind} in '
                                 f'[{low}, {high}]')


def finite_array(name: str, value, shape: tuple) -> np.ndarray:
    """
    Return ``value`` as a float array of ``shape`` (None: any length) with finite values.

    :raises InputError: naming the input, the shape found or the first non-finite value.
    """
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f'{name} must be numbers; got {type(value).__name__}') from None
    if array.ndim != len(shape) or any(s is not None and a != s
                                       for a, s in zip(array.shape, shape)):
        expected = ' x '.join('N' if s is None else str(s) for s in shape)
        raise InputError(f'{name} has shape {array.shape}; expected {expected}')
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        raise InputError(f'{name} has a non-finite value {array[tuple(bad)]} at index '
                         f'{tuple(int(i) for i in bad)}')
    return array

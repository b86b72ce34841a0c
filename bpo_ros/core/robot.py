"""
The robot description: a URDF plus a ``robot.yaml`` that says which parts play which role.

The URDF gives kinematics (pinocchio) and collision geometry (coal primitives); the YAML
names the base, arm mount, tool and lift, the arm joints, the floor footprint and the
speeds of the paper's time objective. Another robot is another pair of files.
"""

from dataclasses import dataclass
import hashlib
from pathlib import Path

from bpo_ros.core.errors import RobotDescriptionError
import numpy as np
import pinocchio as pin
import yaml

REFERENCE_ROBOT = Path(__file__).resolve().parent.parent / 'robots' / 'reference' / 'robot.yaml'


@dataclass(frozen=True, eq=False)
class Robot:
    """
    A mobile manipulator: base on the floor, optional prismatic lift, serial arm, tool.

    ``model`` and ``collision_model`` are the pinocchio descriptions of the whole robot
    with a fixed root at ``base_link``; the base's own motion on the floor (x, y, yaw) is
    not part of them. ``collision_model`` holds every self-collision pair worth checking.
    """

    name: str
    description_path: Path
    urdf_path: Path
    model: pin.Model
    collision_model: pin.GeometryModel
    base_link: str
    arm_mount_link: str
    tool_link: str
    #: Unit approach direction of the tool, in the tool frame.
    approach_axis: np.ndarray
    lift_joint: str | None
    #: Lowest and highest lift position [m]; (0, 0) without a lift.
    lift_limits_m: tuple[float, float]
    arm_joints: tuple[str, ...]
    #: Lower and upper limit of each arm joint, shape (n, 2) [rad].
    arm_joint_limits: np.ndarray
    #: Velocity limit of each arm joint [rad/s].
    arm_joint_velocity_limits: np.ndarray
    #: Floor outline in base_link, counter-clockwise, shape (k, 2) [m].
    footprint: np.ndarray
    arm_cartesian_speed_mps: float
    base_speed_mps: float
    environment_collision_links: tuple[str, ...]
    #: base_T_mount with the lift at 0, 4x4.
    base_T_mount_at_zero_lift: np.ndarray
    #: Unit direction the lift moves the arm mount, in base_link.
    lift_axis_in_base: np.ndarray
    #: SHA-256 of robot.yaml and the URDF, as hex.
    description_hash: str

    @property
    def arm_q_indices(self) -> np.ndarray:
        """Index in the pinocchio configuration vector of each arm joint."""
        return np.array([self.model.idx_qs[self.model.getJointId(j)] for j in self.arm_joints])

    @property
    def lift_q_index(self) -> int | None:
        """Index of the lift joint in the pinocchio configuration vector, or None."""
        if self.lift_joint is None:
            return None
        return int(self.model.idx_qs[self.model.getJointId(self.lift_joint)])

    def configuration(self, arm_q: np.ndarray, lift_m: float = 0.0) -> np.ndarray:
        """Return the pinocchio configuration vector for arm joint values and a lift height."""
        q = pin.neutral(self.model)
        q[self.arm_q_indices] = arm_q
        if self.lift_q_index is not None:
            q[self.lift_q_index] = lift_m
        return q

    def base_T_mount(self, lift_m: np.ndarray | float) -> np.ndarray:
        """Return the arm mount pose(s) in base_link for lift height(s) [m], shape (..., 4, 4)."""
        lift = np.asarray(lift_m, dtype=float)
        poses = np.broadcast_to(self.base_T_mount_at_zero_lift, lift.shape + (4, 4)).copy()
        poses[..., :3, 3] += lift[..., None] * self.lift_axis_in_base
        return poses

    def frame_pose(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Return base_T_frame for a full pinocchio configuration, 4x4."""
        data = self.model.createData()
        frame_id = self._frame_id(frame)
        pin.framesForwardKinematics(self.model, data, q)
        return data.oMf[frame_id].homogeneous.copy()

    def _frame_id(self, frame: str) -> int:
        if not self.model.existFrame(frame):
            raise RobotDescriptionError(
                f'{self.description_path}: frame {frame!r} is not in {self.urdf_path.name}')
        return self.model.getFrameId(frame)


def _require(mapping: dict, key: str, kind, source: Path):
    if key not in mapping:
        raise RobotDescriptionError(f'{source}: missing key {key!r}')
    value = mapping[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        expected = ' or '.join(k.__name__ for k in kind) if isinstance(kind, tuple) else \
            kind.__name__
        raise RobotDescriptionError(
            f'{source}: {key!r} is {value!r} ({type(value).__name__}); expected {expected}')
    return value


def _positive(mapping: dict, key: str, source: Path) -> float:
    value = float(_require(mapping, key, (int, float), source))
    if not np.isfinite(value) or value <= 0.0:
        raise RobotDescriptionError(f'{source}: {key!r} is {value}; expected a number > 0')
    return value


def _footprint(raw, source: Path) -> np.ndarray:
    try:
        polygon = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        polygon = np.empty((0,))
    if polygon.ndim != 2 or polygon.shape[1] != 2 or len(polygon) < 3:
        raise RobotDescriptionError(
            f'{source}: footprint is {raw!r}; expected a list of at least 3 [x, y] points')
    if not np.all(np.isfinite(polygon)):
        raise RobotDescriptionError(f'{source}: footprint has a non-finite point: {raw!r}')
    x, y = polygon[:, 0], polygon[:, 1]
    signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    if abs(signed_area) < 1e-6:
        raise RobotDescriptionError(f'{source}: footprint {raw!r} has no area')
    return polygon if signed_area > 0 else polygon[::-1].copy()


def _self_collision_model(model: pin.Model, collision_model: pin.GeometryModel,
                          disabled: set[frozenset[str]]) -> pin.GeometryModel:
    """
    Keep the geometry pairs that can collide.

    Left out: geometries moved by one joint (rigidly attached to each other), and those on
    neighbouring joints (parent and child links touch at their joint by construction).
    """
    collision_model.removeAllCollisionPairs()
    objects = collision_model.geometryObjects
    for i in range(len(objects)):
        for j in range(i + 1, len(objects)):
            joint_i, joint_j = objects[i].parentJoint, objects[j].parentJoint
            if joint_i == joint_j or model.parents[joint_i] == joint_j or \
                    model.parents[joint_j] == joint_i:
                continue
            links = frozenset((model.frames[objects[i].parentFrame].name,
                               model.frames[objects[j].parentFrame].name))
            if links in disabled:
                continue
            collision_model.addCollisionPair(pin.CollisionPair(i, j))
    return collision_model


def _read_yaml(source: Path) -> tuple[dict, bytes]:
    """Return robot.yaml's mapping and its bytes (hashed into the description hash)."""
    if not source.is_file():
        raise RobotDescriptionError(f'robot description {source} does not exist')
    yaml_bytes = source.read_bytes()
    try:
        config = yaml.safe_load(yaml_bytes)
    except yaml.YAMLError as error:
        raise RobotDescriptionError(f'{source}: not valid YAML: {error}') from None
    if not isinstance(config, dict):
        raise RobotDescriptionError(f'{source}: expected a mapping of keys, got {config!r}')
    return config, yaml_bytes


def _read_urdf(config: dict, source: Path) -> tuple[Path, bytes, pin.Model, pin.GeometryModel]:
    """Return the URDF's path and bytes, and its kinematic and collision models."""
    urdf_path = (source.parent / _require(config, 'urdf', str, source)).resolve()
    if not urdf_path.is_file():
        raise RobotDescriptionError(f'{source}: urdf {urdf_path} does not exist')
    urdf_bytes = urdf_path.read_bytes()
    try:
        model, collision_model = pin.buildModelsFromUrdf(
            str(urdf_path), geometry_types=[pin.GeometryType.COLLISION])[:2]
    except (RuntimeError, ValueError) as error:
        raise RobotDescriptionError(f'{urdf_path}: pinocchio cannot parse it: {error}') from None
    return urdf_path, urdf_bytes, model, collision_model


def _joint_id(model: pin.Model, name, key: str, source: Path, urdf: Path) -> int:
    if not isinstance(name, str) or not model.existJointName(name):
        raise RobotDescriptionError(
            f'{source}: {key} {name!r} is not a moving joint of {urdf.name}')
    return model.getJointId(name)


def _arm(model: pin.Model, config: dict, source: Path, urdf: Path) -> tuple:
    """Return the arm joints, their position limits (n, 2) and velocity limits (n,)."""
    arm_joints = tuple(_require(config, 'arm_joints', list, source))
    if len(arm_joints) < 2:
        raise RobotDescriptionError(f'{source}: arm_joints {list(arm_joints)!r}: expected 2 '
                                    'or more')
    arm_ids = [_joint_id(model, name, 'arm joint', source, urdf) for name in arm_joints]
    for name, jid in zip(arm_joints, arm_ids):
        if model.nqs[jid] != 1:
            raise RobotDescriptionError(
                f'{source}: arm joint {name!r} has {model.nqs[jid]} coordinates; expected a '
                'revolute or prismatic joint (continuous joints are not supported)')
    arm_indices = [model.idx_qs[jid] for jid in arm_ids]
    arm_limits = np.stack([model.lowerPositionLimit[arm_indices],
                           model.upperPositionLimit[arm_indices]], axis=1)
    arm_velocity = np.asarray(model.velocityLimit[[model.idx_vs[j] for j in arm_ids]], float)
    return arm_joints, arm_limits, arm_velocity


def _lift_limits(model: pin.Model, lift_joint, source: Path, urdf: Path) -> tuple[float, float]:
    if lift_joint is None:
        return (0.0, 0.0)
    lift_index = model.idx_qs[_joint_id(model, lift_joint, 'lift_joint', source, urdf)]
    return (float(model.lowerPositionLimit[lift_index]),
            float(model.upperPositionLimit[lift_index]))


def _approach_axis(config: dict, source: Path) -> np.ndarray:
    approach = np.asarray(_require(config, 'approach_axis', list, source), dtype=float)
    if approach.shape != (3,) or not np.all(np.isfinite(approach)) or \
            np.linalg.norm(approach) < 1e-9:
        raise RobotDescriptionError(
            f'{source}: approach_axis {config["approach_axis"]!r}: expected a non-zero [x, y, z]')
    return approach / np.linalg.norm(approach)


#: Collision shapes the environment check models (as capsules round their long axes).
MODELLED_SHAPES = ('Box', 'Cylinder', 'Sphere')


def _links(model: pin.Model, collision_model, config: dict, source: Path, urdf: Path) -> tuple:
    """Return the environment collision links and the disabled collision pairs of links."""
    links = _require(config, 'environment_collision_links', list, source)
    for link in links:
        if not isinstance(link, str) or not model.existFrame(link):
            raise RobotDescriptionError(
                f'{source}: environment_collision_links names {link!r}, '
                f'not a link of {urdf.name}')
        # A link without a modelled shape would be checked as a line: a mesh has none, and
        # urdfdom drops a shape it cannot read (a <capsule>) with only a printed error.
        shapes = [type(g.geometry).__name__ for g in collision_model.geometryObjects
                  if model.frames[g.parentFrame].name == link]
        if not any(shape in MODELLED_SHAPES for shape in shapes):
            raise RobotDescriptionError(
                f'{source}: environment_collision_links names {link!r}, which has '
                f'{"collision shapes " + str(shapes) if shapes else "no collision shape"} in '
                f'{urdf.name}; expected a box, cylinder or sphere (the check models those; '
                'URDF has no capsule)')
    disabled = set()
    for pair in config.get('disabled_collisions') or []:
        if not (isinstance(pair, list) and len(pair) == 2 and
                all(isinstance(p, str) and model.existFrame(p) for p in pair)):
            raise RobotDescriptionError(
                f'{source}: disabled_collisions entry {pair!r}: expected [link, link]')
        disabled.add(frozenset(pair))
    return tuple(links), disabled


def _place_mount(robot: Robot) -> None:
    """Fill in the arm mount's pose at lift 0 and the lift's direction, checking both."""
    source, model = robot.description_path, robot.model
    if model.frames[model.getFrameId(robot.base_link)].parentJoint != 0:
        raise RobotDescriptionError(
            f'{source}: base_link {robot.base_link!r} must be fixed to the URDF root')
    stretched = np.zeros(len(robot.arm_joints))
    at_zero = robot.frame_pose(robot.configuration(stretched, 0.0), robot.arm_mount_link)
    lift_axis = np.zeros(3)
    if robot.lift_joint is not None:
        at_one = robot.frame_pose(robot.configuration(stretched, 1.0), robot.arm_mount_link)
        lift_axis = at_one[:3, 3] - at_zero[:3, 3]
        if not np.allclose(at_one[:3, :3], at_zero[:3, :3]) or \
                abs(np.linalg.norm(lift_axis) - 1.0) > 1e-9:
            raise RobotDescriptionError(
                f'{source}: lift_joint {robot.lift_joint!r} must be prismatic and carry the '
                'arm mount')
    object.__setattr__(robot, 'base_T_mount_at_zero_lift', at_zero)
    object.__setattr__(robot, 'lift_axis_in_base', lift_axis)


def robot_description_path(text: str) -> Path:
    """Return the robot.yaml a ``robot_description`` value names; empty: the reference robot."""
    from bpo_ros.core.parameters import resolve_path
    return resolve_path(text) if text else REFERENCE_ROBOT


def load_robot(path: str | Path = REFERENCE_ROBOT) -> Robot:
    """
    Load a robot from its ``robot.yaml``.

    :param path: the robot.yaml; its ``urdf`` key is relative to it. Default: the
        reference robot shipped with bpo_ros.
    :raises RobotDescriptionError: a file is missing or a key is missing, of the wrong
        type or names a link or joint the URDF does not have.
    """
    source = Path(path).resolve()
    config, yaml_bytes = _read_yaml(source)
    urdf_path, urdf_bytes, model, collision_model = _read_urdf(config, source)

    def frame_name(key: str) -> str:
        name = _require(config, key, str, source)
        if not model.existFrame(name):
            raise RobotDescriptionError(
                f'{source}: {key} {name!r} is not a link of {urdf_path.name}')
        return name

    base_link = frame_name('base_link')
    arm_mount_link = frame_name('arm_mount_link')
    tool_link = frame_name('tool_link')
    arm_joints, arm_limits, arm_velocity = _arm(model, config, source, urdf_path)
    lift_joint = config.get('lift_joint')
    lift_limits = _lift_limits(model, lift_joint, source, urdf_path)
    approach = _approach_axis(config, source)
    links, disabled = _links(model, collision_model, config, source, urdf_path)
    robot = Robot(
        name=_require(config, 'name', str, source),
        description_path=source,
        urdf_path=urdf_path,
        model=model,
        collision_model=_self_collision_model(model, collision_model, disabled),
        base_link=base_link,
        arm_mount_link=arm_mount_link,
        tool_link=tool_link,
        approach_axis=approach,
        lift_joint=lift_joint,
        lift_limits_m=lift_limits,
        arm_joints=arm_joints,
        arm_joint_limits=arm_limits,
        arm_joint_velocity_limits=arm_velocity,
        footprint=_footprint(_require(config, 'footprint', list, source), source),
        arm_cartesian_speed_mps=_positive(config, 'arm_cartesian_speed_mps', source),
        base_speed_mps=_positive(config, 'base_speed_mps', source),
        environment_collision_links=links,
        base_T_mount_at_zero_lift=np.eye(4),
        lift_axis_in_base=np.zeros(3),
        description_hash=hashlib.sha256(yaml_bytes + b'\0' + urdf_bytes).hexdigest(),
    )
    _place_mount(robot)
    return robot

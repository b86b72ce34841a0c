"""
Batched forward kinematics and manipulability of the robot's arm, in numpy.

The reachability map needs the tool pose, approach vector, manipulability and link
skeleton of millions of joint configurations; pinocchio called once per configuration
costs ~2-9 us each from Python, so the serial chain is extracted from the pinocchio model
once and evaluated for whole batches at a time. Tests check it against pinocchio.

Poses are ``mount_T_x``: expressed in the arm mount frame (``Robot.arm_mount_link``).
"""

from dataclasses import dataclass

from bpo_ros.core.errors import RobotDescriptionError
from bpo_ros.core.robot import Robot
import numpy as np
import pinocchio as pin

_REVOLUTE = {'JointModelRX': (1.0, 0.0, 0.0), 'JointModelRY': (0.0, 1.0, 0.0),
             'JointModelRZ': (0.0, 0.0, 1.0)}
_PRISMATIC = {'JointModelPX': (1.0, 0.0, 0.0), 'JointModelPY': (0.0, 1.0, 0.0),
              'JointModelPZ': (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class ArmChain:
    """
    The arm as a serial chain, from the arm mount to the tool frame.

    Joint k sits at ``placements[k]`` in the frame of joint k-1 (joint 0: in the mount
    frame) and turns about (or slides along) ``axes[k]`` of its own frame.
    """

    placements: np.ndarray      #: (n, 4, 4)
    axes: np.ndarray            #: (n, 3) unit axes
    revolute: np.ndarray        #: (n,) bool; False = prismatic
    last_T_tool: np.ndarray     #: (4, 4) tool frame in the last joint's frame
    approach_axis: np.ndarray   #: (3,) in the tool frame
    #: Radius of the collision skeleton's segment k (joint k origin to joint k+1 origin,
    #: the last one to the tool point) [m]; 0 = not checked against the environment.
    segment_radii: np.ndarray   #: (n,)

    @property
    def dof(self) -> int:
        return len(self.axes)


def _joint_axis(model: pin.Model, joint_id: int) -> tuple[np.ndarray, bool]:
    joint = model.joints[joint_id]
    kind = joint.shortname()
    if kind in _REVOLUTE:
        return np.array(_REVOLUTE[kind]), True
    if kind in _PRISMATIC:
        return np.array(_PRISMATIC[kind]), False
    if kind in ('JointModelRevoluteUnaligned', 'JointModelPrismaticUnaligned'):
        axis = np.asarray(joint.extract().axis, dtype=float)
        return axis / np.linalg.norm(axis), kind.startswith('JointModelRevolute')
    raise RobotDescriptionError(
        f'joint {model.names[joint_id]!r} is a {kind}; the arm needs revolute or prismatic joints')


def _geometry_radius(geometry) -> float:
    """Radius of a capsule around a link's collision primitive's long axis [m]."""
    shape = type(geometry).__name__
    if shape in ('Cylinder', 'Capsule', 'Cone'):
        return float(geometry.radius)
    if shape == 'Sphere':
        return float(geometry.radius)
    if shape == 'Box':
        half = np.sort(np.asarray(geometry.halfSide, dtype=float))
        return float(np.hypot(half[0], half[1]))
    return 0.0


def arm_chain(robot: Robot) -> ArmChain:
    """Extract the serial chain of ``robot.arm_joints`` from its pinocchio model."""
    model = robot.model
    ids = [model.getJointId(name) for name in robot.arm_joints]
    mount = model.frames[model.getFrameId(robot.arm_mount_link)]
    if model.parents[ids[0]] != mount.parentJoint:
        raise RobotDescriptionError(
            f'{robot.description_path}: the first arm joint {robot.arm_joints[0]!r} must be '
            f'carried by the joint that carries arm_mount_link {robot.arm_mount_link!r}')
    for previous, joint in zip(ids, ids[1:]):
        if model.parents[joint] != previous:
            raise RobotDescriptionError(
                f'{robot.description_path}: arm joint {model.names[joint]!r} does not follow '
                f'{model.names[previous]!r}: arm_joints must be a serial chain, base to tool')
    tool = model.frames[model.getFrameId(robot.tool_link)]
    if tool.parentJoint != ids[-1]:
        raise RobotDescriptionError(
            f'{robot.description_path}: tool_link {robot.tool_link!r} must be carried by the '
            f'last arm joint {robot.arm_joints[-1]!r}')

    placements = [model.jointPlacements[j].homogeneous for j in ids]
    placements[0] = mount.placement.inverse().homogeneous @ placements[0]
    axes, revolute = zip(*(_joint_axis(model, j) for j in ids))

    radii = np.zeros(len(ids))
    checked = set(robot.environment_collision_links)
    for geometry in robot.collision_model.geometryObjects:
        link = model.frames[geometry.parentFrame].name
        if link in checked and geometry.parentJoint in ids:
            k = ids.index(geometry.parentJoint)
            radii[k] = max(radii[k], _geometry_radius(geometry.geometry))
    return ArmChain(placements=np.array(placements), axes=np.array(axes),
                    revolute=np.array(revolute), last_T_tool=tool.placement.homogeneous,
                    approach_axis=robot.approach_axis, segment_radii=radii)


def _motions(axis: np.ndarray, values: np.ndarray, revolute: bool) -> np.ndarray:
    """Homogeneous transforms of one joint for a batch of values, (N, 4, 4)."""
    motion = np.zeros((len(values), 4, 4))
    motion[:, 3, 3] = 1.0
    if revolute:
        x, y, z = axis
        k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
        s, c = np.sin(values)[:, None, None], np.cos(values)[:, None, None]
        motion[:, :3, :3] = np.eye(3) + s * k + (1.0 - c) * (k @ k)
    else:
        motion[:, :3, :3] = np.eye(3)
        motion[:, :3, 3] = values[:, None] * axis
    return motion


@dataclass(frozen=True)
class ForwardKinematics:
    """Batched kinematics of N configurations, in the arm mount frame."""

    #: mount_T_tool, (N, 4, 4).
    tool_poses: np.ndarray
    #: Tool approach direction, (N, 3) unit vectors.
    approach: np.ndarray
    #: Origin of every joint, then the tool point: the arm's skeleton, (N, n + 1, 3).
    skeleton: np.ndarray
    #: Geometric Jacobian of the tool point (rows: linear, angular), (N, 6, n).
    jacobian: np.ndarray
    #: mount_T_joint k after its motion (the frame of the link it moves), (N, n, 4, 4);
    #: None unless asked for.
    joint_poses: np.ndarray | None = None

    @property
    def tool_positions(self) -> np.ndarray:
        return self.tool_poses[:, :3, 3]


def forward_kinematics(chain: ArmChain, q: np.ndarray,
                       with_joint_poses: bool = False) -> ForwardKinematics:
    """
    Evaluate the chain for a batch of joint configurations.

    :param q: joint values, shape (N, n) [rad or m].
    :param with_joint_poses: also return every joint's frame (memory: N * n * 128 bytes).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.shape[1] != chain.dof:
        raise ValueError(f'q has {q.shape[1]} joint values per row; the arm has {chain.dof}')
    count = len(q)
    pose = np.broadcast_to(np.eye(4), (count, 4, 4))
    origins = np.empty((count, chain.dof + 1, 3))
    axes = np.empty((count, chain.dof, 3))
    joint_poses = np.empty((count, chain.dof, 4, 4)) if with_joint_poses else None
    for k in range(chain.dof):
        pose = pose @ chain.placements[k]
        origins[:, k] = pose[:, :3, 3]
        axes[:, k] = pose[:, :3, :3] @ chain.axes[k]
        pose = pose @ _motions(chain.axes[k], q[:, k], bool(chain.revolute[k]))
        if joint_poses is not None:
            joint_poses[:, k] = pose
    tool = pose @ chain.last_T_tool
    origins[:, chain.dof] = tool[:, :3, 3]
    jacobian = np.zeros((count, 6, chain.dof))
    lever = tool[:, None, :3, 3] - origins[:, :chain.dof]
    rot = chain.revolute
    jacobian[:, :3, rot] = np.cross(axes[:, rot], lever[:, rot]).transpose(0, 2, 1)
    jacobian[:, 3:, rot] = axes[:, rot].transpose(0, 2, 1)
    jacobian[:, :3, ~rot] = axes[:, ~rot].transpose(0, 2, 1)
    approach = tool[:, :3, :3] @ chain.approach_axis
    return ForwardKinematics(tool_poses=tool, approach=approach, skeleton=origins,
                             jacobian=jacobian, joint_poses=joint_poses)


def manipulability(jacobian: np.ndarray) -> np.ndarray:
    """
    Yoshikawa's manipulability of each Jacobian, ``sqrt(det(J J^T))`` [-].

    For a (6, n) Jacobian with n >= 6 this is ``sqrt(det(J J^T))`` over the full twist
    (3 linear and 3 angular rows); for n < 6 arms, whose ``J J^T`` is singular, it is the
    product of J's singular values, ``sqrt(det(J^T J))``.
    """
    jacobian = np.asarray(jacobian, dtype=float)
    rows, cols = jacobian.shape[-2:]
    if cols >= rows:
        gram = jacobian @ np.swapaxes(jacobian, -1, -2)
    else:
        gram = np.swapaxes(jacobian, -1, -2) @ jacobian
    return np.sqrt(np.clip(np.linalg.det(gram), 0.0, None))

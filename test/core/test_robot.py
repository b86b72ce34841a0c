"""The reference robot and robot descriptions."""

from bpo_ros.core.errors import RobotDescriptionError
from bpo_ros.core.robot import load_robot, REFERENCE_ROBOT
import numpy as np
import pinocchio as pin
import pytest

# UR5e standard DH parameters, as published by Universal Robots.
UR5E_D = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
UR5E_A = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
UR5E_ALPHA = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]


def dh_flange(q):
    """Flange pose in the arm base frame by the textbook standard-DH product."""
    pose = np.eye(4)
    for theta, d, a, alpha in zip(q, UR5E_D, UR5E_A, UR5E_ALPHA):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        pose = pose @ np.array([[ct, -st * ca, st * sa, a * ct],
                                [st, ct * ca, -ct * sa, a * st],
                                [0.0, sa, ca, d],
                                [0.0, 0.0, 0.0, 1.0]])
    return pose


def test_reference_robot_loads_in_pinocchio(reference_robot):
    robot = reference_robot
    assert robot.model.nq == 7
    assert robot.arm_joints[0] == 'shoulder_pan_joint'
    assert robot.lift_limits_m == (0.0, 0.5)
    assert robot.footprint.shape == (4, 2)
    assert robot.arm_cartesian_speed_mps == 0.1 and robot.base_speed_mps == 0.2
    assert np.allclose(robot.lift_axis_in_base, [0, 0, 1])
    assert len(robot.description_hash) == 64


@pytest.mark.parametrize('seed', range(5))
def test_flange_matches_published_dh_parameters(reference_robot, seed):
    robot = reference_robot
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, 6)
    lift = 0.1 * seed
    base_T_flange = robot.frame_pose(robot.configuration(q, lift), 'flange')
    mount_T_flange = np.linalg.inv(robot.base_T_mount(lift)) @ base_T_flange
    assert np.allclose(mount_T_flange, dh_flange(q), atol=1e-6)


def test_tool_tip_is_on_the_flange_axis(reference_robot):
    robot = reference_robot
    q = robot.configuration(np.zeros(6), 0.0)
    flange, tool = robot.frame_pose(q, 'flange'), robot.frame_pose(q, 'tool0')
    assert np.allclose(np.linalg.inv(flange) @ tool[:, 3], [0, 0, 0.15, 1])
    assert np.allclose(robot.approach_axis, [0, 0, 1])


def test_every_link_with_geometry_has_collision_pairs(reference_robot):
    robot = reference_robot
    geometry = robot.collision_model
    links = {robot.model.frames[g.parentFrame].name for g in geometry.geometryObjects}
    assert links == {'base_link', 'lift_link', 'shoulder_link', 'upper_arm_link',
                     'forearm_link', 'wrist_1_link', 'wrist_2_link', 'wrist_3_link',
                     'tool_link'}
    paired = set()
    for pair in geometry.collisionPairs:
        paired.add(robot.model.frames[geometry.geometryObjects[pair.first].parentFrame].name)
        paired.add(robot.model.frames[geometry.geometryObjects[pair.second].parentFrame].name)
    assert paired == links
    for pair in geometry.collisionPairs:   # neighbours touch at their joint: never paired
        first = geometry.geometryObjects[pair.first].parentJoint
        second = geometry.geometryObjects[pair.second].parentJoint
        assert robot.model.parents[first] != second and robot.model.parents[second] != first


def test_a_folded_elbow_collides_and_a_stretched_arm_does_not(reference_robot):
    robot = reference_robot
    data, geometry_data = robot.model.createData(), pin.GeometryData(robot.collision_model)

    def collides(q):
        return pin.computeCollisions(robot.model, data, robot.collision_model, geometry_data,
                                     robot.configuration(np.asarray(q), 0.3), True)

    assert collides([0, -np.pi / 2, np.pi, 0, 0, 0])          # forearm folded onto the shoulder
    assert not collides([0, -np.pi / 2, 0, -np.pi / 2, 0, 0])  # arm straight up


def test_missing_key_is_named(tmp_path):
    text = REFERENCE_ROBOT.read_text().replace('base_speed_mps: 0.2', '')
    (tmp_path / 'robot.yaml').write_text(text)
    (tmp_path / 'robot.urdf').write_text((REFERENCE_ROBOT.parent / 'robot.urdf').read_text())
    with pytest.raises(RobotDescriptionError, match="missing key 'base_speed_mps'"):
        load_robot(tmp_path / 'robot.yaml')


@pytest.mark.parametrize('old, new, message', [
    ('tool_link: tool0', 'tool_link: gripper', "tool_link 'gripper' is not a link"),
    ('  - wrist_3_joint', '  - wrist_4_joint', "'wrist_4_joint' is not a moving joint"),
    ('base_speed_mps: 0.2', 'base_speed_mps: -1', "'base_speed_mps' is -1.0"),
    ('  - [0.30, -0.25]\n  - [0.30, 0.25]\n', '', 'at least 3'),
])
def test_bad_values_are_named(tmp_path, old, new, message):
    text = REFERENCE_ROBOT.read_text()
    assert old in text
    (tmp_path / 'robot.yaml').write_text(text.replace(old, new))
    (tmp_path / 'robot.urdf').write_text((REFERENCE_ROBOT.parent / 'robot.urdf').read_text())
    with pytest.raises(RobotDescriptionError, match=message):
        load_robot(tmp_path / 'robot.yaml')


def test_unknown_robot_file_is_refused(tmp_path):
    with pytest.raises(RobotDescriptionError, match='does not exist'):
        load_robot(tmp_path / 'nothing.yaml')

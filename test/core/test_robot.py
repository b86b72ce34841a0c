"""The reference robot and robot descriptions."""

from pathlib import Path

from bpo_ros.core.errors import RobotDescriptionError
from bpo_ros.core.robot import load_robot, REFERENCE_ROBOT
import numpy as np
import pinocchio as pin
import pytest

from .conftest import edited_robot_files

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


FOOTPRINT = '  - [0.30, -0.25]\n  - [0.30, 0.25]\n  - [-0.30, 0.25]\n  - [-0.30, -0.25]\n'
ARM_JOINTS = ('arm_joints:                      # base to tool, the joints the map samples\n'
              '  - shoulder_pan_joint\n  - shoulder_lift_joint\n  - elbow_joint\n'
              '  - wrist_1_joint\n  - wrist_2_joint\n  - wrist_3_joint\n')


@pytest.mark.parametrize('old, new, message', [
    ('name: bpo_reference_robot', 'name: 7', "'name' is 7 (int); expected str"),
    ('name: bpo_reference_robot', 'name: true', "'name' is True (bool); expected str"),
    ('urdf: robot.urdf ', 'urdf: other.urdf ', 'urdf {dir}/other.urdf does not exist'),
    ('base_link: base_footprint ', 'base_link: tool0 ',
     "base_link 'tool0' must be fixed to the URDF root"),
    ('approach_axis: [0.0, 0.0, 1.0]', 'approach_axis: [0.0, 0.0, 0.0]',
     'approach_axis [0.0, 0.0, 0.0]: expected a non-zero [x, y, z]'),
    ('approach_axis: [0.0, 0.0, 1.0]', 'approach_axis: [0.0, 1.0]',
     'approach_axis [0.0, 1.0]: expected a non-zero [x, y, z]'),
    ('approach_axis: [0.0, 0.0, 1.0]', 'approach_axis: [0.0, .nan, 1.0]',
     'approach_axis [0.0, nan, 1.0]: expected a non-zero [x, y, z]'),
    ('lift_joint: lift_joint ', 'lift_joint: elbow_joint ',
     "lift_joint 'elbow_joint' must be prismatic and carry the arm mount"),
    ('lift_joint: lift_joint ', 'lift_joint: nothing ',
     "lift_joint 'nothing' is not a moving joint of robot.urdf"),
    ('arm_cartesian_speed_mps: 0.1 ', 'arm_cartesian_speed_mps: .inf ',
     "'arm_cartesian_speed_mps' is inf; expected a number > 0"),
    ('arm_cartesian_speed_mps: 0.1 ', 'arm_cartesian_speed_mps: 0 ',
     "'arm_cartesian_speed_mps' is 0.0; expected a number > 0"),
    ('arm_cartesian_speed_mps: 0.1 ', 'arm_cartesian_speed_mps: true ',
     "'arm_cartesian_speed_mps' is True (bool); expected int or float"),
    ('base_speed_mps: 0.2 ', 'base_speed_mps: fast ',
     "'base_speed_mps' is 'fast' (str); expected int or float"),
    (FOOTPRINT, '  - [0.30, -0.25]\n  - [0.30, 0.25]\n  - [0.30, 0.0]\n',
     'footprint [[0.3, -0.25], [0.3, 0.25], [0.3, 0.0]] has no area'),
    (FOOTPRINT, '  - [0.30, -0.25]\n  - [0.30, .nan]\n  - [-0.30, 0.25]\n',
     'footprint has a non-finite point: [[0.3, -0.25], [0.3, nan], [-0.3, 0.25]]'),
    (FOOTPRINT, '  - [0.3, -0.25, 0.0]\n  - [0.3, 0.25, 0.0]\n  - [-0.3, 0.25, 0.0]\n',
     'footprint is [[0.3, -0.25, 0.0], [0.3, 0.25, 0.0], [-0.3, 0.25, 0.0]]; expected a list '
     'of at least 3 [x, y] points'),
    (FOOTPRINT, '  - [a, b]\n  - [0.30, 0.25]\n  - [-0.30, 0.25]\n',
     "footprint is [['a', 'b'], [0.3, 0.25], [-0.3, 0.25]]; expected a list of at least 3 "
     '[x, y] points'),
    ('  - [wrist_1_link, wrist_3_link]', '  - [wrist_1_link]',
     "disabled_collisions entry ['wrist_1_link']: expected [link, link]"),
    ('  - [wrist_1_link, wrist_3_link]', '  - [wrist_1_link, gripper]',
     "disabled_collisions entry ['wrist_1_link', 'gripper']: expected [link, link]"),
    ('  - shoulder_link\n', '  - gripper\n',
     "environment_collision_links names 'gripper', not a link of robot.urdf"),
    (ARM_JOINTS, 'arm_joints: [shoulder_pan_joint]\n',
     "arm_joints ['shoulder_pan_joint']: expected 2 or more"),
    (ARM_JOINTS, 'arm_joints: 3\n', "'arm_joints' is 3 (int); expected list"),
    ('  - wrist_3_joint', '  - wrist_4_joint',
     "arm joint 'wrist_4_joint' is not a moving joint of robot.urdf"),
    ('approach_axis: [0.0, 0.0, 1.0]', 'approach_axis: 3', "'approach_axis' is 3 (int); "
     'expected list'),
    ('environment_collision_links:\n', 'environment_collision_links: 5\nunused_links:\n',
     "'environment_collision_links' is 5 (int); expected list"),
    ('footprint:\n', 'footprint: 1\nunused_footprint:\n', "'footprint' is 1 (int); expected list"),
    ('urdf: robot.urdf ', 'urdf: 5 ', "'urdf' is 5 (int); expected str"),
    ('base_link: base_footprint ', 'base_link: 3 ', "'base_link' is 3 (int); expected str"),
])
def test_each_bad_description_is_refused_with_what_is_wrong(tmp_path, old, new, message):
    path = edited_robot_files(tmp_path, yaml_edits=[(old, new)])
    with pytest.raises(RobotDescriptionError) as refused:
        load_robot(path)
    assert str(refused.value) == f'{path}: ' + message.format(dir=tmp_path)


def test_the_footprint_turns_counter_clockwise_and_the_approach_is_a_unit_vector(tmp_path):
    clockwise = '  - [-0.30, -0.25]\n  - [-0.30, 0.25]\n  - [0.30, 0.25]\n  - [0.30, -0.25]\n'
    robot = load_robot(edited_robot_files(tmp_path, yaml_edits=[
        (FOOTPRINT, clockwise),
        ('approach_axis: [0.0, 0.0, 1.0]', 'approach_axis: [0.0, 0.0, 2.0]')]))
    x, y = robot.footprint[:, 0], robot.footprint[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) == pytest.approx(0.3)
    assert sorted(map(tuple, robot.footprint.tolist())) == sorted(
        [(-0.3, -0.25), (-0.3, 0.25), (0.3, 0.25), (0.3, -0.25)])
    assert robot.approach_axis.tolist() == [0.0, 0.0, 1.0]
    # A description is named by the bytes of both files: the same robot, another hash.
    assert robot.description_hash != load_robot().description_hash


def test_the_description_and_urdf_files_must_be_readable(tmp_path):
    for text, message in (('name: [unclosed', 'not valid YAML'),
                          ('- a list', "expected a mapping of keys, got ['a list']")):
        (tmp_path / 'robot.yaml').write_text(text)
        with pytest.raises(RobotDescriptionError, match=message.replace('[', r'\[')):
            load_robot(tmp_path / 'robot.yaml')
    (tmp_path / 'robot.yaml').write_text(REFERENCE_ROBOT.read_text())
    (tmp_path / 'robot.urdf').write_text('<robot name="broken"><link name="a"></robot>')
    with pytest.raises(RobotDescriptionError, match='pinocchio cannot parse it'):
        load_robot(tmp_path / 'robot.yaml')


def test_frames_lifts_and_configurations(reference_robot):
    robot = reference_robot
    lifts = np.array([[0.0, 0.1], [0.25, 0.5]])
    mounts = robot.base_T_mount(lifts)
    assert mounts.shape == (2, 2, 4, 4)
    assert np.allclose(mounts[..., :3, 3] - robot.base_T_mount_at_zero_lift[:3, 3],
                       lifts[..., None] * [0.0, 0.0, 1.0])
    for lift in (0.0, 0.3):
        q = robot.configuration(np.zeros(6), lift)
        assert np.allclose(robot.frame_pose(q, robot.arm_mount_link), robot.base_T_mount(lift))
    q = robot.configuration(np.arange(6) * 0.1, 0.2)
    assert q[robot.lift_q_index] == 0.2 and np.allclose(q[robot.arm_q_indices],
                                                        np.arange(6) * 0.1)
    with pytest.raises(RobotDescriptionError, match="frame 'gripper' is not in robot.urdf"):
        robot.frame_pose(q, 'gripper')
    assert robot.configuration(np.zeros(6))[robot.lift_q_index] == 0.0    # the lift's default


def test_a_fresh_load_has_the_urdfs_values_and_the_stated_collision_pairs():
    # Loaded here, not from the session fixture: the values are checked on this load.
    import hashlib
    robot = load_robot()
    urdf = REFERENCE_ROBOT.parent / 'robot.urdf'
    assert robot.urdf_path == urdf.resolve()
    assert robot.description_hash == hashlib.sha256(
        REFERENCE_ROBOT.read_bytes() + b'\0' + urdf.read_bytes()).hexdigest()
    # lift_joint at (0.15, 0, 0.37), arm_mount_joint 0.08 above it; the lift along z.
    assert robot.base_T_mount_at_zero_lift == pytest.approx(np.array(
        [[1, 0, 0, 0.15], [0, 1, 0, 0], [0, 0, 1, 0.45], [0, 0, 0, 1]]), abs=1e-12)
    assert robot.lift_axis_in_base.tolist() == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)
    turn = 2 * np.pi
    assert np.allclose(robot.arm_joint_limits,
                       [[-turn, turn]] * 2 + [[-np.pi, np.pi]] + [[-turn, turn]] * 3)
    assert robot.arm_joint_velocity_limits.tolist() == [3.14159] * 6
    assert robot.footprint.tolist() == [[0.3, -0.25], [0.3, 0.25], [-0.3, 0.25], [-0.3, -0.25]]
    # Self-collision pairs: every two links moved by joints neither the same nor parent and
    # child, less the disabled pair. The chain, base to tool (tool_link rides on wrist 3):
    chain = {'base_link': 0, 'lift_link': 1, 'shoulder_link': 2, 'upper_arm_link': 3,
             'forearm_link': 4, 'wrist_1_link': 5, 'wrist_2_link': 6, 'wrist_3_link': 7,
             'tool_link': 7}
    expected = {frozenset((a, b)) for a in chain for b in chain
                if a < b and abs(chain[a] - chain[b]) >= 2} - \
        {frozenset(('wrist_1_link', 'wrist_3_link'))}
    model, geometry = robot.model, robot.collision_model
    pairs = [frozenset((model.frames[geometry.geometryObjects[p.first].parentFrame].name,
                        model.frames[geometry.geometryObjects[p.second].parentFrame].name))
             for p in geometry.collisionPairs]
    assert len(pairs) == len(set(pairs)) and set(pairs) == expected


def test_a_robot_without_a_lift_has_none(tmp_path):
    robot = load_robot(Path(__file__).resolve().parents[1] / 'data' / 'planar_robot.yaml')
    assert robot.lift_joint is None and robot.lift_limits_m == (0.0, 0.0)
    assert robot.lift_q_index is None and robot.lift_axis_in_base.tolist() == [0.0, 0.0, 0.0]
    assert np.array_equal(robot.base_T_mount(0.3), robot.base_T_mount_at_zero_lift)


def test_a_continuous_arm_joint_is_refused(tmp_path):
    path = edited_robot_files(tmp_path, urdf_edits=[
        ('<joint name="elbow_joint" type="revolute">',
         '<joint name="elbow_joint" type="continuous">')])
    with pytest.raises(RobotDescriptionError) as refused:
        load_robot(path)
    assert str(refused.value) == (
        f"{tmp_path / 'robot.yaml'}: arm joint 'elbow_joint' has 2 coordinates; expected a "
        'revolute or prismatic joint (continuous joints are not supported)')


def test_a_clockwise_triangle_footprint_is_turned_counter_clockwise(tmp_path):
    footprint = load_robot(edited_robot_files(tmp_path, yaml_edits=[
        (FOOTPRINT, '  - [0.3, 0.0]\n  - [-0.3, -0.25]\n  - [-0.3, 0.25]\n')])).footprint
    assert footprint.tolist() == [[-0.3, 0.25], [-0.3, -0.25], [0.3, 0.0]]

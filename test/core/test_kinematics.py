"""Batched forward kinematics against pinocchio."""

from bpo_ros.core.kinematics import arm_chain, forward_kinematics, manipulability
import numpy as np
import pinocchio as pin
import pytest

from .conftest import edited_robot_files


def test_batch_fk_and_manipulability_match_pinocchio(reference_robot):
    robot = reference_robot
    rng = np.random.default_rng(7)
    q = rng.uniform(-np.pi, np.pi, (40, 6))
    fk_matches_pinocchio(robot, q)
    # A joint's frame is its link's: wrist_2_link's pose is joint 4's.
    fk = forward_kinematics(arm_chain(robot), q, with_joint_poses=True)
    model, data = robot.model, robot.model.createData()
    mount, wrist = model.getFrameId('arm_mount'), model.getFrameId('wrist_2_link')
    for i in range(len(q)):
        pin.framesForwardKinematics(model, data, robot.configuration(q[i], 0.25))
        mount_T_wrist = (data.oMf[mount].inverse() * data.oMf[wrist]).homogeneous
        assert np.allclose(fk.joint_poses[i, 4], mount_T_wrist, atol=1e-12)
    assert np.allclose(fk.approach, fk.tool_poses[:, :3, 2])


def test_manipulability_matches_the_ur_closed_form(reference_robot):
    # |det J| = |a2 a3 sin q3 sin q5 (a2 cos q2 + a3 cos(q2 + q3) + d5 sin(q2 + q3 + q4))|
    a2, a3, d5 = -0.425, -0.3922, 0.0997
    q = np.random.default_rng(3).uniform(-np.pi, np.pi, (200, 6))
    fk = forward_kinematics(arm_chain(reference_robot), q)
    q2, q3, q4, q5 = q[:, 1], q[:, 2], q[:, 3], q[:, 4]
    closed = np.abs(a2 * a3 * np.sin(q3) * np.sin(q5) *
                    (a2 * np.cos(q2) + a3 * np.cos(q2 + q3) + d5 * np.sin(q2 + q3 + q4)))
    assert np.allclose(manipulability(fk.jacobian), closed, atol=1e-12)


def test_manipulability_of_a_short_arm_is_the_product_of_singular_values():
    jacobian = np.random.default_rng(0).normal(size=(5, 6, 3))
    expected = np.prod(np.linalg.svd(jacobian, compute_uv=False), axis=1)
    assert np.allclose(manipulability(jacobian), expected)


def variant_robot(tmp_path, replacements):
    """Load the reference robot with its URDF edited: (old, new) texts, each found once."""
    from bpo_ros.core.robot import load_robot
    return load_robot(edited_robot_files(tmp_path, urdf_edits=replacements))


def fk_matches_pinocchio(robot, q):
    fk = forward_kinematics(arm_chain(robot), q, with_joint_poses=True)
    model, data = robot.model, robot.model.createData()
    tool, mount = model.getFrameId(robot.tool_link), model.getFrameId(robot.arm_mount_link)
    for i in range(len(q)):
        full = robot.configuration(q[i], 0.25)
        pin.framesForwardKinematics(model, data, full)
        mount_T_tool = (data.oMf[mount].inverse() * data.oMf[tool]).homogeneous
        assert np.allclose(fk.tool_poses[i], mount_T_tool, atol=1e-12)
        jacobian = pin.computeFrameJacobian(model, data, full, tool,
                                            pin.LOCAL_WORLD_ALIGNED)[:, robot.arm_q_indices]
        # (Squared: near a singular configuration the root magnifies the rounding.)
        assert np.isclose(manipulability(fk.jacobian[i]) ** 2,
                          abs(np.linalg.det(jacobian @ jacobian.T)), atol=1e-12)
        # The whole Jacobian, pinocchio's world-aligned one turned into the mount frame.
        turn = data.oMf[mount].rotation.T
        assert np.allclose(fk.jacobian[i, :3], turn @ jacobian[:3], atol=1e-12)
        assert np.allclose(fk.jacobian[i, 3:], turn @ jacobian[3:], atol=1e-12)
        for k, name in enumerate(robot.arm_joints):
            joint = model.getJointId(name)
            mount_T_joint = (data.oMf[mount].inverse() * data.oMi[joint]).homogeneous
            assert np.allclose(fk.joint_poses[i, k], mount_T_joint, atol=1e-12), name
            # The skeleton: each joint's origin before its own motion, then the tool point.
            origin = data.oMf[mount].inverse() * data.oMi[model.parents[joint]] * \
                model.jointPlacements[joint]
            assert np.allclose(fk.skeleton[i, k], origin.translation, atol=1e-12), name
        assert np.allclose(fk.skeleton[i, -1], mount_T_tool[:3, 3], atol=1e-12)
    assert fk.skeleton.shape == (len(q), len(robot.arm_joints) + 1, 3)
    assert forward_kinematics(arm_chain(robot), q[:2]).joint_poses is None


def test_unaligned_and_prismatic_joints_match_pinocchio(tmp_path):
    # Axes off the joint frame's axes (pinocchio's unaligned joints, unit or not), along
    # x and -y, and a prismatic last joint.
    robot = variant_robot(tmp_path, [
        ('<origin xyz="-0.425 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>',
         '<origin xyz="-0.425 0 0" rpy="0 0 0"/>\n    <axis xyz="0.72 0.96 1.6"/>'),
        ('<origin xyz="-0.3922 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>',
         '<origin xyz="-0.3922 0 0" rpy="0 0 0"/>\n    <axis xyz="1 0 0"/>'),
        ('<origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>\n    <axis xyz="0 0 1"/>',
         '<origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>\n    <axis xyz="0 -1 0"/>'),
        ('<joint name="wrist_3_joint" type="revolute">',
         '<joint name="wrist_3_joint" type="prismatic">'),
        ('<axis xyz="0 0 1"/>\n    <limit lower="-6.283185307179586" upper="6.283185307179586" '
         'velocity="3.14159" effort="28"/>\n  </joint>\n\n  <link name="flange"/>',
         '<axis xyz="0.48 0.6 0.64"/>\n    <limit lower="-0.1" upper="0.1" velocity="0.5" '
         'effort="28"/>\n  </joint>\n\n  <link name="flange"/>'),
    ])
    chain = arm_chain(robot)
    assert chain.revolute.tolist() == [True] * 5 + [False]
    assert np.allclose(np.linalg.norm(chain.axes, axis=1), 1.0)
    assert np.allclose(chain.axes[2], [0.36, 0.48, 0.8])
    assert np.allclose(chain.axes[3], [1, 0, 0])
    assert np.allclose(chain.axes[4], [0, -1, 0]) and np.allclose(chain.axes[5],
                                                                  [0.48, 0.6, 0.64])
    rng = np.random.default_rng(5)
    q = np.column_stack([rng.uniform(-np.pi, np.pi, (30, 5)), rng.uniform(-0.1, 0.1, 30)])
    fk_matches_pinocchio(robot, q)


def test_segment_radii_are_those_of_the_checked_links_collision_shapes(tmp_path,
                                                                       reference_robot):
    # The reference arm: cylinders of radius 0.065, 0.055, 0.045, 0.04, 0.04 on the links
    # the environment check names (shoulder to wrist 2); wrist 3 is not checked.
    assert arm_chain(reference_robot).segment_radii.tolist() == [0.065, 0.055, 0.045, 0.04,
                                                                 0.04, 0.0]
    # A box is bounded round its longest side by the half-diagonal of the other two; a
    # sphere by its radius; of two shapes on one link, the larger counts.
    robot = variant_robot(tmp_path, [
        ('<geometry><cylinder radius="0.055" length="0.425"/></geometry>',
         '<geometry><box size="0.06 0.425 0.08"/></geometry>'),
        ('<geometry><cylinder radius="0.045" length="0.3922"/></geometry>',
         '<geometry><sphere radius="0.07"/></geometry>'),
        ('<geometry><cylinder radius="0.04" length="0.1333"/></geometry>\n    </collision>',
         '<geometry><cylinder radius="0.04" length="0.1333"/></geometry>\n    </collision>\n'
         '    <collision>\n      <origin xyz="0 0 0.05" rpy="0 0 0"/>\n'
         '      <geometry><cylinder radius="0.05" length="0.02"/></geometry>\n'
         '    </collision>'),
    ])
    radii = arm_chain(robot).segment_radii
    assert radii == pytest.approx([0.065, 0.05, 0.07, 0.05, 0.04, 0.0], abs=1e-12)


def test_manipulability_of_wide_and_rank_deficient_jacobians():
    rng = np.random.default_rng(4)
    for shape in ((5, 3, 6), (5, 6, 7), (6, 6)):
        jacobian = rng.normal(size=shape)
        expected = np.prod(np.linalg.svd(jacobian, compute_uv=False), axis=-1)
        assert np.allclose(manipulability(jacobian), expected)
    # Two equal columns: singular. Rounding may make det(J J^T) a little negative; the
    # manipulability is 0 all the same, never NaN.
    jacobian = rng.normal(size=(200, 6, 6))
    jacobian[:, :, 5] = jacobian[:, :, 4]
    values = manipulability(jacobian)
    assert np.all(np.isfinite(values)) and np.all(values >= 0) and np.all(values < 1e-4)
    assert np.any(np.linalg.det(jacobian @ np.swapaxes(jacobian, -1, -2)) < 0)


def test_a_configuration_of_another_length_is_refused(reference_robot):
    with pytest.raises(ValueError) as refused:
        forward_kinematics(arm_chain(reference_robot), np.zeros((2, 5)))
    assert str(refused.value) == 'q has 5 joint values per row; the arm has 6'


@pytest.mark.parametrize('old, new, message', [
    ('  - elbow_joint\n  - wrist_1_joint\n', '  - wrist_1_joint\n  - elbow_joint\n',
     "arm joint 'wrist_1_joint' does not follow 'shoulder_lift_joint': arm_joints must be a "
     'serial chain, base to tool'),
    ('tool_link: tool0', 'tool_link: wrist_2_link',
     "tool_link 'wrist_2_link' must be carried by the last arm joint 'wrist_3_joint'")])
def test_an_arm_that_is_no_serial_chain_to_its_tool_is_refused(tmp_path, old, new, message):
    from bpo_ros.core.errors import RobotDescriptionError
    from bpo_ros.core.robot import load_robot
    path = edited_robot_files(tmp_path, yaml_edits=[(old, new)])
    with pytest.raises(RobotDescriptionError) as refused:
        arm_chain(load_robot(path))
    assert str(refused.value) == f'{tmp_path / "robot.yaml"}: {message}'


@pytest.mark.parametrize('axis, expected', [('0 0 1', [0, 0, 1]), ('0 1 0', [0, 1, 0]),
                                            ('1 0 0', [1, 0, 0])])
def test_a_prismatic_joint_along_its_frames_axis_matches_pinocchio(tmp_path, axis, expected):
    robot = variant_robot(tmp_path, [
        ('<joint name="wrist_3_joint" type="revolute">',
         '<joint name="wrist_3_joint" type="prismatic">'),
        ('<axis xyz="0 0 1"/>\n    <limit lower="-6.283185307179586" upper="6.283185307179586" '
         'velocity="3.14159" effort="28"/>\n  </joint>\n\n  <link name="flange"/>',
         f'<axis xyz="{axis}"/>\n    <limit lower="-0.1" upper="0.1" velocity="0.5" '
         'effort="28"/>\n  </joint>\n\n  <link name="flange"/>'),
    ])
    chain = arm_chain(robot)
    assert chain.revolute.tolist() == [True] * 5 + [False]
    assert chain.axes[5].tolist() == expected
    rng = np.random.default_rng(2)
    q = np.column_stack([rng.uniform(-np.pi, np.pi, (10, 5)), rng.uniform(-0.1, 0.1, 10)])
    fk_matches_pinocchio(robot, q)


def test_a_spherical_arm_joint_is_refused(tmp_path):
    from bpo_ros.core.errors import RobotDescriptionError
    from bpo_ros.core.kinematics import _joint_axis
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), 'ball')
    with pytest.raises(RobotDescriptionError) as refused:
        _joint_axis(model, joint)
    assert str(refused.value) == \
        "joint 'ball' is a JointModelSpherical; the arm needs revolute or prismatic joints"


def test_a_checked_link_needs_a_shape_the_environment_check_models(tmp_path):
    from bpo_ros.core.errors import RobotDescriptionError
    # urdfdom drops a <capsule> (printing an error): the link is left with no shape.
    with pytest.raises(RobotDescriptionError) as refused:
        variant_robot(tmp_path, [
            ('<geometry><cylinder radius="0.055" length="0.425"/></geometry>',
             '<geometry><capsule radius="0.06" length="0.425"/></geometry>')])
    assert str(refused.value) == (
        f"{tmp_path / 'robot.yaml'}: environment_collision_links names 'upper_arm_link', "
        'which has no collision shape in robot.urdf; expected a box, cylinder or sphere (the '
        'check models those; URDF has no capsule)')


def test_a_mesh_on_a_checked_link_counts_nothing_and_alone_is_refused(tmp_path):
    from bpo_ros.core.errors import RobotDescriptionError
    mesh = tmp_path / 'tetrahedron.obj'
    mesh.write_text('v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.3\nf 1 2 3\nf 1 2 4\nf 1 3 4\n'
                    'f 2 3 4\n')
    beside = ('<geometry><cylinder radius="0.045" length="0.3922"/></geometry>\n    </collision>',
              '<geometry><cylinder radius="0.045" length="0.3922"/></geometry>\n    </collision>\n'
              '    <collision>\n      <geometry><mesh filename="file://' + str(mesh) +
              '"/></geometry>\n    </collision>')
    robot = variant_robot(tmp_path, [beside])
    assert 'BVHModelOBBRSS' in [type(g.geometry).__name__
                                for g in robot.collision_model.geometryObjects]
    assert arm_chain(robot).segment_radii[2] == 0.045      # the cylinder's: the mesh adds 0
    alone = ('<geometry><cylinder radius="0.045" length="0.3922"/></geometry>',
             '<geometry><mesh filename="file://' + str(mesh) + '"/></geometry>')
    with pytest.raises(RobotDescriptionError) as refused:
        variant_robot(tmp_path, [alone])
    assert "names 'forearm_link', which has collision shapes ['BVHModelOBBRSS'] in " \
        'robot.urdf; expected a box, cylinder or sphere' in str(refused.value)

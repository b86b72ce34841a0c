"""Batched forward kinematics against pinocchio."""

from bpo_ros.core.kinematics import arm_chain, forward_kinematics, manipulability
import numpy as np
import pinocchio as pin


def test_batch_fk_and_manipulability_match_pinocchio(reference_robot):
    robot = reference_robot
    chain = arm_chain(robot)
    rng = np.random.default_rng(7)
    q = rng.uniform(-np.pi, np.pi, (40, 6))
    fk = forward_kinematics(chain, q, with_joint_poses=True)
    model, data = robot.model, robot.model.createData()
    tool, mount = model.getFrameId('tool0'), model.getFrameId('arm_mount')
    for i in range(len(q)):
        full = robot.configuration(q[i], 0.25)
        pin.framesForwardKinematics(model, data, full)
        mount_T_tool = (data.oMf[mount].inverse() * data.oMf[tool]).homogeneous
        assert np.allclose(fk.tool_poses[i], mount_T_tool, atol=1e-12)
        jacobian = pin.computeFrameJacobian(model, data, full, tool,
                                            pin.LOCAL_WORLD_ALIGNED)[:, robot.arm_q_indices]
        assert np.isclose(manipulability(fk.jacobian[i]),
                          np.sqrt(abs(np.linalg.det(jacobian @ jacobian.T))), atol=1e-12)
        wrist = model.getFrameId('wrist_2_link')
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

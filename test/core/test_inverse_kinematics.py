"""
Disc IK against an oracle that shares none of its code: the published UR5e DH parameters.

Targets come from the textbook DH product at random joint values (FK -> IK round trips);
every answer is checked with the same product, so an IK that reports a success it did
not have fails here, and so does one that refuses what it can reach.
"""

import math

from bpo_ros.core.inverse_kinematics import DiscIk, IkOptions
import numpy as np
import pinocchio as pin
import pytest

from .test_robot import dh_flange

#: The reference robot's tool point on the flange's z axis [m] (robot.urdf).
TOOL_OFFSET_M = 0.15
#: Farthest the tool point gets from the shoulder joint: every link stretched out [m].
REACH_M = 0.425 + 0.3922 + 0.1333 + 0.0997 + 0.0996 + TOOL_OFFSET_M


def tool_in_base(robot, q, lift_m):
    """Tool point and approach axis in base_link by the DH product (no pinocchio)."""
    mount_T_flange = dh_flange(q)
    base_T_flange = robot.base_T_mount(lift_m) @ mount_T_flange
    approach = base_T_flange[:3, 2]
    return base_T_flange[:3, 3] + TOOL_OFFSET_M * approach, approach


def self_colliding(robot, q, lift_m):
    data, geometry_data = robot.model.createData(), pin.GeometryData(robot.collision_model)
    return pin.computeCollisions(robot.model, data, robot.collision_model, geometry_data,
                                 robot.configuration(np.asarray(q), lift_m), True)


def angle_deg(a, b):
    return math.degrees(math.acos(float(np.clip(a @ b / np.linalg.norm(b), -1.0, 1.0))))


def random_free_configurations(robot, lift_m, count, seed):
    """Joint values inside the limits, clear of self-collision by a margin of 0.3 rad."""
    rng = np.random.default_rng(seed)
    found = []
    while len(found) < count:
        q = rng.uniform(-math.pi, math.pi, 6)
        q[2] = rng.uniform(-2.5, 2.5)
        near = q + rng.uniform(-0.3, 0.3, (6, 6))
        if not any(self_colliding(robot, p, lift_m) for p in np.vstack([q, near])):
            found.append(q)
    return np.array(found)


@pytest.mark.parametrize('lift_m', [0.0, 0.35])
def test_fk_ik_round_trips_from_random_configurations(reference_robot, lift_m):
    robot = reference_robot
    options = IkOptions()
    solver = DiscIk(robot, lift_m, options)
    rng = np.random.default_rng(7)
    for q_true in random_free_configurations(robot, lift_m, 12, seed=int(lift_m * 100)):
        target, approach = tool_in_base(robot, q_true, lift_m)
        # Tilt the asked direction inside the cone: the IK must accept it as it is.
        tilt = np.cross(approach, rng.normal(size=3))
        direction = approach + math.tan(math.radians(10.0)) * tilt / np.linalg.norm(tilt)
        seed = q_true + rng.normal(0.0, 0.1, 6)
        solution = solver.solve(target, direction, seed[None])
        assert solution.success, (q_true, solution)
        low, high = robot.arm_joint_limits[:, 0], robot.arm_joint_limits[:, 1]
        assert np.all(solution.arm_q >= low) and np.all(solution.arm_q <= high)
        reached, reached_approach = tool_in_base(robot, solution.arm_q, lift_m)
        error_m = np.linalg.norm(reached - target)
        assert error_m <= options.position_tolerance_m
        assert angle_deg(reached_approach, direction) <= options.approach_cone_deg
        # What it reports is what the oracle measures.
        assert solution.position_error_m == pytest.approx(error_m, abs=1e-7)
        assert solution.approach_angle_deg == pytest.approx(
            angle_deg(reached_approach, direction), abs=1e-5)
        assert not solution.self_collision
        assert not self_colliding(robot, solution.arm_q, lift_m)


def test_the_asked_lift_is_the_one_solved_for(reference_robot):
    robot = reference_robot
    q_true = random_free_configurations(robot, 0.4, 1, seed=3)[0]
    target, approach = tool_in_base(robot, q_true, 0.4)
    assert DiscIk(robot, 0.4).solve(target, approach, q_true[None]).success
    # The same target 0.4 m higher than the lift puts it is another problem: seeded at the
    # answer for the other lift, the solver must move the arm (or fail), not agree.
    solution = DiscIk(robot, 0.0).solve(target, approach, q_true[None])
    reached, _ = tool_in_base(robot, solution.arm_q, 0.0)
    assert solution.success == (np.linalg.norm(reached - target) <= 0.005)
    assert not np.allclose(solution.arm_q, q_true)


def test_a_target_beyond_the_stretched_arm_is_refused(reference_robot):
    robot = reference_robot
    shoulder = robot.base_T_mount(0.2)[:3, 3] + [0.0, 0.0, 0.1625]
    solver = DiscIk(robot, 0.2)
    seeds = random_free_configurations(robot, 0.2, 3, seed=11)
    for heading in np.linspace(0.0, 2.0 * math.pi, 5, endpoint=False):
        outward = np.array([math.cos(heading), math.sin(heading), -0.3])
        outward /= np.linalg.norm(outward)
        # Out of reach by 5 cm; the approach asked is along the stretched arm, so only
        # the position can be missed.
        target = shoulder + (REACH_M + 0.05) * outward
        solution = solver.solve(target, outward, seeds)
        assert not solution.success
        reached, _ = tool_in_base(robot, solution.arm_q, 0.2)
        assert solution.position_error_m == pytest.approx(np.linalg.norm(reached - target),
                                                          abs=1e-7)
        assert solution.position_error_m >= 0.05 - 1e-6


def test_an_approach_outside_the_cone_is_refused(reference_robot):
    robot = reference_robot
    q_true = random_free_configurations(robot, 0.1, 1, seed=5)[0]
    target, approach = tool_in_base(robot, q_true, 0.1)
    # A cone of 0.5 deg around a direction 30 deg off the one found: refused when the
    # solver is not allowed to move (no iterations), and the angle is the oracle's.
    tilt = np.cross(approach, [0.3, -0.5, 0.8])
    direction = approach + math.tan(math.radians(30.0)) * tilt / np.linalg.norm(tilt)
    frozen = DiscIk(robot, 0.1, IkOptions(approach_cone_deg=25.0, max_iterations=0))
    solution = frozen.solve(target, direction, q_true[None])
    assert not solution.success
    assert solution.position_error_m == pytest.approx(0.0, abs=1e-7)
    assert solution.approach_angle_deg == pytest.approx(30.0, abs=1e-4)
    wide = DiscIk(robot, 0.1, IkOptions(approach_cone_deg=31.0, max_iterations=0))
    assert wide.solve(target, direction, q_true[None]).success


def test_a_self_colliding_answer_is_refused(reference_robot):
    robot = reference_robot
    folded = np.array([0.0, -math.pi / 2, math.pi, 0.0, 0.0, 0.0])   # forearm on the shoulder
    assert self_colliding(robot, folded, 0.3)
    target, approach = tool_in_base(robot, folded, 0.3)
    solution = DiscIk(robot, 0.3, IkOptions(max_iterations=0)).solve(target, approach,
                                                                     folded[None])
    assert solution.position_error_m <= 1e-6
    assert solution.self_collision and not solution.success


def test_seeds_are_tried_in_order_until_one_succeeds(reference_robot):
    robot = reference_robot
    q_true = random_free_configurations(robot, 0.2, 1, seed=8)[0]
    target, approach = tool_in_base(robot, q_true, 0.2)
    solver = DiscIk(robot, 0.2, IkOptions(max_iterations=0))
    far = q_true + np.array([1.5, -1.0, 0.8, 0.5, 0.0, 0.0])
    # The first seed (no iterations) misses; the second is the answer itself.
    solution = solver.solve(target, approach, np.array([far, q_true]))
    assert solution.success and np.allclose(solution.arm_q, q_true)
    # All seeds missing: the closest miss is reported.
    farther = q_true + np.array([2.5, -1.5, 1.2, 0.5, 0.0, 0.0])
    misses = [solver.solve(target, approach, s[None]) for s in (farther, far)]
    both = solver.solve(target, approach, np.array([farther, far]))
    assert not both.success
    assert both.position_error_m == pytest.approx(min(m.position_error_m for m in misses))


def test_seeds_outside_the_limits_are_brought_inside(reference_robot):
    robot = reference_robot
    q_true = random_free_configurations(robot, 0.0, 1, seed=9)[0]
    target, approach = tool_in_base(robot, q_true, 0.0)
    # Joints with a turn or more of travel (all of this arm's) wrap: the same pose.
    wrapped = q_true + np.array([4 * math.pi, -4 * math.pi, 0.0, 4 * math.pi, 0.0, 0.0])
    solution = DiscIk(robot, 0.0, IkOptions(max_iterations=0)).solve(target, approach,
                                                                     wrapped[None])
    assert solution.success
    low, high = robot.arm_joint_limits[:, 0], robot.arm_joint_limits[:, 1]
    assert np.all(solution.arm_q >= low) and np.all(solution.arm_q <= high)
    turns = (solution.arm_q - q_true) / (2 * math.pi)
    assert np.allclose(turns, np.round(turns)) and np.all(np.abs(turns) <= 1 + 1e-9)
    beyond = q_true.copy()
    beyond[2] = 5.0
    clipped = DiscIk(robot, 0.0, IkOptions(max_iterations=0)).solve(target, approach,
                                                                    beyond[None])
    assert clipped.arm_q[2] == pytest.approx(5.0 - 2 * math.pi)


def test_an_approach_off_by_30_deg_is_turned_into_the_cone(reference_robot):
    robot = reference_robot
    for seed in range(4):
        q_true = random_free_configurations(robot, 0.1, 1, seed=30 + seed)[0]
        target, approach = tool_in_base(robot, q_true, 0.1)
        tilt = np.cross(approach, np.random.default_rng(seed).normal(size=3))
        direction = approach + math.tan(math.radians(30.0)) * tilt / np.linalg.norm(tilt)
        solution = DiscIk(robot, 0.1).solve(target, direction, q_true[None])
        assert solution.success
        reached, reached_approach = tool_in_base(robot, solution.arm_q, 0.1)
        assert np.linalg.norm(reached - target) <= 0.005
        assert angle_deg(reached_approach, direction) <= 20.0


def test_a_seed_approaching_from_the_opposite_side_is_turned_round(reference_robot):
    robot = reference_robot
    for seed in range(4):
        q_true = random_free_configurations(robot, 0.2, 1, seed=40 + seed)[0]
        target, approach = tool_in_base(robot, q_true, 0.2)
        # Half a turn of wrist 2 (its axis is across the approach) flips the approach
        # exactly: the solver starts 180 deg off, where the turning axis is undefined.
        flipped = q_true + [0.0, 0.0, 0.0, 0.0, math.pi, 0.0]
        _, start = tool_in_base(robot, flipped, 0.2)
        assert start @ approach == pytest.approx(-1.0)
        solution = DiscIk(robot, 0.2).solve(target, approach, flipped[None])
        reached, reached_approach = tool_in_base(robot, solution.arm_q, 0.2)
        assert solution.success
        assert np.linalg.norm(reached - target) <= 0.005
        assert angle_deg(reached_approach, approach) <= 20.0


def test_joint_steps_are_limited(reference_robot):
    robot = reference_robot
    q_true = random_free_configurations(robot, 0.0, 1, seed=50)[0]
    target, approach = tool_in_base(robot, q_true, 0.0)
    seed = q_true + [0.5, -0.5, 0.5, 0.0, 0.0, 0.0]
    options = IkOptions(max_iterations=10, max_step_rad=0.01)
    solution = DiscIk(robot, 0.0, options).solve(target, approach, seed[None])
    moved = np.abs(solution.arm_q - seed)
    assert np.all(moved <= 10 * 0.01 + 1e-9) and moved.max() > 0.05
    assert not solution.success


def test_limited_joints_stop_and_full_turn_joints_wrap(tmp_path):
    from bpo_ros.core.robot import load_robot
    from ..conftest import DATA
    # The planar test arm with its yaw joint given one turn off centre and its last
    # pitch joint less than a turn.
    urdf = (DATA / 'planar_robot.urdf').read_text()
    full = 'lower="-3.141592653589793" upper="3.141592653589793"'
    assert urdf.count(full) == 3
    urdf = urdf.replace(full, f'lower="-1.0" upper="{2 * math.pi - 1.0}"', 1)
    head, _, tail = urdf.rpartition(full)
    urdf = head + 'lower="-1.0" upper="2.0"' + tail
    (tmp_path / 'planar_robot.urdf').write_text(urdf)
    (tmp_path / 'planar_robot.yaml').write_text((DATA / 'planar_robot.yaml').read_text())
    robot = load_robot(tmp_path / 'planar_robot.yaml')
    solver = DiscIk(robot, 0.0, IkOptions(max_iterations=0))
    target, direction = np.array([0.3, 0.0, 0.3]), np.array([1.0, 0.0, 0.0])
    q = solver.solve(target, direction, np.array([[7.0, 0.5, 2.5]])).arm_q
    assert q[0] == pytest.approx(-1.0 + math.fmod(8.0, 2 * math.pi))    # wrapped
    assert q[1] == pytest.approx(0.5)
    assert q[2] == pytest.approx(2.0)                                    # stopped
    assert solver.solve(target, direction, np.array([[-1.5, 0.0, -3.0]])).arm_q[[0, 2]] == \
        pytest.approx([-1.5 + 2 * math.pi, -1.0])


def test_an_approach_exactly_opposite_along_x_takes_the_other_turning_axis(reference_robot):
    robot = reference_robot
    # At zero joints the approach is -y; a quarter turn of the first joint makes it +x,
    # where the first fallback axis (x) is parallel to it too.
    seed = np.array([math.pi / 2, -0.3, 0.6, 0.0, 0.0, 0.0])
    target, approach = tool_in_base(robot, seed, 0.2)
    assert np.allclose(approach, [1.0, 0.0, 0.0])      # the pitch joints turn about it
    solution = DiscIk(robot, 0.2, IkOptions(max_iterations=1)).solve(
        target, -approach, seed[None])
    assert np.all(np.isfinite(solution.arm_q))
    assert solution.approach_angle_deg < 179.0         # it turned


def solve_in_turn(robot, lift_m, target, direction, seed, tolerances_m, iterations):
    """Solve with each tolerance in turn (a solver of its own each) until one succeeds."""
    for tolerance in tolerances_m:
        options = IkOptions(position_tolerance_m=tolerance, max_iterations=iterations)
        solution = DiscIk(robot, lift_m, options).solve(target, direction, seed[None])
        if solution.success:
            return tolerance, solution
    return None, None


def test_tiers_are_the_tolerances_solved_in_turn(reference_robot):
    """
    One solve for tiers of 1, 10 and 50 mm: the plain solves with each tolerance in turn.

    FK targets from seeds 0.3 rad off, two or three iterations: every tier (and none) is
    the answer somewhere. Each answer is the plain solve's at its tier (joints, errors),
    the DH product confirms it, and a failure at every tier is None.
    """
    robot, lift_m, tiers = reference_robot, 0.1, (0.001, 0.01, 0.05)
    rng = np.random.default_rng(3)
    seen = set()
    for iterations in (2, 3):
        solver = DiscIk(robot, lift_m, IkOptions(position_tolerance_m=tiers[0],
                                                 max_iterations=iterations))
        for q_true in random_free_configurations(robot, lift_m, 8, seed=60):
            target, direction = tool_in_base(robot, q_true, lift_m)
            seed = q_true + rng.normal(0.0, 0.3, 6)
            found = solver.solve_tiers(target, direction, seed, tiers)
            tier, expected = solve_in_turn(robot, lift_m, target, direction, seed, tiers,
                                           iterations)
            seen.add(tier)
            if tier is None:
                assert found is None
                continue
            assert found.success and np.array_equal(found.arm_q, expected.arm_q)
            assert found.position_error_m == pytest.approx(expected.position_error_m,
                                                           abs=1e-12)
            assert found.approach_angle_deg == pytest.approx(expected.approach_angle_deg,
                                                             abs=1e-9)
            reached, reached_approach = tool_in_base(robot, found.arm_q, lift_m)
            error_m = np.linalg.norm(reached - target)
            assert found.position_error_m == pytest.approx(error_m, abs=1e-7)
            assert error_m <= tier and angle_deg(reached_approach, direction) <= 20.0
            assert not self_colliding(robot, found.arm_q, lift_m)
    assert seen == {None, *tiers}


def test_a_solve_stops_at_the_first_iterate_within_half_its_tolerance(reference_robot):
    """
    Stop within half the tolerance and the aimed cone: more iterations change nothing.

    A tier of 1e-12 m that no run of 8 iterations meets leaves the 1 cm tier the answer
    of its own early stop, not of the 8th iterate.
    """
    robot, lift_m = reference_robot, 0.1
    rng = np.random.default_rng(3)
    early = stopped = 0
    for q_true in random_free_configurations(robot, lift_m, 4, seed=60):
        target, direction = tool_in_base(robot, q_true, lift_m)
        seed = q_true + rng.normal(0.0, 0.3, 6)
        short, long = (DiscIk(robot, lift_m, IkOptions(position_tolerance_m=0.01,
                                                       max_iterations=n)).solve(
            target, direction, seed[None]) for n in (8, 100))
        assert long.success and long.position_error_m <= 0.005
        # The aim is a degree inside the 20 deg cone.
        if short.position_error_m <= 0.005 and short.approach_angle_deg < 19.0:
            stopped += 1
            assert np.array_equal(short.arm_q, long.arm_q)
        tight = DiscIk(robot, lift_m, IkOptions(position_tolerance_m=1e-12, max_iterations=8))
        found = tight.solve_tiers(target, direction, seed, (1e-12, 0.01))
        tier, expected = solve_in_turn(robot, lift_m, target, direction, seed, (1e-12, 0.01), 8)
        if tier == 0.01:
            early += 1
            assert np.array_equal(found.arm_q, expected.arm_q)
            assert found.position_error_m > 1e-9     # stopped early, not polished on
    assert early >= 2 and stopped >= 2


def test_the_default_lift_is_the_lowest(reference_robot):
    """DiscIk(robot) solves at lift 0: an FK target at lift 0 is met without moving."""
    robot = reference_robot
    q_true = random_free_configurations(robot, 0.0, 1, seed=3)[0]
    target, approach = tool_in_base(robot, q_true, 0.0)
    solution = DiscIk(robot, options=IkOptions(max_iterations=0)).solve(target, approach,
                                                                        q_true[None])
    assert solution.success and solution.position_error_m <= 1e-9


def test_a_three_joint_arm_finds_its_own_poses_with_the_roll_free():
    """
    FK -> IK round trips of the planar test arm (yaw and two pitch joints).

    Three joints cannot hold a roll about the approach as well as position and approach:
    the roll must be left free (held, 12 of these 30 round trips fail). Targets and answers
    by pinocchio's forward kinematics of the arm (not the solver's loop).
    """
    from bpo_ros.core.robot import load_robot
    from ..conftest import DATA
    robot = load_robot(DATA / 'planar_robot.yaml')
    data, tool = robot.model.createData(), robot.model.getFrameId(robot.tool_link)
    axis = np.asarray(robot.approach_axis, dtype=float)

    def forward(q):
        pin.framesForwardKinematics(robot.model, data, robot.configuration(q, 0.0))
        pose = data.oMf[tool]
        return pose.translation.copy(), pose.rotation @ axis

    solver = DiscIk(robot, 0.0, IkOptions(approach_cone_deg=5.0))
    rng = np.random.default_rng(0)
    for _ in range(30):
        q_true = rng.uniform(-2.5, 2.5, 3)
        target, approach = forward(q_true)
        solution = solver.solve(target, approach, (q_true + rng.normal(0.0, 0.4, 3))[None])
        assert solution.success
        reached, reached_approach = forward(solution.arm_q)
        assert np.linalg.norm(reached - target) <= 0.005
        assert angle_deg(reached_approach, approach) <= 5.0


def test_the_compiled_jacobian_is_pinocchios(reference_robot):
    # The iteration's kinematics against pinocchio's frame Jacobian of the tool
    # (LOCAL_WORLD_ALIGNED) and placement, at random joints and two lift heights.
    from bpo_ros.core.inverse_kinematics import _tool_and_jacobian
    from bpo_ros.core.kinematics import arm_chain
    robot, chain = reference_robot, arm_chain(reference_robot)
    model, data = robot.model, robot.model.createData()
    tool = model.getFrameId(robot.tool_link)
    columns = [model.idx_vs[model.getJointId(j)] for j in robot.arm_joints]
    rng = np.random.default_rng(4)
    for lift in (0.0, 0.35):
        for q in rng.uniform(-math.pi, math.pi, (20, chain.dof)):
            expected = pin.computeFrameJacobian(model, data, robot.configuration(q, lift), tool,
                                                pin.LOCAL_WORLD_ALIGNED)[:, columns]
            jacobian = np.empty((6, chain.dof))
            point, approach = _tool_and_jacobian(
                chain.placements, chain.axes, chain.revolute, chain.last_T_tool,
                np.asarray(robot.approach_axis, dtype=float), robot.base_T_mount(lift), q,
                jacobian)
            assert np.allclose(jacobian, expected, atol=1e-12)
            assert np.allclose(point, data.oMf[tool].translation, atol=1e-12)
            assert np.allclose(approach, data.oMf[tool].rotation @ robot.approach_axis,
                               atol=1e-12)


def _random_chain(rng, revolute):
    """Return a random serial chain: joint placements, unit axes, tool and mount transforms."""
    def transform():
        rotation, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = rotation * np.sign(np.linalg.det(rotation)), \
            rng.uniform(-0.3, 0.3, 3)
        return out
    count = len(revolute)
    axes = rng.normal(size=(count, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    return (np.stack([transform() for _ in range(count)]), axes,
            np.asarray(revolute, dtype=bool), transform(), transform())


def _chain_pose(placements, axes, revolute, last_T_tool, base_T_mount, q):
    """Return the tool's transform by numpy: matrix exponentials of the joints' twists."""
    from scipy.linalg import expm
    pose = base_T_mount.copy()
    for placement, axis, turns, value in zip(placements, axes, revolute, q):
        motion = np.eye(4)
        if turns:
            x, y, z = axis
            motion[:3, :3] = expm(value * np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]]))
        else:
            motion[:3, 3] = value * axis
        pose = pose @ placement @ motion
    return pose @ last_T_tool


@pytest.mark.parametrize('revolute', [[1, 1, 1, 1, 1, 1], [1, 0, 1, 1, 0, 1], [0, 1, 0]])
def test_the_compiled_kinematics_of_any_chain_are_numpys_and_finite_differences(revolute):
    # Prismatic joints too (the reference arm has none): the tool against matrix
    # exponentials, the Jacobian against central differences of them.
    from bpo_ros.core.inverse_kinematics import _tool_and_jacobian
    rng = np.random.default_rng(len(revolute) + sum(revolute))
    placements, axes, revolute, last_T_tool, base_T_mount = _random_chain(rng, revolute)
    approach_axis = np.array([0.0, 0.0, 1.0])
    for q in rng.uniform(-math.pi, math.pi, (5, len(revolute))):
        jacobian = np.empty((6, len(q)))
        point, approach = _tool_and_jacobian(placements, axes, revolute, last_T_tool,
                                             approach_axis, base_T_mount, q, jacobian)
        pose = _chain_pose(placements, axes, revolute, last_T_tool, base_T_mount, q)
        assert np.allclose(point, pose[:3, 3], atol=1e-12)
        assert np.allclose(approach, pose[:3, :3] @ approach_axis, atol=1e-12)
        for k in range(len(q)):
            step = np.zeros(len(q))
            step[k] = 1e-6
            ahead = _chain_pose(placements, axes, revolute, last_T_tool, base_T_mount, q + step)
            behind = _chain_pose(placements, axes, revolute, last_T_tool, base_T_mount,
                                 q - step)
            linear = (ahead[:3, 3] - behind[:3, 3]) / 2e-6
            spin = (ahead[:3, :3] - behind[:3, :3]) / 2e-6 @ pose[:3, :3].T
            angular = np.array([spin[2, 1], spin[0, 2], spin[1, 0]])
            assert np.allclose(jacobian[:3, k], linear, atol=1e-7), k
            assert np.allclose(jacobian[3:, k], angular, atol=1e-7), k


def test_one_damped_least_squares_step_is_numpys(reference_robot):
    # One iteration against its formula in numpy: the task rows (the tool point's, the
    # approach's with the roll about it dropped), the damped step, its clip to the largest
    # joint step, the limits.
    from bpo_ros.core.inverse_kinematics import _damped_least_squares, _tool_and_jacobian
    from bpo_ros.core.kinematics import arm_chain
    robot, chain = reference_robot, arm_chain(reference_robot)
    approach_axis = np.asarray(robot.approach_axis, dtype=float)
    base_T_mount = robot.base_T_mount(0.2)
    low, high = robot.arm_joint_limits[:, 0].copy(), robot.arm_joint_limits[:, 1].copy()
    wraps = np.zeros(chain.dof, dtype=bool)
    rng = np.random.default_rng(11)
    for max_step in (10.0, 0.05):
        for _ in range(10):
            seed = rng.uniform(-2.0, 2.0, chain.dof)
            target = rng.uniform(-0.5, 0.5, 3) + np.array([0.5, 0.0, 0.8])
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            damping = 0.01
            jacobian = np.empty((6, chain.dof))
            point, approach = _tool_and_jacobian(
                chain.placements, chain.axes, chain.revolute, chain.last_T_tool,
                approach_axis, base_T_mount, seed, jacobian)
            axis = np.cross(approach, direction)
            angle = math.acos(np.clip(approach @ direction, -1.0, 1.0))
            error = np.concatenate([target - point, axis / np.linalg.norm(axis) * angle])
            task = np.vstack([jacobian[:3],
                              (np.eye(3) - np.outer(approach, approach)) @ jacobian[3:]])
            step = task.T @ np.linalg.solve(task @ task.T + damping * np.eye(6), error)
            step *= min(1.0, max_step / np.abs(step).max())
            expected = np.clip(seed + step, low, high)
            last_q, stopped = np.empty(chain.dof), np.zeros(1, dtype=bool)
            _damped_least_squares(
                chain.placements, chain.axes, chain.revolute, chain.last_T_tool,
                approach_axis, base_T_mount, target, direction, seed, low, high, wraps,
                np.array([-1.0]), 0.0, 1, damping, max_step, np.empty((1, chain.dof)),
                np.empty((1, 2, 3)), stopped, last_q)
            assert not stopped[0]
            assert np.allclose(last_q, expected, rtol=0, atol=1e-10)

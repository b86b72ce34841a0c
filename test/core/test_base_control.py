"""
The base's pose controller against an ideal unicycle integrated here (no shared code).

The unicycle executes each command exactly for one control period (a constant-twist arc);
the checks are on its true poses: where it ends, how fast its commands change and how far
it ever gets past the goal along the driving line.
"""

from dataclasses import dataclass
import math

from bpo_ros.core.base_control import DriveOptions, PHASES, PoseController
from bpo_ros.core.errors import ConfigurationError, InputError
import numpy as np
import pytest

GOAL = (0.7, -0.3, 0.4)
DT_S = 0.05


def angle_difference(a_rad, b_rad):
    return math.atan2(math.sin(a_rad - b_rad), math.cos(a_rad - b_rad))


def unicycle_step(pose, v_mps, w_radps, dt_s):
    x, y, yaw = pose
    if abs(w_radps) < 1e-12:
        return x + v_mps * dt_s * math.cos(yaw), y + v_mps * dt_s * math.sin(yaw), yaw
    radius = v_mps / w_radps
    end_yaw = yaw + w_radps * dt_s
    return (x + radius * (math.sin(end_yaw) - math.sin(yaw)),
            y - radius * (math.cos(end_yaw) - math.cos(yaw)), end_yaw)


@dataclass
class Run:
    """What happened: true poses, commands, control periods, phases, when done [s]."""

    poses: np.ndarray
    commands: np.ndarray
    steps_s: np.ndarray
    phases: list
    controller: PoseController
    done_at_s: float | None


def drive(start, goal=GOAL, options=DriveOptions(), limit_s=60.0, dt_s=DT_S,
          noise=(0.0, 0.0), rng=None):
    """Run controller and unicycle until the controller is done or time is up."""
    controller = PoseController(goal, options)
    pose = tuple(start)
    poses, commands, steps, phases = [pose], [], [], []
    t_s, done_at_s = 0.0, None
    while t_s < limit_s:
        step_s = dt_s() if callable(dt_s) else dt_s
        estimate = pose
        if rng is not None:
            estimate = (pose[0] + rng.normal(0.0, noise[0]), pose[1] + rng.normal(0.0, noise[0]),
                        pose[2] + rng.normal(0.0, noise[1]))
        command = controller.update(estimate, step_s)
        assert controller.phase in PHASES, controller.phase
        commands.append(command)
        steps.append(step_s)
        if not phases or phases[-1] != controller.phase:
            phases.append(controller.phase)
        if controller.done:
            done_at_s = t_s
            break
        pose = unicycle_step(pose, *command, step_s)
        poses.append(pose)
        t_s += step_s
    return Run(np.array(poses), np.array(commands), np.array(steps), phases, controller,
               done_at_s)


def ring_of_starts(radii_m=(0.004, 0.05, 0.4, 2.0), positions=12, headings=8):
    starts = []
    for radius in radii_m:
        for a in np.linspace(0.0, 2.0 * math.pi, positions, endpoint=False):
            for yaw in np.linspace(-math.pi, math.pi, headings, endpoint=False):
                starts.append((GOAL[0] + radius * math.cos(a), GOAL[1] + radius * math.sin(a),
                               GOAL[2] + yaw))
    return starts


def time_bound_s(start, options=DriveOptions()):
    """Half-turn, drive, half-turn at full speed, each with time to speed up and stop, + 3 s."""
    distance = math.hypot(GOAL[0] - start[0], GOAL[1] - start[1])
    return distance / options.max_linear_speed_mps + \
        2.0 * math.pi / options.max_angular_speed_radps + \
        2.0 * options.max_linear_speed_mps / options.max_linear_acceleration_mps2 + \
        4.0 * options.max_angular_speed_radps / options.max_angular_acceleration_radps2 + 3.0


def lateral_m(poses, start):
    """Distance of each pose from the straight line through start and goal."""
    line = np.array(GOAL[:2]) - start[:2]
    line /= np.linalg.norm(line)
    return np.abs((poses[:, :2] - start[:2]) @ [-line[1], line[0]])


@pytest.mark.parametrize('start', ring_of_starts())
def test_converges_from_all_around_the_goal(start):
    options = DriveOptions()
    run = drive(start)
    assert run.done_at_s is not None and run.done_at_s < time_bound_s(start), run.phases
    end = run.poses[-1]
    assert math.hypot(end[0] - GOAL[0], end[1] - GOAL[1]) <= options.position_tolerance_m
    assert abs(angle_difference(end[2], GOAL[2])) <= options.yaw_tolerance_rad
    assert tuple(run.commands[-1]) == (0.0, 0.0)
    # Turn on the spot, then a straight segment.
    if math.hypot(GOAL[0] - start[0], GOAL[1] - start[1]) > options.position_tolerance_m:
        assert lateral_m(run.poses, start).max() <= 0.25 * options.position_tolerance_m


def test_the_way_with_less_turning_in_all_is_taken():
    """Goal 1 m to the left, facing right: backwards after a quarter turn, not three."""
    start = (GOAL[0], GOAL[1] - 1.0, 0.0)
    goal = (GOAL[0], GOAL[1], -math.pi / 2)
    run = drive(start, goal=goal)
    assert run.controller.done and run.commands[:, 0].min() < -0.25
    assert np.abs(np.diff(np.unwrap(run.poses[:, 2]))).sum() < math.pi / 2 + 0.1


def test_goal_straight_behind_is_reached_backwards_without_turning_round():
    # 1 m ahead of the goal, facing the goal's way: the goal is straight behind.
    start = (GOAL[0] + math.cos(GOAL[2]), GOAL[1] + math.sin(GOAL[2]), GOAL[2])
    run = drive(start)
    assert run.controller.done
    assert np.max(np.abs([angle_difference(yaw, GOAL[2]) for yaw in run.poses[:, 2]])) < 0.06
    assert run.commands[:, 0].min() < -0.25 and run.commands[:, 0].max() <= 0.0
    # Not allowed to reverse, it turns round instead, twice.
    run = drive(start, options=DriveOptions(allow_reverse=False))
    assert run.controller.done and run.commands[:, 0].min() >= 0.0
    assert np.max(np.abs([angle_difference(yaw, GOAL[2]) for yaw in run.poses[:, 2]])) > 3.0


@pytest.mark.parametrize('yaw_offset_rad', [0.01, -0.3, 1.5, math.pi - 0.01, -2.5])
def test_a_pure_rotation_turns_on_the_spot(yaw_offset_rad):
    start = (GOAL[0] + 0.003, GOAL[1] - 0.002, GOAL[2] + yaw_offset_rad)
    run = drive(start)
    assert run.controller.done and run.done_at_s < 8.0
    assert np.all(run.commands[:, 0] == 0.0)
    assert abs(angle_difference(run.poses[-1, 2], GOAL[2])) <= DriveOptions().yaw_tolerance_rad
    # The shorter way round.
    turned = np.unwrap(run.poses[:, 2]) - run.poses[0, 2]
    assert np.sign(turned[-1]) == -np.sign(yaw_offset_rad)
    assert np.max(np.abs(turned)) <= abs(yaw_offset_rad) + DriveOptions().yaw_tolerance_rad


@pytest.mark.parametrize('options', [
    DriveOptions(),
    DriveOptions(max_linear_speed_mps=0.5, max_angular_speed_radps=1.5,
                 max_linear_acceleration_mps2=0.2, max_angular_acceleration_radps2=0.5),
    DriveOptions(max_linear_speed_mps=0.1, max_linear_acceleration_mps2=2.0,
                 position_tolerance_m=0.005, yaw_tolerance_rad=0.005)])
def test_commands_keep_the_speed_and_acceleration_limits(options):
    rng = np.random.default_rng(1)
    fastest_mps = 0.0
    for start in ring_of_starts(radii_m=(0.3, 1.5), positions=6, headings=4):
        run = drive(start, options=options, dt_s=lambda: float(rng.uniform(0.01, 0.1)))
        assert run.controller.done and tuple(run.commands[-1]) == (0.0, 0.0)
        v, w, steps = run.commands[:, 0], run.commands[:, 1], run.steps_s
        assert np.all(np.abs(v) <= options.max_linear_speed_mps + 1e-12)
        assert np.all(np.abs(w) <= options.max_angular_speed_radps + 1e-12)
        # From rest, then from each command to the next.
        dv = np.abs(np.diff(np.concatenate([[0.0], v])))
        dw = np.abs(np.diff(np.concatenate([[0.0], w])))
        assert np.all(dv <= options.max_linear_acceleration_mps2 * steps + 1e-12)
        assert np.all(dw <= options.max_angular_acceleration_radps2 * steps + 1e-12)
        fastest_mps = max(fastest_mps, np.abs(v).max())
    assert fastest_mps > 0.9 * options.max_linear_speed_mps     # the limits are reached


@pytest.mark.parametrize('dt_s', [0.02, 0.05, 0.1])
def test_the_base_never_passes_the_goal_along_the_driving_line(dt_s):
    """A fixture just beyond the goal (the counter the robot parks at) is never touched."""
    tolerance = DriveOptions().position_tolerance_m
    for start in ring_of_starts(radii_m=(0.05, 0.4, 2.0), positions=12, headings=4):
        run = drive(start, dt_s=dt_s)
        assert run.controller.done
        line = np.array(GOAL[:2]) - start[:2]
        line /= np.linalg.norm(line)
        beyond_m = (run.poses[:, :2] - GOAL[:2]) @ line
        assert beyond_m.max() <= tolerance, (start, beyond_m.max())


@pytest.mark.parametrize('seed', range(12))
def test_converges_with_a_noisy_pose_estimate(seed):
    """Estimate noise 5 mm, 0.003 rad; done in bounded time, close to the goal really."""
    rng = np.random.default_rng(seed)
    starts = ring_of_starts(radii_m=(1.0,), positions=4, headings=3)
    start = starts[seed % len(starts)]
    run = drive(start, noise=(0.005, 0.003), rng=rng)
    assert run.done_at_s is not None and run.done_at_s < time_bound_s(start)
    # Noise a few centimetres from the goal is not taken for a reason to drive again.
    assert run.phases.count('drive') <= 2, run.phases
    end = run.poses[-1]
    # What the estimate allows: the tolerance plus three standard deviations.
    assert math.hypot(end[0] - GOAL[0], end[1] - GOAL[1]) <= 0.01 + 3 * 0.005
    assert abs(angle_difference(end[2], GOAL[2])) <= 0.0175 + 3 * 0.003


def test_a_displaced_base_drives_again():
    start = (GOAL[0] - 1.0, GOAL[1], 0.0)
    controller = PoseController(GOAL)
    pose = start
    for _ in range(2000):
        pose = unicycle_step(pose, *controller.update(pose, DT_S), DT_S)
        if controller.done:
            break
    assert controller.done
    # Within the re-entry bound nothing moves; beyond it the drive starts over.
    nudged = (pose[0] + 0.02, pose[1], pose[2] + 0.04)
    assert controller.update(nudged, DT_S) == (0.0, 0.0) and controller.done
    # Turned beyond the re-entry bound: it turns back on the spot.
    turned = (pose[0], pose[1], pose[2] + 0.1)
    assert controller.update(turned, DT_S)[1] < 0.0      # turning back from this update on
    for _ in range(200):
        command = controller.update(turned, DT_S)
        assert command[0] == 0.0 and controller.phase in PHASES
        turned = unicycle_step(turned, *command, DT_S)
        if controller.done:
            break
    assert controller.done and abs(angle_difference(turned[2], GOAL[2])) <= 0.0175
    pushed = (pose[0] + 0.08, pose[1] - 0.05, pose[2])
    phases = set()
    for _ in range(2000):
        pushed = unicycle_step(pushed, *controller.update(pushed, DT_S), DT_S)
        assert controller.phase in PHASES
        phases.add(controller.phase)
        if controller.done:
            break
    assert controller.done and {'turn_to_path', 'drive', 'turn_to_goal'} <= phases
    assert math.hypot(pushed[0] - GOAL[0], pushed[1] - GOAL[1]) <= 0.01


def test_an_estimate_jumping_sideways_mid_drive_stops_the_drive_for_a_turn():
    """A localisation fix 0.6 m to the side: brake, turn on the spot, drive on; no arc."""
    controller = PoseController(GOAL)
    pose = (GOAL[0] - 2.0, GOAL[1], 0.0)
    offset_y_m, phases, speeds, turning_at_speed = 0.0, [], [], []
    for step in range(3000):
        if controller.phase == 'drive' and pose[0] > GOAL[0] - 1.2:
            offset_y_m = 0.6        # from now on the estimate is 0.6 m further left
        command = controller.update((pose[0], pose[1] + offset_y_m, pose[2]), DT_S)
        assert controller.phase in PHASES
        if not phases or phases[-1] != controller.phase:
            phases.append(controller.phase)
        speeds.append(command[0])
        if controller.phase == 'turn_to_path' and command[0] != 0.0:
            turning_at_speed.append(command)
        pose = unicycle_step(pose, *command, DT_S)
        if controller.done:
            break
    assert phases == ['drive', 'turn_to_path', 'drive', 'turn_to_goal', 'done']
    assert math.hypot(pose[0] - GOAL[0], pose[1] + offset_y_m - GOAL[1]) <= 0.01
    # It came to rest between the two drives.
    second_turn = [i for i in range(1, len(speeds)) if speeds[i - 1] != 0.0 and speeds[i] == 0.0]
    assert second_turn
    # It braked on the line before turning: the turn is on the spot, not an arc.
    assert not turning_at_speed, turning_at_speed[:3]


def test_phases_in_order():
    run = drive((GOAL[0] - 1.0, GOAL[1] + 1.0, -2.0))
    assert run.phases == ['turn_to_path', 'drive', 'turn_to_goal', 'done']


def test_bad_options_and_inputs_are_refused():
    with pytest.raises(ConfigurationError, match='max_linear_speed_mps = -0.1'):
        DriveOptions(max_linear_speed_mps=-0.1)
    with pytest.raises(ConfigurationError, match='yaw_tolerance_rad'):
        DriveOptions(yaw_tolerance_rad=float('nan'))
    with pytest.raises(ConfigurationError, match='allow_reverse'):
        DriveOptions(allow_reverse='yes')
    with pytest.raises(InputError) as refused:
        PoseController((0.0, float('inf'), 0.0))
    assert str(refused.value) == 'goal = (0.0, inf, 0.0); expected finite numbers'
    with pytest.raises(ConfigurationError) as refused:
        PoseController(GOAL, {'max_linear_speed_mps': 0.3})
    assert str(refused.value) == \
        "options = {'max_linear_speed_mps': 0.3}; expected DriveOptions"
    controller = PoseController(GOAL)
    with pytest.raises(InputError) as refused:
        controller.update((0.0, 0.0), DT_S)
    assert str(refused.value) == 'pose = (0.0, 0.0); expected (x [m], y [m], yaw [rad])'
    for dt_s in (-0.1, float('nan'), float('inf'), True, '0.1', None):
        with pytest.raises(InputError) as refused:
            controller.update((0.0, 0.0, 0.0), dt_s)
        assert str(refused.value) == f'dt_s = {dt_s!r}; expected a finite number >= 0 [s]'
    # No time since the last update is a cycle too (nothing may change).
    assert controller.update((0.0, 0.0, 0.0), 0.0) == (0.0, 0.0)
    assert controller.update((0.0, 0.0, 0.0), 1) != (0.0, 0.0)


#: Each option's declared range (bpo_ros.core.base_control.DriveOptions, config/execution.yaml).
OPTION_RANGES = {'max_linear_speed_mps': (1e-6, 10.0), 'max_angular_speed_radps': (1e-6, 20.0),
                 'max_linear_acceleration_mps2': (1e-6, 50.0),
                 'max_angular_acceleration_radps2': (1e-6, 100.0),
                 'position_tolerance_m': (1e-6, 1.0), 'yaw_tolerance_rad': (1e-6, 1.0),
                 'command_lag_s': (0.0, 2.0)}


@pytest.mark.parametrize('name', sorted(OPTION_RANGES))
def test_each_option_is_taken_on_its_range_and_refused_off_it(name):
    low, high = OPTION_RANGES[name]
    for value in (low, high, (low + high) / 2, int(high)):
        assert getattr(DriveOptions(**{name: value}), name) == value
    for value in (low - max(1e-9, low * 1e-3), high * (1 + 1e-9), -1.0, float('inf'),
                  float('-inf'), float('nan'), True, '0.1', None):
        with pytest.raises(ConfigurationError) as refused:
            DriveOptions(**{name: value})
        assert str(refused.value) == (f'drive options: {name} = {value!r}; expected a number '
                                      f'in [{low}, {high}]')
    for value in (1, 0, 'true', None):
        with pytest.raises(ConfigurationError, match=f'allow_reverse = {value!r}; expected '
                                                     'true or false'):
            DriveOptions(allow_reverse=value)
    assert DriveOptions(allow_reverse=False).allow_reverse is False


@pytest.mark.parametrize('angular_acceleration', [1.5, 100.0])
def test_a_small_heading_error_is_steered_out_while_driving(angular_acceleration):
    # 0.045 rad off the bearing: under ALIGNED_HEADING_RAD, so the drive starts at once.
    # Heading correction is proportional (3 /s) where the angular deceleration allows it:
    # the error should shrink like exp(-3 t), 0.045 -> 0.002 rad in a second, whatever
    # the acceleration limit (above what the correction needs).
    options = DriveOptions(max_angular_acceleration_radps2=angular_acceleration)
    bearing = 0.4
    start = (GOAL[0] - 1.5 * math.cos(bearing), GOAL[1] - 1.5 * math.sin(bearing),
             bearing + 0.045)
    run = drive(start, goal=(GOAL[0], GOAL[1], bearing), options=options)
    assert run.phases[0] == 'drive' and run.done_at_s is not None
    poses = run.poses[:int(round(1.0 / DT_S)) + 1]
    error = [angle_difference(math.atan2(GOAL[1] - y, GOAL[0] - x), yaw) for x, y, yaw in poses]
    assert abs(error[0]) == pytest.approx(0.045)
    assert max(abs(e) for e in error[-4:]) < 0.006, error


@pytest.mark.parametrize('side', [1.0, -1.0])
def test_a_goal_straight_sideways_is_driven_to_forwards(side):
    # A quarter turn, a drive and a quarter turn back either way: as much turning
    # forwards as backwards, and the base drives backwards only when that turns less.
    goal = (0.7, -0.3, 0.0)
    run = drive((0.7, -0.3 - side * 0.5, 0.0), goal=goal)
    assert run.done_at_s is not None and run.phases[:2] == ['turn_to_path', 'drive']
    moving = run.commands[np.abs(run.commands[:, 0]) > 1e-6]
    assert len(moving) and np.all(moving[:, 0] > 0.0)
    assert np.max(np.abs(run.poses[:, 2])) == pytest.approx(math.pi / 2, abs=0.06)


def test_a_base_pushed_during_the_final_turn_goes_back_to_its_path_at_once():
    controller = PoseController(GOAL)
    pose = (GOAL[0] - 1.0, GOAL[1], 0.0)        # a straight drive, then 0.4 rad to turn
    for _ in range(2000):
        pose = unicycle_step(pose, *controller.update(pose, DT_S), DT_S)
        if controller.phase == 'turn_to_goal' and abs(angle_difference(pose[2], 0.2)) < 0.05:
            break
    assert controller.phase == 'turn_to_goal'
    # Pushed 5 tolerances along x mid-turn: beyond the re-entry bound (3 tolerances).
    pushed = (pose[0] + 0.05, pose[1], pose[2])
    controller.update(pushed, DT_S)
    assert controller.phase == 'turn_to_path'
    for _ in range(2000):
        pushed = unicycle_step(pushed, *controller.update(pushed, DT_S), DT_S)
        assert controller.phase in PHASES
        if controller.done:
            break
    assert controller.done and math.hypot(pushed[0] - GOAL[0], pushed[1] - GOAL[1]) <= 0.01
    # Pushed 2 tolerances mid-turn: within the bound, the turn goes on.
    controller = PoseController(GOAL)
    pose = (GOAL[0] - 1.0, GOAL[1], 0.0)
    for _ in range(2000):
        pose = unicycle_step(pose, *controller.update(pose, DT_S), DT_S)
        if controller.phase == 'turn_to_goal' and abs(angle_difference(pose[2], 0.2)) < 0.05:
            break
    controller.update((pose[0] + 0.02, pose[1], pose[2]), DT_S)
    assert controller.phase == 'turn_to_goal'


def test_arriving_beside_the_goal_drives_again_rather_than_turning_to_the_goal_yaw():
    # Along the driving line the goal is reached, but 2 cm to its side (2 tolerances, under
    # the re-entry bound): the position is not within tolerance, so the drive starts over.
    controller = PoseController(GOAL)
    controller.update((GOAL[0] - 0.5 * math.cos(GOAL[2]), GOAL[1] - 0.5 * math.sin(GOAL[2]),
                       GOAL[2]), DT_S)
    assert controller.phase == 'drive'
    # (Turned 0.03 rad too: a final turn would have to turn, not settle at once.)
    beside = (GOAL[0] - 0.02 * math.sin(GOAL[2]), GOAL[1] + 0.02 * math.cos(GOAL[2]),
              GOAL[2] + 0.03)
    controller.update(beside, 2 * DT_S)      # the command so far can stop within 0.1 s
    assert controller.phase == 'turn_to_path'

"""
Command lag: how the base's pose controller settles when its commands reach the base late.

The controller (:class:`~bpo_ros.core.base_control.PoseController`, default
:class:`~bpo_ros.core.base_control.DriveOptions`) closes the loop over the simulated base
(:class:`~bpo_ros.core.simulation.DiffDriveSim` with the simulator's limits, physics step
10 ms), no ROS. What the controller sees is what the execution gives it while driving:
odometry (published every 20 ms, with wheel-radius and track-width errors drawn per seed up
to 1 % / 2 %) anchored to a localisation fix taken at the start (σ 2 cm / 0.035 rad, the
simulator's default), one update per control period (50 ms ± 10 %). Each command reaches
the base ``delay`` seconds after the controller gave it (sim time: the simulator runs at
10 x the wall clock, so a 40 ms stall of the execution node is 0.4 s).

Per delay and goal, medians over the seeds: time until the controller is done for good
(it stays done, the base at rest, for 3 s + twice the delay after), the final error of the
pose estimate (the controller's own frame: the fix's error is not its to correct),
overshoot past the goal along the driving line and past the goal yaw in the last turn,
how many runs settled within 60 s and how many of those within the tolerances (1 cm, 1
degree).

    python bench/base_control_lag.py                       # delays 0 .. 0.8 s, 5 seeds
    python bench/base_control_lag.py --delays 0.4 --seeds 10
    python bench/base_control_lag.py --delays 0 0.1 --stall-s 0.4   # 10 % of updates 0.4 s late
"""

import argparse
import bisect
import math

from bpo_ros.core.base_control import DriveOptions, PoseController
from bpo_ros.core.floor_pose import wrap_angle
from bpo_ros.core.simulation import DiffDriveSim, LocalisationModel
import numpy as np

PHYSICS_STEP_S = 0.01
ODOMETRY_PERIOD_S = 0.02
CONTROL_PERIOD_S = 0.05
LIMIT_S = 60.0
CMD_VEL_TIMEOUT_S = 0.5

#: Goals from the start pose (0, 0, 0): x [m], y [m], yaw [rad].
GOALS = {
    'short 5 cm': (0.05, 0.02, 0.1),
    'medium 0.36 m': (0.3, -0.2, -0.5),
    'long 2.2 m': (2.0, 1.0, 1.2),
    'turn 0.3 rad': (0.0, 0.0, 0.3),
    'turn 2.5 rad': (0.0, 0.0, -2.5),
    'reverse 0.6 m': (-0.6, 0.05, 0.0),
}


def run(goal, delay_s: float, seed: int, options: DriveOptions = DriveOptions(),
        stall_s: float = 0.0, stall_share: float = 0.0) -> dict:
    """
    Drive to ``goal`` with commands ``delay_s`` late; return what happened.

    :param stall_s: with probability ``stall_share`` an update comes this much late (the
        controller stalled, the base holds the last command as long as the simulator's
        ``cmd_vel_timeout_s``, 0.5 s, allows).
    """
    rng = np.random.default_rng(seed)
    base = DiffDriveSim((0.0, 0.0, 0.0), linear_scale_error=rng.uniform(-0.01, 0.01),
                        angular_scale_error=rng.uniform(-0.02, 0.02))
    fix = np.array(LocalisationModel(seed=seed).fix(base.pose).pose)
    # The estimate: odometry (which starts at 0) composed onto the fix.
    c, s = math.cos(fix[2]), math.sin(fix[2])

    def estimate(odometry):
        return (fix[0] + c * odometry[0] - s * odometry[1],
                fix[1] + s * odometry[0] + c * odometry[1], wrap_angle(fix[2] + odometry[2]))

    goal_in_estimate = tuple(estimate(goal))    # the goal, where the estimate puts it
    controller = PoseController(goal_in_estimate, options)
    arrivals, commands = [0.0], [(0.0, 0.0)]    # when each command reaches the base
    t_s, next_control_s, next_odometry_s = 0.0, 0.0, 0.0
    seen = estimate(base.odometry_pose)
    previous_control_s = 0.0
    done_since_s, hold_s = None, 3.0 + 2.0 * delay_s
    start_xy = np.array(seen[:2])
    line = np.array(goal_in_estimate[:2]) - start_xy
    line = line / np.linalg.norm(line) if np.linalg.norm(line) > 1e-9 else None
    beyond_m, yaw_past, last_turn_sign, history = 0.0, 0.0, None, []
    while t_s < LIMIT_S:
        if t_s >= next_odometry_s - 1e-9:
            seen = estimate(base.odometry_pose)
            next_odometry_s += ODOMETRY_PERIOD_S
        if t_s >= next_control_s - 1e-9:
            command = controller.update(seen, t_s - previous_control_s)
            previous_control_s = t_s
            arrivals.append(t_s + delay_s)
            commands.append(command)
            next_control_s += CONTROL_PERIOD_S * rng.uniform(0.9, 1.1)
            if stall_share > 0.0 and rng.uniform() < stall_share:
                next_control_s += stall_s
            if controller.phase == 'turn_to_goal' and last_turn_sign is None:
                last_turn_sign = math.copysign(1.0, wrap_angle(goal_in_estimate[2] - seen[2]))
            if controller.done:
                done_since_s = t_s if done_since_s is None else done_since_s
            else:
                done_since_s = None
            history.append(controller.phase)
        if done_since_s is not None and t_s - done_since_s >= hold_s:
            break
        i = bisect.bisect_right(arrivals, t_s) - 1
        v, w = commands[i] if t_s - arrivals[i] <= CMD_VEL_TIMEOUT_S else (0.0, 0.0)
        base.step(v, w, PHYSICS_STEP_S)
        t_s += PHYSICS_STEP_S
        here = estimate(base.odometry_pose)
        if line is not None:
            beyond_m = max(beyond_m, float((np.array(here[:2]) - goal_in_estimate[:2]) @ line))
        yaw_error = wrap_angle(goal_in_estimate[2] - here[2])
        if last_turn_sign is not None:
            yaw_past = max(yaw_past, -last_turn_sign * yaw_error)
    end = estimate(base.odometry_pose)
    settled = done_since_s is not None and base.twist == (0.0, 0.0)
    position_error_m = math.hypot(end[0] - goal_in_estimate[0], end[1] - goal_in_estimate[1])
    yaw_error_rad = abs(wrap_angle(end[2] - goal_in_estimate[2]))
    within = settled and position_error_m <= options.position_tolerance_m and \
        yaw_error_rad <= options.yaw_tolerance_rad
    return {'settled': settled, 'within': within,
            'time_s': done_since_s if settled else math.nan,
            'position_error_m': position_error_m, 'yaw_error_rad': yaw_error_rad,
            'overshoot_m': max(beyond_m, 0.0), 'yaw_overshoot_rad': yaw_past}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--delays', type=float, nargs='+', default=[0.0, 0.1, 0.2, 0.4, 0.8])
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--stall-s', type=float, default=0.0,
                        help='updates that come this much late (a stalled controller) [s]')
    parser.add_argument('--stall-share', type=float, default=0.1,
                        help='share of the updates that stall (with --stall-s)')
    args = parser.parse_args()
    if not 1 <= args.seeds <= 1000 or any(not 0.0 <= d <= 5.0 for d in args.delays) or \
            not 0.0 <= args.stall_s <= 5.0 or not 0.0 <= args.stall_share <= 1.0:
        parser.error('--seeds 1..1000, --delays 0..5 s, --stall-s 0..5 s, --stall-share 0..1')
    print(f'{"delay s":>7}  {"goal":<14} {"settled":>7} {"in tol":>6} {"time s":>7} {"err mm":>7} '
          f'{"err mrad":>8} {"over mm":>7} {"over mrad":>9}')
    totals = {}
    for delay_s in args.delays:
        for name, goal in GOALS.items():
            runs = [run(goal, delay_s, seed, stall_s=args.stall_s,
                        stall_share=args.stall_share if args.stall_s > 0.0 else 0.0)
                    for seed in range(args.seeds)]
            settled = [r for r in runs if r['settled']]
            times = [r['time_s'] for r in settled]
            median = {key: float(np.median([r[key] for r in runs])) for key in runs[0]
                      if key not in ('settled', 'within', 'time_s')}
            totals.setdefault(delay_s, []).append(
                (len(settled), sum(r['within'] for r in runs),
                 float(np.median(times)) if times else math.nan))
            print(f'{delay_s:7.2f}  {name:<14} {len(settled):>3}/{len(runs):<3} '
                  f'{sum(r["within"] for r in runs):>6} '
                  f'{np.median(times) if times else math.nan:7.2f} '
                  f'{1e3 * median["position_error_m"]:7.1f} '
                  f'{1e3 * median["yaw_error_rad"]:8.1f} {1e3 * median["overshoot_m"]:7.1f} '
                  f'{1e3 * median["yaw_overshoot_rad"]:9.1f}')
    print('\ndelay s  settled  in tol  sum of median times s (goals that all settled)')
    for delay_s, rows in totals.items():
        n = sum(k for k, _, _ in rows)
        complete = [t for k, _, t in rows if k == args.seeds]
        print(f'{delay_s:7.2f}  {n:>3}/{args.seeds * len(rows):<3} '
              f'{sum(w for _, w, _ in rows):>6}  {sum(complete):7.2f} '
              f'({len(complete)} of {len(rows)} goals)')


if __name__ == '__main__':
    main()

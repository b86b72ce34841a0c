"""
Cancel latency of execution_node: cancel request to CANCELLED result, and to a zero twist.

Starts sim_robot and execution_node in their own processes (sim time x 10, DDS on
loopback in a domain of this run's own), makes a quick two-placement plan of a small table
in this process, then cancels ``--cancels`` goals while the base drives (half a metre to
go) and as many while the arm cleans, and prints the median and the largest wall time
from the cancel request to the CANCELLED result and to the first zero twist the node
commands after it (the target is 0.2 s).

    python bench/execution_cancel.py               # 5 cancels while driving, 5 cleaning
    python bench/execution_cancel.py --cancels 10 --replanning   # and while replanning
    python bench/execution_cancel.py --real-time-factor 1   # a real robot's message rates
    python bench/execution_cancel.py --load 2      # beside two CPU-bound processes

``--load N`` starts N processes that spin a core each (niced like nothing: the same
priority as the nodes) for the whole measurement, and prints the load average they made.

At the node tests' sim time x 10, odometry, joint_states and /clock reach the node 1 500
times a second, ten times a real robot's (50 Hz each): the harder case for its executor.
"""

import argparse
import copy
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def quick_plan():
    """Plan the core tests' small table (two placements) with the default map."""
    from bpo_ros.core.config import reachability_map_path
    from bpo_ros.core.pipeline import plan
    from bpo_ros.core.reachability import ArmReach, ReachabilityMap
    from bpo_ros.core.robot import load_robot
    from bpo_ros.nodes.conversions import plan_to_message
    from std_msgs.msg import Header
    from test.core.test_execution import QUICK, small_table
    robot = load_robot()
    result = plan(small_table(),
                  ArmReach(robot, ReachabilityMap.load(reachability_map_path('', robot), robot)),
                  QUICK, seed=1)
    return plan_to_message(result.plan, result.discs, Header(frame_id='map'),
                           result.provenance)


def one_placement(plan, discs: int, shift_y_m: float = 0.0):
    """Keep the first placement with ``discs`` discs, moved ``shift_y_m`` along y."""
    small = copy.deepcopy(plan)
    first = small.placements[0]
    first.disc_indices = list(first.disc_indices)[:discs]
    first.path_length = 0.0
    first.pose.position.y += shift_y_m
    small.placements = [first]
    return small


def cancel_once(client, goal, stage: str, twists: list, done: float = 0.2) -> dict:
    """Send ``goal``, cancel it once ``stage`` is more than ``done`` done, time the answers."""
    from bpo_interfaces.action import ExecuteBasePlacements
    feedback = []
    handle = client.wait(client.action.send_goal_async(
        goal, feedback_callback=lambda f: feedback.append(f.feedback)), 20, 'goal')
    deadline = time.monotonic() + 120
    ended = handle.get_result_async()
    while not any(f.stage == stage and f.stage_progress > done for f in feedback):
        if ended.done():
            # Not cancelled but ended: say how, rather than wait out the deadline.
            result = ended.result().result
            raise RuntimeError(f'the goal ended (error code {result.error_code}: '
                               f'{result.error_msg}) before {stage}')
        if time.monotonic() > deadline:
            raise RuntimeError(f'no {stage} within 120 s')
        time.sleep(0.001)
    asked = time.monotonic()
    cancel = handle.cancel_goal_async()
    result = client.wait(ended, 20, 'cancelled result').result
    answered = time.monotonic() - asked
    client.wait(cancel, 5, 'cancel response')
    deadline = time.monotonic() + 2.0
    zero = None
    while zero is None and time.monotonic() < deadline:
        zero = next((t - asked for t, v, w in list(twists) if t > asked and v == 0 and w == 0),
                    None)
        time.sleep(0.005)
    return {'stage': stage, 'result_s': answered, 'zero_twist_s': zero,
            'cancelled': result.error_code == ExecuteBasePlacements.Result.CANCELLED}


#: Seconds the CPU-bound processes run before the first cancel (the 1-minute load
#: average then shows most of them).
LOAD_SETTLE_S = 30.0
#: A CPU-bound process: a core's worth of load, nothing else.
SPIN = 'while True:\n    pass\n'


def spinners(count: int) -> list:
    """Start ``count`` processes that each keep a core busy (stopped by the caller)."""
    return [subprocess.Popen([sys.executable, '-c', SPIN]) for _ in range(count)]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cancels', type=int, default=5, help='per stage (>= 1)')
    parser.add_argument('--replanning', action='store_true',
                        help='also cancel while the sweep is replanned (IK, seconds)')
    parser.add_argument('--real-time-factor', type=float, default=10.0,
                        help="sim_robot's (the node tests' 10; 1 = a real robot's message "
                             'rates)')
    parser.add_argument('--load', type=int, default=0,
                        help='CPU-bound processes running beside the nodes (0..16)')
    parser.add_argument('--json', type=Path,
                        default=ROOT / 'bench' / 'results' / 'execution_cancel.json')
    arguments = parser.parse_args(argv)
    if not 0 <= arguments.load <= 16:
        parser.error(f'--load {arguments.load}: expected 0 to 16 processes')
    from bpo_ros.cli.ros_domain import claim_domain
    claim_domain(50, 101)           # loopback only, a domain of this run's own
    from bpo_interfaces.action import ExecuteBasePlacements
    from bpo_ros.testing.ros_client import SpinningClient
    from geometry_msgs.msg import TwistStamped
    from test.nodes.conftest import NodeProcess
    # The node tests' settings: sim time x 10, timeouts that allow a loaded machine.
    from test.nodes.test_execution_node import SIM, SIM_TIME
    folder = Path(tempfile.mkdtemp(prefix='execution_cancel_'))
    (folder / 'sim.yaml').write_text(SIM.replace(
        'real_time_factor: 10.0', f'real_time_factor: {arguments.real_time_factor}'))
    (folder / 'sim_time.yaml').write_text(SIM_TIME)
    # A progress record of this run's own: nothing of another run is resumed.
    (folder / 'progress.yaml').write_text(
        f"execution_node:\n  ros__parameters:\n    data_directory: '{folder / 'progress'}'\n")
    config = ROOT / 'config'
    sim = NodeProcess('bpo_ros.nodes.sim_robot', [config / 'sim_robot.yaml',
                                                  folder / 'sim.yaml'], folder / 'sim.log')
    execution = NodeProcess('bpo_ros.nodes.execution', [config / 'execution.yaml',
                                                        folder / 'sim_time.yaml',
                                                        folder / 'progress.yaml'],
                            folder / 'execution.log')
    client, load = None, []
    try:
        plan = quick_plan()
        load = spinners(arguments.load)
        if load:
            time.sleep(LOAD_SETTLE_S)
        load_before = os.getloadavg()[0]
        client = SpinningClient('execution_cancel_bench')
        twists = []
        client.node.create_subscription(
            TwistStamped, 'diff_drive_controller/cmd_vel',
            lambda m: twists.append((time.monotonic(), m.twist.linear.x, m.twist.angular.z)),
            100)
        # Its requests are sent holding the spinning thread (bpo_ros.testing.ros_client).
        client.action = client.action_client(ExecuteBasePlacements, 'execute_base_placements')
        if not client.action.wait_for_server(timeout_sec=60):
            raise RuntimeError(execution.output())
        runs = []
        for k in range(max(1, arguments.cancels)):
            # Back and forth between the placement and half a metre behind it.
            goal = ExecuteBasePlacements.Goal(plan=one_placement(plan, 2, -0.5 * (k % 2 == 0)))
            runs.append(cancel_once(client, goal, 'driving', twists))
        for _ in range(max(1, arguments.cancels)):
            goal = ExecuteBasePlacements.Goal(plan=one_placement(plan, 40))
            runs.append(cancel_once(client, goal, 'cleaning', twists))
        if arguments.replanning:
            for _ in range(max(1, arguments.cancels)):
                goal = ExecuteBasePlacements.Goal(plan=one_placement(plan, 40))
                runs.append(cancel_once(client, goal, 'replanning', twists, done=-1.0))
        load_after = os.getloadavg()[0]
    finally:
        for process in load:
            process.kill()
            process.wait()
        if client is not None:
            client.close()
        execution.stop()
        sim.stop()
    print(f'{arguments.load} CPU-bound process(es) beside the nodes; load average (1 min) '
          f'{load_before:.1f} at the first cancel, {load_after:.1f} at the last')
    figures = {}
    for stage in ('driving', 'cleaning', 'replanning'):
        mine = [r for r in runs if r['stage'] == stage]
        if not mine:
            continue
        results = [r['result_s'] for r in mine]
        zeros = [r['zero_twist_s'] for r in mine if r['zero_twist_s'] is not None]
        figures[stage] = {'cancels': len(mine), 'all_cancelled': all(r['cancelled'] for r in mine),
                          'result_median_s': statistics.median(results),
                          'result_max_s': max(results),
                          'zero_twist_median_s': statistics.median(zeros) if zeros else None,
                          'zero_twist_max_s': max(zeros) if zeros else None}
        f = figures[stage]
        print(f'{stage:9s} {len(mine)} cancels (all CANCELLED: {f["all_cancelled"]}): result '
              f'median {f["result_median_s"]:.3f} s, max {f["result_max_s"]:.3f} s; zero twist '
              f'median {f["zero_twist_median_s"] or float("nan"):.3f} s, max '
              f'{f["zero_twist_max_s"] or float("nan"):.3f} s')
    arguments.json.parent.mkdir(parents=True, exist_ok=True)
    arguments.json.write_text(json.dumps({
        'load_processes': arguments.load, 'load_average': [load_before, load_after],
        'figures': figures, 'runs': runs}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
demo: plan the bundled washbasin and execute the plan on the simulated robot, over ROS.

    ./scripts/demo                 # planner_node + execution_node + sim_robot, sim time x10
    ./scripts/demo --plan-only     # planning only, without ROS (the plan command)

Starts the three nodes as separate processes (every one on sim_robot's clock), then acts
as a task manager would: calls ``compute_base_placements``, sends the chosen plan to
``execute_base_placements``, shows the progress, and prints per placement the planned and
reached pose, the discs, the path coverage and the planned and simulated cleaning time.
It watches the robot from outside too (``sim_robot/ground_truth`` and ``joint_states``,
forward kinematics): the tool path drawn in ``execution.png`` and the discs it swept are
what the simulated robot did, not what the execution node says it did.

Writes ``demo_output/summary.json``, ``demo_output/execution.png`` and the nodes' logs
(``demo_output/logs/``). Exits 0 only if the execution succeeded; stops every process it
started on Ctrl-C or failure.
"""

import argparse
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from bpo_ros.cli.demo_report import report
from bpo_ros.cli.ros_domain import claim_domain, die_with_parent
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config'


def parse_arguments(argv):
    parser = argparse.ArgumentParser(prog='demo', description=__doc__.split('\n\n')[0])
    parser.add_argument('--output', type=Path, default=ROOT / 'demo_output')
    parser.add_argument('--real-time-factor', type=float, default=10.0,
                        help='sim time per wall time (default 10)')
    parser.add_argument('--fixture', type=Path, default=CONFIG / 'washbasin.yaml',
                        help='planner parameter file of the fixture')
    parser.add_argument('--start', type=float, nargs=3, default=(0.0, -1.5, math.pi / 2),
                        metavar=('X', 'Y', 'YAW'), help='initial base pose [m, m, rad]')
    parser.add_argument('--seed', type=int, default=0, help='planning and sim noise seed')
    parser.add_argument('--localization-bias', type=float, nargs=3, default=(0.0, 0.0, 0.0),
                        metavar=('DX', 'DY', 'DYAW'), help='sim localisation bias [m, m, rad]')
    parser.add_argument('--timeout', type=float, default=600.0,
                        help='wall-time bound of the whole execution [s]')
    parser.add_argument('--quiet', action='store_true', help='no live progress')
    return parser.parse_args(argv)


class Processes:
    """The nodes this demo started; all stopped on exit, failure or Ctrl-C."""

    def __init__(self, logs: Path):
        self.logs = logs
        logs.mkdir(parents=True, exist_ok=True)
        self._started = []

    def start(self, name: str, module: str, arguments: list[str]):
        log = open(self.logs / f'{name}.log', 'w')
        process = subprocess.Popen([sys.executable, '-m', module, '--ros-args', *arguments],
                                   stdout=log, stderr=subprocess.STDOUT,
                                   env=dict(os.environ, PYTHONUNBUFFERED='1'),
                                   preexec_fn=die_with_parent)
        self._started.append((name, process, log))
        return process

    def usage(self) -> dict:
        """CPU time [s] and resident memory [MB] of each node now (Linux /proc)."""
        figures = {}
        tick = os.sysconf('SC_CLK_TCK')
        for name, process, _ in self._started:
            try:
                fields = Path(f'/proc/{process.pid}/stat').read_text().rsplit(')', 1)[1].split()
                status = Path(f'/proc/{process.pid}/status').read_text()
            except OSError:
                continue
            rss = next((int(line.split()[1]) / 1024.0 for line in status.splitlines()
                        if line.startswith('VmRSS:')), float('nan'))
            figures[name] = {'cpu_s': (int(fields[11]) + int(fields[12])) / tick,
                             'rss_mb': rss}
        return figures

    def check(self):
        for name, process, _ in self._started:
            if process.poll() is not None:
                raise RuntimeError(f'{name} exited with code {process.returncode}; see '
                                   f'{self.logs / (name + ".log")}')

    def stop(self):
        for _, process, _ in self._started:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for _, process, log in self._started:
            try:
                process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
            log.close()


class Observer:
    """Records what the simulated robot did: true base poses and joint states."""

    def __init__(self, node):
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState
        self._lock = threading.Lock()
        self.truth, self.joints = [], []
        node.create_subscription(PoseStamped, 'sim_robot/ground_truth', self._on_truth, 50)
        node.create_subscription(JointState, 'joint_states', self._on_joints, 50)

    def _on_truth(self, message):
        from bpo_ros.nodes.conversions import pose_yaw, stamp_seconds
        stamp = stamp_seconds(message.header.stamp)
        with self._lock:
            self.truth.append((stamp, *pose_yaw(message.pose)))

    def _on_joints(self, message):
        from bpo_ros.nodes.conversions import stamp_seconds
        stamp = stamp_seconds(message.header.stamp)
        with self._lock:
            self.joints.append((stamp, dict(zip(message.name, message.position))))

    def latest_pose(self):
        with self._lock:
            return None if not self.truth else np.array(self.truth[-1][1:])

    def tool_path(self, robot) -> tuple[np.ndarray, np.ndarray]:
        """World tool points (N, 3) and their times, from true base poses and joint states."""
        with self._lock:
            truth = np.array(self.truth)
            joints = list(self.joints)
        if not len(truth) or not joints:
            return np.zeros((0, 3)), np.zeros(0)
        from bpo_ros.core.reachability import world_T_base
        names = list(robot.arm_joints)
        stamps = np.array([s for s, _ in joints])
        arm = np.array([[j.get(n, 0.0) for n in names] for _, j in joints])
        lift = np.array([j.get(robot.lift_joint, 0.0) if robot.lift_joint else 0.0
                         for _, j in joints])
        nearest = np.clip(np.searchsorted(truth[:, 0], stamps), 0, len(truth) - 1)
        world = world_T_base(truth[nearest, 1:4])
        points = np.empty((len(stamps), 3))
        for k in range(len(stamps)):
            tool = robot.frame_pose(robot.configuration(arm[k], lift[k]), robot.tool_link)
            points[k] = world[k, :3, :3] @ tool[:3, 3] + world[k, :3, 3]
        return points, stamps


class Progress:
    """A line per stage, a progress bar while cleaning."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self._last = None
        self._bar_shown = -1
        self._tty = sys.stdout.isatty()

    def __call__(self, feedback):
        if self.quiet:
            return
        key = (feedback.placement_index, feedback.stage)
        if key != self._last:
            if self._bar_shown >= 0 and self._tty:
                print()
            self._last, self._bar_shown = key, -1
            print(f'  placement {feedback.placement_index + 1}/{feedback.placement_count}: '
                  f'{feedback.stage}', flush=True)
        if feedback.stage == 'cleaning':
            share = int(100 * feedback.stage_progress)
            if self._tty:
                if share != self._bar_shown:
                    filled = share // 4
                    print(f'\r    [{"#" * filled}{"." * (25 - filled)}] {share:3d} %   path '
                          f'coverage so far {100 * feedback.path_coverage:5.1f} %', end='',
                          flush=True)
            elif share // 20 != self._bar_shown // 20:
                print(f'    cleaning {share:3d} %', flush=True)
            self._bar_shown = share

    def close(self):
        if self._bar_shown >= 0 and self._tty and not self.quiet:
            print()


def _wait(future, timeout_s: float, what: str, processes: Processes):
    deadline = time.monotonic() + timeout_s
    while not future.done():
        processes.check()
        if time.monotonic() > deadline:
            raise TimeoutError(f'no answer to {what} within {timeout_s:.0f} s')
        time.sleep(0.02)
    return future.result()


def _execution_parameters(arguments, path: Path):
    """
    Timeouts of the execution node in sim time that allow a 0.2 s hiccup of wall time.

    At real_time_factor 10 the defaults (0.5 s, for a real robot) would be 50 ms of wall
    time: less than a busy 2-core machine may keep a Python process waiting.
    """
    timeout_s = max(0.5, 0.2 * float(arguments.real_time_factor))
    path.write_text(
        'execution_node:\n  ros__parameters:\n'
        f'    joint_states_timeout_s: {timeout_s}\n    odometry_timeout_s: {timeout_s}\n'
        f'    start_latency_s: {max(1.0, timeout_s)}\n')


def _sim_parameters(arguments, path: Path):
    start = [float(v) for v in arguments.start]
    bias = [float(v) for v in arguments.localization_bias]
    path.write_text(
        'sim_robot:\n  ros__parameters:\n'
        f'    real_time_factor: {float(arguments.real_time_factor)}\n'
        f'    initial_pose: {start}\n'
        f'    localization:\n      seed: {int(arguments.seed)}\n      bias: {bias}\n')


def run_demo(arguments) -> int:
    """Start the nodes, plan, execute, report. Returns the exit code."""
    from bpo_interfaces.action import ExecuteBasePlacements
    from bpo_interfaces.srv import ComputeBasePlacements
    from bpo_ros.core.robot import load_robot
    from bpo_ros.testing.ros_client import SpinningClient

    output = arguments.output
    output.mkdir(parents=True, exist_ok=True)
    domain = claim_domain(1, 49)
    _sim_parameters(arguments, output / 'sim_robot.demo.yaml')
    _execution_parameters(arguments, output / 'execution_node.demo.yaml')
    processes = Processes(output / 'logs')
    # Its action requests are sent while its spinning thread is held: rclpy 7.1's
    # ActionClient files a request's sequence number after sending it, without a lock, and
    # drops an answer taken in between (seen once in the demo, on a loaded machine).
    client = SpinningClient('demo_task_manager')
    node = client.node
    wall_start = time.monotonic()
    progress = Progress(arguments.quiet)
    try:
        sim_time = ['-p', 'use_sim_time:=true']
        processes.start('sim_robot', 'bpo_ros.nodes.sim_robot', [
            '--params-file', str(CONFIG / 'sim_robot.yaml'),
            '--params-file', str(output / 'sim_robot.demo.yaml')])
        processes.start('planner_node', 'bpo_ros.nodes.planner', [
            '--params-file', str(CONFIG / 'planner.yaml'),
            '--params-file', str(arguments.fixture), *sim_time])
        processes.start('execution_node', 'bpo_ros.nodes.execution', [
            '--params-file', str(CONFIG / 'execution.yaml'),
            '--params-file', str(output / 'execution_node.demo.yaml'), *sim_time])
        print(f'started sim_robot (real_time_factor {arguments.real_time_factor:g}), '
              f'planner_node, execution_node on ROS domain {domain} (loopback only); logs in '
              f'{processes.logs}')
        observer = Observer(node)
        service = node.create_client(ComputeBasePlacements, 'compute_base_placements')
        action = client.action_client(ExecuteBasePlacements, 'execute_base_placements')
        deadline = time.monotonic() + 90.0
        while not (service.service_is_ready() and action.server_is_ready()):
            processes.check()
            if time.monotonic() > deadline:
                raise TimeoutError('the nodes did not come up within 90 s')
            time.sleep(0.05)

        print('compute_base_placements ...', flush=True)
        # A task manager needs the chosen plan, not the Pareto front's members.
        response = _wait(service.call_async(ComputeBasePlacements.Request(
            seed=arguments.seed, omit_pareto_front=True)), 300.0, 'compute_base_placements',
            processes)
        if response.error_code != 0:
            print(f'planning failed ({response.error_code}): {response.error_msg}')
            return 1
        plan = response.plan
        print(f'plan: {len(plan.placements)} placements, coverage {100 * plan.coverage:.1f} % '
              f'(IK-verified {100 * plan.verified_coverage:.1f} %, robust to the placement '
              f'error {100 * plan.robust_coverage:.1f} %), time {plan.time:.1f} s, '
              f'{len(plan.discs)} discs')

        print('execute_base_placements ...', flush=True)
        usage_before, execution_started = processes.usage(), time.monotonic()
        peak_rss = {}

        def watch_usage(stop):
            while not stop.wait(0.5):
                for name, figures in processes.usage().items():
                    peak_rss[name] = max(peak_rss.get(name, 0.0), figures['rss_mb'])
        stop_watching = threading.Event()
        threading.Thread(target=watch_usage, args=(stop_watching,), daemon=True).start()
        sent = action.send_goal_async(ExecuteBasePlacements.Goal(plan=plan),
                                      feedback_callback=lambda f: progress(f.feedback))
        goal = _wait(sent, 30.0, 'the execute goal', processes)
        if not goal.accepted:
            print('the execute goal was rejected')
            return 1
        answer = _wait(goal.get_result_async(), arguments.timeout, 'the execution', processes)
        stop_watching.set()
        progress.close()
        result = answer.result
        execution_wall = time.monotonic() - execution_started
        usage = {name: {'cpu_share': round((figures['cpu_s'] - usage_before.get(name, {}).get(
            'cpu_s', 0.0)) / execution_wall, 3), 'peak_rss_mb': round(peak_rss.get(
                name, figures['rss_mb']), 1)} for name, figures in processes.usage().items()}
        robot = load_robot()
        summary = report(plan, result, observer, robot, output,
                         time.monotonic() - wall_start,
                         {'execution_wall_s': round(execution_wall, 2), 'processes': usage})
        if result.error_code != 0:
            print(f'execution failed ({result.error_code}): {result.error_msg}')
            return 1
        return 0 if summary['execution']['succeeded'] else 1
    except KeyboardInterrupt:
        print('\ninterrupted: stopping the nodes')
        return 130
    except (RuntimeError, TimeoutError) as error:
        print(f'demo failed: {error}')
        return 1
    finally:
        progress.close()
        processes.stop()
        client.close()


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None):
    arguments = parse_arguments(sys.argv[1:] if argv is None else argv)
    # SIGTERM (e.g. from `timeout`) stops the nodes as Ctrl-C does.
    signal.signal(signal.SIGTERM, _interrupt)
    sys.exit(run_demo(arguments))


if __name__ == '__main__':
    main()

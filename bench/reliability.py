"""
planner_node under load: 50 callers at once, cancel latency under that load, a soak.

Every part talks to a real planner_node in its own process (the reliability suite's quick
settings: a 1 m x 0.6 m table, a coarse candidate grid, a small NSGA-II), with DDS on
loopback in a domain of this run's own. The callers are processes of their own, each with
its own rclpy context and DDS participant.

(a) load: ``--clients`` caller processes send one request each at the same moment, first
    with the node idle (one plan, BUSY for the rest), then while an action goal plans
    (BUSY for all; the goal's feedback must keep flowing). Every call must be answered
    within the bound.
(b) cancel: while the callers keep calling (one request each every ``--pause`` s), action
    goals are cancelled in every stage of the planning (``--cancels`` of them in the
    NSGA-II optimisation, two in each other stage); cancel -> result latency per stage.
(c) soak: ``--requests`` planning requests in a row on a small problem, with the node's
    resident memory, threads and open file descriptors read from /proc after each.

    nice -n 10 python bench/reliability.py                 # all three, 1000 requests
    nice -n 10 python bench/reliability.py --parts soak --requests 200
    nice -n 10 python bench/reliability.py --parts cancel --trace --worker thread

``--worker`` sets the node's ``planning_worker`` (process by default); ``--trace`` runs
the node as bench/planner_trace.py and splits each cancel latency at the node's clocks
(client -> cancel callback -> the planning's next cancel check -> result sent -> client).

Prints a table and writes bench/results/reliability.json.
"""

import argparse
import json
import multiprocessing
import os
from pathlib import Path
import statistics
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: Longest a BUSY answer may take [s], and a plan (the quick problem, loaded machine) [s].
BUSY_BOUND_S = 1.5
PLAN_BOUND_S = 180.0
#: Target of the cancel latency [s] and of the soak's drift after warm-up [%].
CANCEL_TARGET_S = 0.5
DRIFT_TARGET_PERCENT = 5.0
#: The soak's small problem, on top of the suite's quick settings: 4 generations, one
#: placement, no fine-tuning (request fields), no IK verification, sweep timing or
#: environment check (2.5 of 3.1 s a request on the loaded machine).
SOAK = """    planning.verify_with_ik: false
    planning.time_with_trajectories: false
    planning.environment_collision: false
"""
#: The stages the planning reports, in order (feedback ``stage``).
STAGES = ('surface_discs', 'favoured_placements', 'optimization', 'tours', 'fine_tuning',
          'sweep_timing', 'ik_verification')


def process_figures(pid: int) -> dict:
    """Read resident memory [MB], threads and open file descriptors of a process."""
    status = Path(f'/proc/{pid}/status').read_text().splitlines()
    fields = dict(line.split(':', 1) for line in status if ':' in line)
    return {'rss_mb': int(fields['VmRSS'].split()[0]) / 1024.0,
            'peak_rss_mb': int(fields['VmHWM'].split()[0]) / 1024.0,
            'threads': int(fields['Threads']),
            'fds': len(os.listdir(f'/proc/{pid}/fd'))}


def node_figures(pid: int) -> dict:
    """
    Sum :func:`process_figures` over the node and its child processes (the planning one).

    ``children``: the child processes' pids (a changed pid: the planning process restarted).
    """
    children = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        children += [int(c) for c in (task / 'children').read_text().split()]
    total = process_figures(pid)
    for child in children:
        try:
            figures = process_figures(child)
        except FileNotFoundError:       # ended meanwhile
            continue
        for key in total:
            total[key] += figures[key]
    total['children'] = sorted(children)
    return total


# -- the caller processes ---------------------------------------------------------------


def caller(index: int, commands, results, deadline_s: float):
    """
    Call compute_base_placements when told: once ('burst') or repeatedly ('hammer').

    Runs in a process of its own; answers go to ``results`` as dicts with the code and
    the monotonic times of sending and answering (CLOCK_MONOTONIC is machine-wide).
    """
    from bpo_interfaces.srv import ComputeBasePlacements
    from bpo_ros.cli.ros_domain import die_with_parent
    from bpo_ros.nodes.conversions import points_to_cloud
    from bpo_ros.testing.ros_client import CALLER_QOS
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from test.reliability.conftest import GOOD_SEED, table_points

    die_with_parent()       # no caller left behind when the bench is killed
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(f'reliability_caller_{index}', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    client = node.create_client(ComputeBasePlacements, 'compute_base_placements',
                                qos_profile=CALLER_QOS)
    request = ComputeBasePlacements.Request(cloud=points_to_cloud(table_points(), 'map'),
                                            seed=GOOD_SEED, omit_pareto_front=True)
    # While hammering: `ros2 service call ... "{}"` (a BUSY answer needs no 72 kB cloud).
    empty = ComputeBasePlacements.Request(seed=GOOD_SEED, omit_pareto_front=True)

    def call(tag, request=request):
        sent = time.monotonic()
        future = client.call_async(request)
        while not future.done() and time.monotonic() - sent < deadline_s:
            executor.spin_once(timeout_sec=0.05)
        answer = future.result() if future.done() else None
        results.put({'caller': index, 'tag': tag, 'sent': sent, 'answered': time.monotonic(),
                     'code': None if answer is None else int(answer.error_code)})

    try:
        ready = client.wait_for_service(timeout_sec=120)
        results.put({'caller': index, 'tag': 'ready', 'ok': bool(ready)})
        while True:
            command, tag, pause = commands.get()
            if command == 'quit':
                break
            if command == 'burst':
                call(tag)
            elif command == 'hammer':
                while commands.empty():
                    call(tag, empty)
                    time.sleep(pause)
            elif command == 'idle':         # after the call in flight: say so, then wait
                results.put({'caller': index, 'tag': 'idle'})
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


class Callers:
    """``count`` caller processes and their command queues."""

    def __init__(self, count: int, deadline_s: float):
        spawn = multiprocessing.get_context('spawn')     # no rclpy state forked over
        self.results = spawn.Queue()
        self.queues = [spawn.Queue() for _ in range(count)]
        self.processes = [spawn.Process(target=caller, args=(i, q, self.results, deadline_s),
                                        daemon=True) for i, q in enumerate(self.queues)]
        for process in self.processes:
            process.start()
        # A caller whose DDS participant never comes up (seen once in 50 on the loaded
        # machine) is stopped and left out, and counted: the run goes on with the others.
        ready, deadline = set(), time.monotonic() + 300
        while len(ready) < count and time.monotonic() < deadline:
            try:
                answer = self.results.get(timeout=5)
            except Exception:       # queue.Empty: none more yet
                continue
            if answer['ok']:
                ready.add(answer['caller'])
        self.not_ready = sorted(set(range(count)) - ready)
        for index in self.not_ready:
            self.processes[index].kill()
        self.processes = [p for i, p in enumerate(self.processes) if i in ready]
        self.queues = [q for i, q in enumerate(self.queues) if i in ready]
        if len(ready) < count // 2:
            raise SystemExit(f'only {len(ready)} of {count} callers saw the service')

    def send(self, command: str, tag: str = '', pause: float = 0.0):
        for queue in self.queues:
            queue.put((command, tag, pause))

    def collect(self, count: int, timeout: float) -> list[dict]:
        return [self.results.get(timeout=timeout) for _ in range(count)]

    def idle(self, timeout: float) -> list[dict]:
        """Stop the hammering; return every answer until each caller said it is idle."""
        self.send('idle')
        answers, idle = [], 0
        deadline = time.monotonic() + timeout
        while idle < len(self.queues):
            result = self.results.get(timeout=max(0.1, deadline - time.monotonic()))
            if result['tag'] == 'idle':
                idle += 1
            else:
                answers.append(result)
        return answers

    def close(self):
        self.send('quit')
        for process in self.processes:
            process.join(timeout=20)
            if process.is_alive():
                process.kill()


# -- the parts ----------------------------------------------------------------------------


class Goal:
    """A plan_base_placements goal with its feedback, stamped on arrival."""

    def __init__(self, client, action, seed: int):
        from bpo_interfaces.action import PlanBasePlacements
        from bpo_ros.nodes.conversions import points_to_cloud
        from test.reliability.conftest import table_points
        self.feedback = []        # (monotonic time, stage, generation)
        self.handle = client.wait(action.send_goal_async(
            PlanBasePlacements.Goal(cloud=points_to_cloud(table_points(), 'map'), seed=seed,
                                    omit_pareto_front=True),
            feedback_callback=lambda f: self.feedback.append(
                (time.monotonic(), f.feedback.stage, f.feedback.generation))), 30, 'goal')
        assert self.handle.accepted
        self.result = self.handle.get_result_async()

    def wait_for(self, stage: str, timeout: float = 120.0, generation: int = 0) -> bool:
        deadline = time.monotonic() + timeout
        while not any(s == stage and g >= generation for _, s, g in self.feedback):
            if self.result.done() or time.monotonic() > deadline:
                return False
            time.sleep(0.002)
        return True


def set_parameter(client, name: str, value: int):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    # One client, made before the callers start: a DDS reader created with 50 callers'
    # participants around once hung in Fast DDS (createSendResources' mutex) for minutes.
    if not hasattr(client, 'set_parameters'):
        client.set_parameters = client.node.create_client(SetParameters,
                                                          '/planner_node/set_parameters')
    assert client.set_parameters.wait_for_service(timeout_sec=10)
    request = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_INTEGER, integer_value=value))])
    assert client.wait(client.set_parameters.call_async(request), 10,
                       'set_parameters').results[0].successful


def load_part(client, action, callers, count: int, pid: int) -> dict:
    """Load (a): a burst with the node idle, then one while an action goal plans."""
    from test.reliability.conftest import Codes
    report = {'callers_ready': len(callers.queues), 'callers_not_ready': callers.not_ready}
    count = len(callers.queues)
    callers.send('burst', 'idle')
    idle = callers.collect(count, PLAN_BOUND_S + 60)
    report['idle_burst'] = burst_figures(idle, Codes)

    goal = Goal(client, action, seed=9)
    assert goal.wait_for('optimization', generation=1), 'the goal never reached NSGA-II'
    before = len(goal.feedback)
    started = time.monotonic()
    callers.send('burst', 'during_goal')
    during = callers.collect(count, PLAN_BOUND_S + 60)
    ended = time.monotonic()
    window = [t for t, _, _ in goal.feedback[before:] if t <= ended]
    times = [goal.feedback[before - 1][0]] + window
    report['goal_burst'] = burst_figures(during, Codes)
    report['goal_burst']['feedback_during_burst'] = len(window)
    report['goal_burst']['feedback_max_gap_s'] = round(
        max(b - a for a, b in zip(times, times[1:] + [ended])), 3)
    report['goal_burst']['burst_window_s'] = round(ended - started, 3)
    client.wait(goal.handle.cancel_goal_async(), 10, 'cancel')
    client.wait(goal.result, 30, 'cancelled goal')
    report['node_alive'] = Path(f'/proc/{pid}').exists()
    return report


def burst_figures(answers: list[dict], codes) -> dict:
    took = [a['answered'] - a['sent'] for a in answers]
    names = {codes.NONE: 'plan', codes.BUSY: 'busy'}
    kinds = [names.get(a['code'], 'unanswered' if a['code'] is None else f'code {a["code"]}')
             for a in answers]
    busy = [t for t, k in zip(took, kinds) if k == 'busy']
    return {'calls': len(answers), 'plan': kinds.count('plan'), 'busy': kinds.count('busy'),
            'other': len(kinds) - kinds.count('plan') - kinds.count('busy'),
            'busy_max_s': round(max(busy), 3) if busy else None,
            'busy_median_s': round(statistics.median(busy), 3) if busy else None,
            'all_max_s': round(max(took), 3),
            'within_bound': all(k in ('plan', 'busy') for k in kinds) and
            (not busy or max(busy) < BUSY_BOUND_S) and max(took) < PLAN_BOUND_S}


class TraceReader:
    """The ``PLANNER_TRACE`` lines of a node started as bench.planner_trace, read as they come."""

    def __init__(self, node):
        self._node = node
        self._read = 0

    def new(self) -> list[dict]:
        lines = [line for line in self._node.output().splitlines()
                 if line.startswith('PLANNER_TRACE ')]
        fresh, self._read = lines[self._read:], len(lines)
        return [json.loads(line.split(' ', 1)[1]) for line in fresh]


def cancel_split(asked: float, result_at: float, events: list[dict]) -> dict:
    """Split one cancel's latency [s] at the node's trace (None where a clock is missing)."""
    at = {}
    for event in events:
        at.setdefault(event['event'], event)
    times = [asked] + [at[k]['t'] if k in at else None
                       for k in ('cancel_callback', 'stop_seen', 'answered')] + [result_at]
    names = ('to_cancel_callback', 'to_stop_seen', 'to_answered', 'to_client_result')
    split = {name: None if a is None or b is None else round(b - a, 3)
             for name, a, b in zip(names, times, times[1:])}
    if 'stop_seen' in at:
        seen = at['stop_seen']
        split['stop_stage'] = seen['stage']
        if seen['previous_check'] is not None and 'cancel_callback' in at:
            # How long before the cancel arrived the planning last looked (its gap).
            split['check_gap_s'] = round(seen['t'] - seen['previous_check'], 3)
    if 'answered' in at:
        split['gil_worst_late_s'] = at['answered']['gil_worst_late_s']
    if 'check_gaps' in at:
        split['stage_check_gaps_s'] = at['check_gaps']['gaps']
    return split


def cancel_part(client, action, callers, cancels: int, pause: float,
                other_stages=STAGES, traces=None) -> dict:
    """
    Cancel (b): in every stage, while the callers keep calling.

    The callers start calling once the goal runs (they would otherwise win the planning
    and the goal get BUSY) and stop when it has ended; they are answered BUSY meanwhile.
    """
    from test.reliability.conftest import Codes
    plan = [('optimization', 150)] * cancels + [(s, 12) for s in other_stages
                                                if s != 'optimization' for _ in range(2)]
    samples, answers = [], []
    generations = None
    try:
        for index, (stage, wanted) in enumerate(plan):
            if wanted != generations:
                set_parameter(client, 'optimization.generations', wanted)
                generations = wanted
            goal = Goal(client, action, seed=100 + index)
            # BUSY while a fresh planning process loads (the last cancel ended the old one).
            deadline = time.monotonic() + PLAN_BOUND_S
            while not goal.wait_for('surface_discs', timeout=60) and goal.result.done() and \
                    goal.result.result().result.error_code == Codes.BUSY and \
                    time.monotonic() < deadline:
                time.sleep(1.0)
                goal = Goal(client, action, seed=100 + index)
            if not any(s == 'surface_discs' for _, s, _ in goal.feedback):
                samples.append({'stage': stage, 'reached': False, 'why': 'never started'})
                print(f'  cancel {index}: {samples[-1]}', flush=True)
                continue
            callers.send('hammer', 'cancel', pause)
            # In NSGA-II: a few generations in; elsewhere: as the stage starts.
            reached = goal.wait_for(stage, timeout=300,
                                    generation=3 * (stage == 'optimization'))
            if traces is not None:
                traces.new()            # this goal's lines from here on
            asked = time.monotonic()
            client.wait(goal.handle.cancel_goal_async(), 30, 'cancel')
            answer = client.wait(goal.result, 600, 'cancelled goal')
            result_at = time.monotonic()
            samples.append({'stage': stage, 'reached': reached,
                            'stage_at_cancel': goal.feedback[-1][1] if goal.feedback else None,
                            'latency_s': round(result_at - asked, 3),
                            'status': int(answer.status),
                            'cancelled': answer.result.error_code == Codes.CANCELLED,
                            'error_msg': answer.result.error_msg[:120],
                            'load_1min': round(os.getloadavg()[0], 1)})
            if traces is not None:
                time.sleep(0.2)         # the node's last lines reach its log
                samples[-1]['split'] = cancel_split(asked, result_at, traces.new())
            print(f'  cancel {index}: {samples[-1]}', flush=True)
            answers += callers.idle(PLAN_BOUND_S)
    finally:
        answers += callers.idle(PLAN_BOUND_S)
        set_parameter(client, 'optimization.generations', 12)
    busy = [r['answered'] - r['sent'] for r in answers if r['code'] == Codes.BUSY]
    report = {'samples': samples, 'per_stage': {}}
    for stage in STAGES:
        latencies = [s['latency_s'] for s in samples if s['stage'] == stage and s['reached']]
        if latencies:
            report['per_stage'][stage] = {'cancels': len(latencies),
                                          'median_s': round(statistics.median(latencies), 3),
                                          'max_s': round(max(latencies), 3)}
    for stage, figures in report['per_stage'].items():
        splits = [s['split'] for s in samples if s['stage'] == stage and s['reached'] and
                  'split' in s]
        for part in ('to_cancel_callback', 'to_stop_seen', 'to_answered', 'to_client_result',
                     'gil_worst_late_s'):
            values = [v[part] for v in splits if v.get(part) is not None]
            if values:
                figures[f'{part}_median'] = round(statistics.median(values), 3)
                figures[f'{part}_max'] = round(max(values), 3)
    every = [s['latency_s'] for s in samples if s['reached']]
    report['all_stages'] = {'cancels': len(every),
                            'median_s': round(statistics.median(every), 3) if every else None,
                            'max_s': max(every) if every else None}
    report['load'] = {'calls': len(answers),
                      'unanswered': sum(r['code'] is None for r in answers),
                      'busy_max_s': round(max(busy), 3) if busy else None,
                      'codes': sorted({r['code'] for r in answers if r['code'] is not None})}
    return report


def soak_part(client, pid: int, requests: int, until: float = float('inf')) -> dict:
    """Soak (c): requests in a row; memory, threads and file descriptors after each."""
    from bpo_interfaces.srv import ComputeBasePlacements
    from bpo_ros.nodes.conversions import points_to_cloud
    from test.reliability.conftest import Codes, table_points
    cloud = points_to_cloud(table_points(), 'map')
    samples, trips, failures, stages = [], [], [], {}
    for index in range(1, requests + 1):
        if time.time() > until:
            print(f'  soak stopped at --until after {index - 1} requests', flush=True)
            break
        started = time.monotonic()
        answer = client.wait(client.service.call_async(ComputeBasePlacements.Request(
            cloud=cloud, seed=index % 7, omit_pareto_front=True, max_placements=1,
            skip_fine_tuning=True)), PLAN_BOUND_S, 'soak')
        trips.append(time.monotonic() - started)
        if answer.error_code != Codes.NONE:
            failures.append((index, int(answer.error_code), answer.error_msg[:120]))
        samples.append(node_figures(pid))
        for timing in answer.timings:
            stages.setdefault(timing.stage, []).append(timing.duration)
        if index % 50 == 0 or index == requests:
            print(f'  soak {index}/{requests}: {trips[-1]:.2f} s, '
                  f'RSS {samples[-1]["rss_mb"]:.1f} MB, threads {samples[-1]["threads"]}, '
                  f'fds {samples[-1]["fds"]}', flush=True)
    report = {'requests_asked': requests}
    requests = len(samples)
    warm = min(max(10, requests // 10), requests)
    report.update({
        'requests': requests, 'warm_up_requests': warm, 'failures': failures,
        'round_trip_s_median': round(statistics.median(trips), 3),
        'round_trip_s_max': round(max(trips), 3),
        'stage_s_median': {k: round(statistics.median(v), 3) for k, v in stages.items()}})
    for key in ('rss_mb', 'threads', 'fds'):
        first, after, last = samples[0][key], samples[warm - 1][key], samples[-1][key]
        highest = max(s[key] for s in samples[warm - 1:])
        report[key] = {'first': first, 'after_warm_up': after, 'last': last,
                       'max_after_warm_up': highest,
                       'drift_percent': round(100.0 * (last - after) / after, 2),
                       'max_drift_percent': round(100.0 * (highest - after) / after, 2)}
    report['peak_rss_mb'] = samples[-1]['peak_rss_mb']
    # Node + planning process; more than one child pid over the run: it was restarted.
    report['planning_processes'] = sorted({c for s in samples for c in s['children']})
    return report


# -- printing -----------------------------------------------------------------------------


def print_table(report: dict):
    rows = []
    if 'load' in report:
        for name, burst in (('idle', report['load']['idle_burst']),
                            ('during a goal', report['load']['goal_burst'])):
            rows.append((f'(a) burst of {burst["calls"]}, {name}',
                         f'plan {burst["plan"]}, BUSY {burst["busy"]}, other {burst["other"]}; '
                         f'BUSY max {burst["busy_max_s"]} s, all within '
                         f'{burst["all_max_s"]} s', 'ok' if burst['within_bound'] else 'FAIL'))
        goal = report['load']['goal_burst']
        rows.append(('(a) goal feedback during the burst',
                     f'{goal["feedback_during_burst"]} messages in {goal["burst_window_s"]} s, '
                     f'largest gap {goal["feedback_max_gap_s"]} s',
                     'ok' if goal['feedback_during_burst'] else 'FAIL'))
    if 'cancel' in report:
        for stage, figures in report['cancel']['per_stage'].items():
            rows.append((f'(b) cancel in {stage}',
                         f'{figures["cancels"]} cancels: median {figures["median_s"]} s, '
                         f'max {figures["max_s"]} s',
                         'ok' if figures['max_s'] <= CANCEL_TARGET_S else 'over 0.5 s'))
            if 'to_cancel_callback_median' in figures:
                rows.append(('    split (median / max)', ', '.join(
                    f'{part} {figures[part + "_median"]} / {figures[part + "_max"]}'
                    for part in ('to_cancel_callback', 'to_stop_seen', 'to_answered',
                                 'to_client_result', 'gil_worst_late_s')
                    if part + '_median' in figures), ''))
        every = report['cancel']['all_stages']
        rows.append(('(b) cancel, all stages', f'{every["cancels"]} cancels: median '
                     f'{every["median_s"]} s, max {every["max_s"]} s',
                     'ok' if every['max_s'] is not None and every['max_s'] <= CANCEL_TARGET_S
                     else 'over 0.5 s'))
        load = report['cancel']['load']
        rows.append(('(b) callers meanwhile', f'{load["calls"]} calls, {load["unanswered"]} '
                     f'unanswered, BUSY max {load["busy_max_s"]} s, codes {load["codes"]}',
                     'ok' if not load['unanswered'] else 'FAIL'))
    if 'soak' in report:
        soak = report['soak']
        for key, unit in (('rss_mb', 'MB'), ('threads', ''), ('fds', '')):
            figures = soak[key]
            rows.append((f'(c) soak {soak["requests"]}: {key}',
                         f'first {figures["first"]:.1f}, after {soak["warm_up_requests"]} '
                         f'{figures["after_warm_up"]:.1f}, last {figures["last"]:.1f} {unit}; '
                         f'drift {figures["drift_percent"]} % (max {figures["max_drift_percent"]}'
                         ' %)', 'ok' if abs(figures['max_drift_percent']) < DRIFT_TARGET_PERCENT
                         else 'over 5 %'))
        rows.append(('(c) soak round trip', f'median {soak["round_trip_s_median"]} s, max '
                     f'{soak["round_trip_s_max"]} s, failures {len(soak["failures"])}',
                     'ok' if not soak['failures'] else 'FAIL'))
    width = max(len(r[0]) for r in rows)
    for what, figures, verdict in rows:
        print(f'{what:<{width}}  {figures}' + (f'  [{verdict}]' if verdict else ''))


def until_epoch(text) -> float:
    """Convert HH:MM (UTC, today) to seconds since the epoch; None = no limit."""
    if not text:
        return float('inf')
    hours, minutes = (int(v) for v in text.split(':'))
    now = time.time()
    midnight = now - now % 86400
    return midnight + 3600 * hours + 60 * minutes


# -- main ---------------------------------------------------------------------------------


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--parts', default='load,cancel,soak',
                        help='comma-separated: load, cancel, soak')
    parser.add_argument('--clients', type=int, default=50)
    parser.add_argument('--cancels', type=int, default=10, help='cancels in NSGA-II')
    parser.add_argument('--other-stages', default=','.join(STAGES),
                        help='stages to cancel in twice besides NSGA-II (comma-separated)')
    parser.add_argument('--pause', type=float, default=1.0,
                        help='pause of each caller between its calls during (b) [s]')
    parser.add_argument('--worker', choices=('process', 'thread'), default='process',
                        help="the node's planning_worker parameter")
    parser.add_argument('--trace', action='store_true',
                        help='split each cancel latency at the node (bench/planner_trace.py)')
    parser.add_argument('--requests', type=int, default=1000, help='soak requests')
    parser.add_argument('--until', default=None,
                        help='end the soak at this UTC time (HH:MM) with the requests done')
    parser.add_argument('--json', type=Path,
                        default=Path(__file__).parent / 'results' / 'reliability.json')
    arguments = parser.parse_args(argv)
    parts = set(arguments.parts.split(','))
    worker = f'    planning_worker: {arguments.worker}\n'

    from bpo_ros.cli.ros_domain import claim_domain
    domain = claim_domain(50, 101)     # loopback only, a domain of this run's own
    from bpo_interfaces.action import PlanBasePlacements
    from test.reliability.conftest import PlannerClient, start_planner

    report = {'clients': arguments.clients, 'domain': domain, 'worker': arguments.worker,
              'command': ' '.join(sys.argv),
              'started': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
              'bounds': {'busy_s': BUSY_BOUND_S, 'plan_s': PLAN_BOUND_S,
                         'cancel_target_s': CANCEL_TARGET_S,
                         'drift_target_percent': DRIFT_TARGET_PERCENT}}
    folder = Path(tempfile.mkdtemp(prefix='bpo_reliability_'))
    load_started = [round(v, 1) for v in os.getloadavg()]
    if parts & {'load', 'cancel'}:
        (folder / 'load').mkdir()
        if arguments.trace:     # the node with its cancel clocks (bench/planner_trace.py)
            os.environ['BPO_ROS_TEST_PLANNER_MODULE'] = 'bench.planner_trace'
        node = start_planner(folder / 'load', generations=150, extra=worker)
        os.environ.pop('BPO_ROS_TEST_PLANNER_MODULE', None)
        client = PlannerClient('reliability_bench', node)
        # Its requests are sent holding the spinning thread (bpo_ros.testing.ros_client).
        action = client.action_client(PlanBasePlacements, 'plan_base_placements')
        assert action.wait_for_server(timeout_sec=60)
        set_parameter(client, 'optimization.generations', 150)    # its client, made now
        print(f'starting {arguments.clients} caller processes ...', flush=True)
        started = time.monotonic()
        callers = Callers(arguments.clients, PLAN_BOUND_S)
        print(f'  ready in {time.monotonic() - started:.0f} s', flush=True)
        try:
            if 'load' in parts:
                report['load'] = load_part(client, action, callers, arguments.clients,
                                           node.process.pid)
                print(json.dumps(report['load']), flush=True)
            if 'cancel' in parts:
                report['cancel'] = cancel_part(
                    client, action, callers, arguments.cancels, arguments.pause,
                    [s for s in arguments.other_stages.split(',') if s],
                    TraceReader(node) if arguments.trace else None)
                print(json.dumps(report['cancel']['per_stage']), flush=True)
            report['load_node_exit_code'] = None
        finally:
            callers.close()
            action.destroy()
            client.close()
            code = node.stop()
        report['load_node_exit_code'] = code
        report['load_node_crashed'] = code != 0 or 'Traceback' in node.output()
    if 'soak' in parts:
        (folder / 'soak').mkdir()
        node = start_planner(folder / 'soak', generations=4, extra=SOAK + worker)
        client = PlannerClient('reliability_soak', node)
        try:
            report['soak'] = soak_part(client, node.process.pid, arguments.requests,
                                       until_epoch(arguments.until))
        finally:
            client.close()
            code = node.stop()
        report['soak']['node_exit_code'] = code
    report['finished'] = time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())
    report['load_average'] = {'started': load_started, 'finished': [
        round(v, 1) for v in os.getloadavg()]}
    print_table(report)
    print(f'worker {arguments.worker}; load average (1, 5, 15 min) at start '
          f'{report["load_average"]["started"]}, at end {report["load_average"]["finished"]}')
    if arguments.json.exists():
        # The parts not run now keep their figures from the last run (and say when).
        earlier = json.loads(arguments.json.read_text())
        for part in ('load', 'cancel', 'soak'):
            if part not in report and part in earlier:
                report[part] = earlier[part]
                report[part].setdefault('measured', earlier.get('finished'))
    arguments.json.parent.mkdir(exist_ok=True)
    arguments.json.write_text(json.dumps(report, indent=1) + '\n')
    print(f'written {arguments.json}')


if __name__ == '__main__':
    main()

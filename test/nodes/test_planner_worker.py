"""planner_node's planning in a process and in a thread: the same plans, cancels in time."""

from dataclasses import dataclass, replace
import logging
from pathlib import Path
import time

from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.core.config import load_parameter_file, planner_options, PLANNER_PARAMETERS
from bpo_ros.core.errors import PlanningCancelled
from bpo_ros.nodes.planner_process import CANCEL_GRACE_S, load_arm_reach, PlanningJob
from bpo_ros.nodes.planner_worker import PlanningWorker, ProcessPlanningWorker
import numpy as np
import pytest

from .conftest import QUICK, ROOT, table_points

Codes = ComputeBasePlacements.Response


def quick_options(tmp_path: Path, generations: int = 12):
    """Return the node tests' quick planner options (config/planner.yaml + QUICK)."""
    values = {spec.name: spec.default for spec in PLANNER_PARAMETERS}
    values.update(load_parameter_file(ROOT / 'config' / 'planner.yaml'))
    quick = tmp_path / 'quick.yaml'
    quick.write_text(QUICK.format(data='', generations=generations))
    values.update(load_parameter_file(quick))
    return planner_options(values)


@dataclass
class StubbornJob(PlanningJob):
    """A job that never looks at its cancel for ``seconds`` (a step without a check)."""

    seconds: float = 60.0

    def run(self, arm_reach, progress, cancelled):
        progress('surface_discs', {})
        time.sleep(self.seconds)
        return super().run(arm_reach, progress, cancelled)


@pytest.fixture(scope='module')
def process_worker():
    worker = ProcessPlanningWorker(logging.getLogger('planner_worker_test'), '', '')
    yield worker
    worker.close()


def key(result):
    """Return what identifies a plan and its front, comparable exactly."""
    def of(plan):
        return ([p.pose.tolist() for p in plan.placements], [p.lift_m for p in plan.placements],
                [p.disc_indices.tolist() for p in plan.placements], plan.coverage,
                plan.robust_coverage, plan.time_s)
    return of(result.plan), [of(p) for p in result.front], result.discs.centres.tolist()


def held(worker):
    """Take the worker as a callback does; fail if it refuses."""
    response = ComputeBasePlacements.Response()
    assert not worker.refusal(response), response.error_msg
    return worker


def test_a_seed_plans_the_same_in_a_process_and_in_a_thread(tmp_path, process_worker):
    job = PlanningJob(table_points(), quick_options(tmp_path), 4, [])
    arm_reach, _ = load_arm_reach('', '')
    thread_worker = PlanningWorker(logging.getLogger('planner_worker_test'), arm_reach)
    stages = {}
    results = {}
    for name, worker in (('thread', thread_worker), ('process', process_worker)):
        seen = stages.setdefault(name, [])
        try:
            results[name], error = held(worker).plan(
                lambda: job, progress=lambda stage, info, seen=seen: seen.append(stage))
        finally:
            worker.release()
        assert error is None, error
    assert key(results['process']) == key(results['thread'])
    assert results['process'].plan.placements
    assert stages['process'] == stages['thread'] and 'optimization' in stages['process']


def test_the_process_plans_with_worker_processes_and_query_threads(tmp_path):
    # The planning process is the node's daemon, and a daemon may start no process: with
    # optimization.workers > 1 every request used to fail (AssertionError). The same plan
    # and front as with one worker and one query thread.
    options = quick_options(tmp_path)
    job = PlanningJob(table_points(), options, 4, [])
    parallel = PlanningJob(table_points(), replace(
        options, optimization=replace(options.optimization, workers=2)), 4, [])
    results, left = {}, set()
    for name, threads, made in (('one', 1, job), ('parallel', 2, parallel)):
        worker = ProcessPlanningWorker(logging.getLogger('planner_worker_test'), '', '',
                                       threads)
        try:
            results[name], error = held(worker).plan(lambda made=made: made)
            worker.release()
            left |= descendants(worker._process.pid)
        finally:
            worker.close()          # kills the planning process
        assert error is None, error
    assert key(results['parallel']) == key(results['one'])
    assert results['one'].plan.placements
    # Nothing of the NSGA-II pool (the fork server, two workers) outlives its owner.
    assert len(left) >= 3, left
    deadline = time.monotonic() + 10.0
    while any(running(pid) for pid in left):
        assert time.monotonic() < deadline, [pid for pid in left if running(pid)]
        time.sleep(0.1)


def descendants(pid: int) -> set:
    """Return the pids of every process below ``pid`` (from /proc)."""
    parent_of = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / 'stat').read_text()
            except OSError:
                continue
            parent_of[int(entry.name)] = int(stat.rsplit(')', 1)[1].split()[1])
    below, found = {pid}, set()
    while True:
        more = {child for child, parent in parent_of.items() if parent in below} - found
        if not more:
            return found
        found |= more
        below = more


def running(pid: int) -> bool:
    """Tell whether ``pid`` runs (a zombie does not)."""
    try:
        return (Path('/proc') / str(pid) / 'stat').read_text().rsplit(')', 1)[1].split()[0] \
            not in ('Z', 'X')
    except OSError:
        return False


def test_a_cancel_is_answered_within_the_grace_even_without_a_check(tmp_path,
                                                                    process_worker):
    job = StubbornJob(table_points(), quick_options(tmp_path), 4, [])
    asked = []

    def cancelled():
        if not asked:
            asked.append(time.monotonic())
        return True

    try:
        result, error = held(process_worker).plan(lambda: job, cancelled=cancelled)
        answered = time.monotonic() - asked[0]
    finally:
        process_worker.release()
    assert result is None and isinstance(error, PlanningCancelled), error
    assert answered < CANCEL_GRACE_S + 0.5, answered
    # A fresh process loads meanwhile: BUSY, saying so, until it is ready; then it plans.
    response = ComputeBasePlacements.Response()
    assert process_worker.refusal(response)
    assert response.error_code == Codes.BUSY and 'restarting' in response.error_msg
    deadline = time.monotonic() + 300
    while process_worker.refusal(response):
        assert time.monotonic() < deadline, response.error_msg
        time.sleep(0.2)
    try:
        result, error = process_worker.plan(
            lambda: PlanningJob(table_points(), quick_options(tmp_path, 2), 4, []))
    finally:
        process_worker.release()
    assert error is None and result.plan.placements, error


def test_a_request_that_fails_in_the_process_names_its_error(tmp_path, process_worker):
    points = np.full((100, 3), 0.75)        # identical points: no surface to plan
    try:
        result, error = held(process_worker).plan(
            lambda: PlanningJob(points, quick_options(tmp_path), 4, []))
    finally:
        process_worker.release()
    assert result is None and error is not None and 'point' in str(error).lower(), error

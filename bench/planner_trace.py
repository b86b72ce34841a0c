"""
planner_node with a cancel trace: where a cancel's latency goes (reliability --trace).

Runs the real node (``python -m bench.planner_trace --ros-args ...``, from the project's
root; the planning in a process or a thread) with four clocks added, each written as one
``PLANNER_TRACE {json}`` line on its output at CLOCK_MONOTONIC (machine-wide, so the bench
can put its own times beside them):

- ``cancel_callback``: the action server's cancel callback ran (the executor took the
  cancel request; the goal's cancel flag is set right after it);
- ``stop_seen``: the planning's cancel check first answered True, with the time of the
  check before it and the stage it was in;
- ``answered``: the goal's execute callback returned its result;
- per planning, the longest gap between two cancel checks in each stage, and the longest
  a 5 ms sleeper thread of the node's process overslept (the GIL held by someone else)
  between the cancel callback and the answer.
"""

import json
import sys
import threading
import time

import bpo_ros.nodes.planner as planner
from bpo_ros.nodes.planner_process import PlanningJob


def trace(event: str, **fields):
    """Write one trace line (monotonic time ``t``)."""
    sys.stdout.write('PLANNER_TRACE ' + json.dumps(dict(event=event, t=time.monotonic(),
                                                        **fields)) + '\n')
    sys.stdout.flush()


class _Sleeper:
    """A thread that asks for the GIL every 5 ms and keeps how late it got it."""

    PERIOD_S = 0.005

    def __init__(self):
        self.samples = []          # (woke at, late by) over the last seconds
        self._lock = threading.Lock()
        threading.Thread(target=self._run, name='gil_probe', daemon=True).start()

    def _run(self):
        while True:
            before = time.monotonic()
            time.sleep(self.PERIOD_S)
            now = time.monotonic()
            with self._lock:
                self.samples.append((now, now - before - self.PERIOD_S))
                if len(self.samples) > 4000:
                    del self.samples[:2000]

    def worst_since(self, since: float) -> float:
        with self._lock:
            late = [d for t, d in self.samples if t >= since]
        return round(max(late), 4) if late else None


_SLEEPER = _Sleeper()
_STATE = {'cancel_callback': None}
_run = PlanningJob.run


def _traced_run(job, arm_reach, progress, cancelled):
    """Run the real planning with its cancel checks and stage changes timed."""
    checks = {'last': None, 'stage': None, 'gaps': {}, 'seen': False, 'count': 0}

    def stage_progress(stage, info):
        checks['stage'] = stage
        if progress is not None:
            progress(stage, info)

    def traced_cancelled():
        now = time.monotonic()
        if checks['last'] is not None:
            gaps = checks['gaps']
            gaps[checks['stage']] = max(gaps.get(checks['stage'], 0.0), now - checks['last'])
        answer = cancelled is not None and cancelled()
        if answer and not checks['seen']:
            checks['seen'] = True
            trace('stop_seen', stage=checks['stage'], previous_check=checks['last'],
                  checks=checks['count'])
        checks['last'] = now
        checks['count'] += 1
        return answer

    try:
        return _run(job, arm_reach, stage_progress, traced_cancelled)
    finally:
        trace('check_gaps', gaps={k: round(v, 4) for k, v in checks['gaps'].items()},
              checks=checks['count'])


class _TracedActionServer(planner.ActionServer):
    def __init__(self, node, kind, name, execute, cancel_callback=None, **kwargs):
        def traced_cancel(goal_handle):
            _STATE['cancel_callback'] = time.monotonic()
            trace('cancel_callback')
            return cancel_callback(goal_handle)

        def traced_execute(goal_handle):
            try:
                return execute(goal_handle)
            finally:
                since = _STATE['cancel_callback']
                trace('answered', gil_worst_late_s=None if since is None
                      else _SLEEPER.worst_since(since))
                _STATE['cancel_callback'] = None

        super().__init__(node, kind, name, traced_execute, cancel_callback=traced_cancel,
                         **kwargs)


# The planning process (planning_worker: process) imports this module as its main one
# ('spawn'), so its planning is traced there, on the same output.
PlanningJob.run = _traced_run
planner.ActionServer = _TracedActionServer

if __name__ == '__main__':
    planner.main()

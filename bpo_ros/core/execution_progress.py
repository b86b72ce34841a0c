"""
The progress record of an execution, kept on disk so a killed run can be resumed.

A record names its plan by :func:`plan_key` (a SHA-256 of the placements, the discs and
the robot description hash) and holds what was done: the placements finished, the report
of every placement started (its discs cleaned, path executed and times: the interrupted
one's too) and the lost discs moved to later placements. :class:`ProgressStore` keeps one
record, ``execution_progress.json`` in its directory, written atomically (a temporary
file in the same directory, then ``os.replace``): a node killed at any instant leaves the
previous record or the new one, never a torn file, since both live in the page cache,
which outlasts the process. Making the record durable against a power loss (fsync of the
file and of the directory) is a background thread's job: under disk load one fsync took up
to 1.1 s, and a cancel's answer waited for it (the record is saved once the robot is at
rest). A power loss between the rename and the fsyncs leaves at worst an empty or older
record, which is reported unusable or resumed from; never a wrong one. Nothing is written
anywhere but that directory. A record that does not parse, does not fit its plan or is
not a regular file is reported and ignored, never trusted.
"""

from dataclasses import dataclass, field
import hashlib
import json
import math
import os
from pathlib import Path
import tempfile
import threading
import time

from bpo_ros.core.execution_plan import ExecutablePlan, PlacementReport
from bpo_ros.core.parameters import cache_root, data_directory
import numpy as np

RECORD_FILE = 'execution_progress.json'
RECORD_FORMAT = 1
#: A record larger than this is not read (a record of 10^6 discs is about 8 MB).
MAX_RECORD_BYTES = 64 * 1024 * 1024


def default_progress_directory() -> Path:
    """``$BPO_ROS_CACHE/execution_node`` (default ``~/.cache/bpo_ros/execution_node``)."""
    return cache_root() / 'execution_node'


def plan_key(plan: ExecutablePlan) -> str:
    """Return the SHA-256 (hex) of the plan's placements, discs and robot hash."""
    digest = hashlib.sha256()

    def add(array, dtype):
        array = np.ascontiguousarray(array, dtype=dtype)
        digest.update(np.array(array.shape, np.int64).tobytes())
        digest.update(array.tobytes())
    digest.update(plan.robot_hash.encode())
    add(plan.centres, '<f8')
    add(plan.normals, '<f8')
    add([plan.radius_m], '<f8')
    for task in plan.placements:
        add(task.pose, '<f8')
        add([task.lift_m], '<f8')
        add(task.disc_indices, '<i8')
    return digest.hexdigest()


@dataclass
class ProgressRecord:
    """What an execution of one plan has done so far."""

    plan_key: str
    #: Placements finished (visiting order indices).
    finished: list = field(default_factory=list)
    #: Reports of the placements started, in visiting order from 0.
    placements: list = field(default_factory=list)
    #: Placement index -> lost discs moved to it from earlier placements.
    carried: dict = field(default_factory=dict)

    @property
    def cleaned(self) -> set:
        """Discs cleaned at any placement."""
        return {int(d) for p in self.placements for d in p.cleaned_discs}


def _report_to_json(report: PlacementReport) -> dict:
    return {
        'planned_pose': [float(v) for v in report.planned_pose],
        'lift_m': float(report.lift_m),
        'planned_discs': [int(i) for i in report.planned_discs],
        'reached_pose': None if report.reached_pose is None
        else [float(v) for v in report.reached_pose],
        'cleaned_discs': [int(i) for i in report.cleaned_discs],
        'planned_path_length_m': float(report.planned_path_length_m),
        'executed_path_length_m': float(report.executed_path_length_m),
        'planned_cleaning_time_s': float(report.planned_cleaning_time_s),
        'cleaning_time_s': float(report.cleaning_time_s),
        'correction_time_s': float(report.correction_time_s),
        'correction_moves': int(report.correction_moves)}


def _whole(value) -> bool:
    # Not int(): it takes 0.7, '1' and True, and a damaged record must not pass for one.
    return isinstance(value, int) and not isinstance(value, bool)


def _discs(values, count: int, what: str) -> np.ndarray:
    if not isinstance(values, list) or not all(_whole(v) for v in values):
        raise ValueError(f'{what} is not a list of disc numbers')
    array = np.array(values, dtype=np.int64)
    if np.any(array < 0) or np.any(array >= count):
        raise ValueError(f'{what} names discs outside 0..{count - 1}')
    return np.unique(array)


def _pose(values, what: str) -> np.ndarray:
    pose = np.asarray(values, dtype=float)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f'{what} is not a finite x, y, yaw')
    return pose


def _number(value, what: str, whole: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int if whole else (int, float)) or \
            not math.isfinite(value) or value < 0:
        raise ValueError(f'{what} = {value!r}; expected a {"whole" if whole else "finite"} '
                         'number >= 0')
    return float(value)


def _report_from_json(data: dict, plan: ExecutablePlan, index: int) -> PlacementReport:
    count = len(plan.centres)
    what = f'placement {index}'
    report = PlacementReport(
        planned_pose=_pose(data['planned_pose'], f'{what} planned_pose'),
        lift_m=float(plan.placements[index].lift_m),
        planned_discs=_discs(data['planned_discs'], count, f'{what} planned_discs'),
        reached_pose=None if data['reached_pose'] is None
        else _pose(data['reached_pose'], f'{what} reached_pose'),
        cleaned_discs=_discs(data['cleaned_discs'], count, f'{what} cleaned_discs'),
        correction_moves=int(_number(data['correction_moves'], f'{what} correction_moves',
                                     whole=True)))
    for name in ('planned_path_length_m', 'executed_path_length_m',
                 'planned_cleaning_time_s', 'cleaning_time_s', 'correction_time_s'):
        setattr(report, name, _number(data[name], f'{what} {name}'))
    task = plan.placements[index]
    if not np.allclose(report.planned_pose, task.pose) or \
            not math.isclose(float(data['lift_m']), task.lift_m, abs_tol=1e-9) or \
            not np.array_equal(report.planned_discs, np.unique(task.disc_indices)):
        raise ValueError(f"{what} is not the plan's placement {index}")
    return report


def record_to_json(record: ProgressRecord) -> dict:
    """Return the record as plain JSON data."""
    return {'format': RECORD_FORMAT, 'plan_key': record.plan_key,
            'saved_at': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
            'finished': sorted(int(i) for i in record.finished),
            'placements': [_report_to_json(p) for p in record.placements],
            'carried': {str(k): [int(d) for d in v] for k, v in record.carried.items()
                        if len(v)}}


def record_from_json(data, plan: ExecutablePlan) -> ProgressRecord:
    """
    Read a record back and check it against its plan.

    :raises ValueError: (or KeyError, TypeError) a record that is not one of this plan.
    """
    if not isinstance(data, dict) or data.get('format') != RECORD_FORMAT:
        raise ValueError(f'not a progress record of format {RECORD_FORMAT}')
    started = data['placements']
    if not isinstance(started, list) or len(started) > len(plan.placements):
        raise ValueError('more placements started than the plan has')
    placements = [_report_from_json(p, plan, k) for k, p in enumerate(started)]
    finished = data['finished']
    if not isinstance(finished, list) or not all(_whole(i) for i in finished):
        raise ValueError('finished is not a list of placement numbers')
    finished = sorted(set(finished))
    if any(not 0 <= i < len(placements) for i in finished):
        raise ValueError('a finished placement was never started')
    carried = {}
    for key, discs in dict(data['carried']).items():
        index = int(key)
        if not 0 <= index < len(plan.placements):
            raise ValueError(f'discs carried to placement {index} of {len(plan.placements)}')
        carried[index] = _discs(discs, len(plan.centres), f'discs carried to {index}')
    return ProgressRecord(plan_key=str(data['plan_key']), finished=finished,
                          placements=placements, carried=carried)


class ProgressStore:
    """
    The one progress record in ``directory`` (created when first written).

    :param directory: resolved here (``~`` expanded, symlinks followed) once; the record
        and its temporary files are only ever written inside it.
    :raises ConfigurationError: ``directory`` exists and is not a directory.
    """

    def __init__(self, directory):
        self.directory = data_directory(directory, 'data_directory')
        self.path = self.directory / RECORD_FILE
        self._durability = _Durability(self.directory, self.path)

    def load(self, plan: ExecutablePlan, key: str) -> tuple[ProgressRecord | None, str]:
        """
        Return (the record of the plan with ``key``, '') or (None, why there is none).

        A record of another plan, a damaged one, or one that is not a regular file is not
        used; the reason says which.
        """
        path = self.path
        if path.is_symlink() or (path.exists() and not path.is_file()):
            return None, f'{path} is not a regular file: not read'
        if not path.exists():
            return None, f'no recorded progress in {self.directory}'
        try:
            if path.stat().st_size > MAX_RECORD_BYTES:
                return None, f'{path} is larger than {MAX_RECORD_BYTES} bytes: not read'
            data = json.loads(path.read_text())
            if not isinstance(data, dict) or data.get('plan_key') != key:
                return None, f'the recorded progress ({path}) is of another plan'
            return record_from_json(data, plan), ''
        except KeyError as error:
            return None, f'the recorded progress ({path}) is unusable: it has no {error}'
        except (OSError, ValueError, TypeError, IndexError) as error:
            return None, f'the recorded progress ({path}) is unusable: {error}'

    def save(self, record: ProgressRecord) -> None:
        """
        Replace the record atomically.

        :raises OSError: the directory cannot be created or written.
        """
        self.directory.mkdir(parents=True, exist_ok=True)
        text = json.dumps(record_to_json(record), separators=(',', ':'))
        descriptor, temporary = tempfile.mkstemp(dir=self.directory, prefix='.progress.',
                                                 suffix='.partial')
        try:
            with os.fdopen(descriptor, 'w') as stream:
                stream.write(text)
            os.replace(temporary, self.path)
            temporary = None
        finally:
            if temporary is not None:
                Path(temporary).unlink(missing_ok=True)
        self._durability.request()

    def clear(self) -> None:
        """Remove the record (a run finished, or a new one starts)."""
        if self.path.is_symlink() or self.path.is_file():
            self.path.unlink(missing_ok=True)
            self._durability.request()

    def wait_durable(self, timeout_s: float | None = None) -> bool:
        """
        Wait until what was saved or cleared is on disk.

        :returns: False if ``timeout_s`` passed first, or an fsync failed
            (:attr:`durability_error` says how).
        """
        return self._durability.wait(timeout_s)

    @property
    def durability_error(self) -> OSError | None:
        """Return the last fsync's failure (of the record or its directory), if it failed."""
        return self._durability.error


class _Durability:
    """
    A thread that fsyncs the record and its directory after each change.

    It ends after :data:`IDLE_S` without a change and is started again by the next one, so
    stores made and dropped leave no thread behind.
    """

    IDLE_S = 5.0

    def __init__(self, directory: Path, path: Path):
        self._directory, self._path = directory, path
        self._changed = threading.Condition()
        self._pending = 0           # changes not yet on disk
        self._thread = None
        self.error = None

    def request(self) -> None:
        with self._changed:
            self._pending += 1
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name='progress-fsync',
                                                daemon=True)
                self._thread.start()
            self._changed.notify_all()

    def wait(self, timeout_s: float | None) -> bool:
        with self._changed:
            done = self._changed.wait_for(lambda: self._pending == 0, timeout_s)
            return done and self.error is None

    def _run(self) -> None:
        while True:
            with self._changed:
                if not self._changed.wait_for(lambda: self._pending > 0, self.IDLE_S):
                    self._thread = None
                    return
                covered = self._pending     # one pair of fsyncs covers every change so far
            error = None
            for target in (self._path, self._directory):
                try:
                    # Non-blocking: a FIFO put in the record's place must not hang the open.
                    descriptor = os.open(target, os.O_RDONLY | os.O_NONBLOCK)
                except FileNotFoundError:   # the record was cleared meanwhile
                    continue
                except OSError as failure:
                    error = failure
                    continue
                try:
                    os.fsync(descriptor)
                except OSError as failure:
                    error = failure         # the rename stands: the record is only not durable
                finally:
                    os.close(descriptor)
            with self._changed:
                self._pending -= covered
                self.error = error
                self._changed.notify_all()

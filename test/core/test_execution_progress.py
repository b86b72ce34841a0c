"""
The executor's progress record on small made-up plans: its key, its JSON, its checks, its file.

Oracles share no code with the module: the key is compared between plans that differ in
one field (and equal ones), the JSON written is read as plain JSON, and every damage a
record can suffer is applied by hand to a good record's JSON.
"""

from dataclasses import replace
import json
import os
from pathlib import Path
import re

from bpo_ros.core import execution_progress
from bpo_ros.core.errors import ConfigurationError
from bpo_ros.core.execution_plan import ExecutablePlan, PlacementReport, PlacementTask
from bpo_ros.core.execution_progress import plan_key, ProgressRecord, ProgressStore
from bpo_ros.core.execution_progress import RECORD_FILE, record_from_json, record_to_json
import numpy as np
import pytest


def small_plan(robot_hash='ab' * 32) -> ExecutablePlan:
    """Two placements over six discs: 0-2 from the first, 3-5 from the second."""
    centres = np.column_stack([np.arange(6) * 0.05, np.zeros(6), np.full(6, 0.8)])
    normals = np.tile([0.0, 0.0, 1.0], (6, 1))
    return ExecutablePlan(
        placements=(PlacementTask(pose=np.array([0.0, -0.6, 1.5]), lift_m=0.3,
                                  disc_indices=np.array([0, 1, 2])),
                    PlacementTask(pose=np.array([0.25, -0.6, 1.6]), lift_m=0.45,
                                  disc_indices=np.array([5, 3, 4]))),
        centres=centres, normals=normals, radius_m=0.02, robot_hash=robot_hash)


def report_of(plan, index, cleaned, **values) -> PlacementReport:
    task = plan.placements[index]
    return PlacementReport(planned_pose=task.pose.copy(), lift_m=task.lift_m,
                           planned_discs=np.unique(task.disc_indices),
                           cleaned_discs=np.asarray(cleaned, dtype=np.int64), **values)


def full_record(plan) -> ProgressRecord:
    """Placement 0 finished with every number set; placement 1 started; discs carried."""
    first = report_of(plan, 0, [0, 2], reached_pose=np.array([0.004, -0.597, 1.51]),
                      planned_path_length_m=0.75, executed_path_length_m=0.5,
                      planned_cleaning_time_s=12.5, cleaning_time_s=13.25,
                      correction_time_s=4.0, correction_moves=2)
    second = report_of(plan, 1, [5], planned_path_length_m=0.5)
    return ProgressRecord(plan_key=plan_key(plan), finished=[0], placements=[first, second],
                          carried={1: np.array([1])})


# -- the plan's key ----------------------------------------------------------------------------

def test_the_key_is_a_sha256_that_every_field_of_the_plan_changes():
    plan = small_plan()
    key = plan_key(plan)
    assert re.fullmatch('[0-9a-f]{64}', key)
    # The same values in other containers and integer widths: the same plan.
    same = replace(plan, centres=plan.centres.tolist(), placements=tuple(
        replace(t, disc_indices=t.disc_indices.astype(np.int32), pose=list(t.pose))
        for t in plan.placements))
    assert plan_key(same) == key
    # Whole numbers given as integers are the same plan as given as floats.
    whole = replace(plan, centres=np.arange(18).reshape(6, 3), normals=np.tile([0, 0, 1], (6, 1)),
                    radius_m=1, placements=tuple(replace(t, pose=np.array([k, -1, 2]), lift_m=1)
                                                 for k, t in enumerate(plan.placements)))
    floats = replace(whole, centres=whole.centres.astype(float),
                     normals=whole.normals.astype(float), radius_m=1.0, placements=tuple(
                         replace(t, pose=t.pose.astype(float), lift_m=1.0)
                         for t in whole.placements))
    assert plan_key(whole) == plan_key(floats)
    first, second = plan.placements
    others = {
        'robot hash': replace(plan, robot_hash='cd' * 32),
        'a centre': replace(plan, centres=plan.centres + [0.0, 0.0, 1e-9]),
        'a normal': replace(plan, normals=np.tile([0.0, 0.1, 0.995], (6, 1))),
        'the radius': replace(plan, radius_m=0.021),
        'a pose': replace(plan, placements=(replace(first, pose=first.pose + [0, 0, 1e-6]),
                                            second)),
        'a lift': replace(plan, placements=(replace(first, lift_m=0.31), second)),
        'the discs': replace(plan, placements=(replace(first, disc_indices=np.array([0, 1])),
                                               replace(second, disc_indices=np.array(
                                                   [2, 5, 3, 4])))),
        'the order': replace(plan, placements=(second, first)),
        'one placement fewer': replace(plan, placements=(first,)),
        # Shapes count: the same numbers in other rows are another plan.
        'the disc split': replace(plan, placements=(
            replace(first, disc_indices=np.array([0, 1, 2, 5])),
            replace(second, disc_indices=np.array([3, 4])))),
    }
    keys = {name: plan_key(other) for name, other in others.items()}
    assert key not in keys.values(), [n for n, k in keys.items() if k == key]
    assert len(set(keys.values())) == len(keys)


# -- the record as JSON ------------------------------------------------------------------------

def test_a_record_reads_back_as_it_was_written_through_plain_json():
    plan = small_plan()
    record = full_record(plan)
    text = json.dumps(record_to_json(record))
    data = json.loads(text)
    # What a reader of the file sees (plain JSON, no numpy types).
    assert data['format'] == 1 and data['plan_key'] == plan_key(plan)
    assert re.fullmatch(r'\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ', data['saved_at'])
    assert data['finished'] == [0] and data['carried'] == {'1': [1]}
    first = data['placements'][0]
    assert first == {'planned_pose': [0.0, -0.6, 1.5], 'lift_m': 0.3, 'planned_discs': [0, 1, 2],
                     'reached_pose': [0.004, -0.597, 1.51], 'cleaned_discs': [0, 2],
                     'planned_path_length_m': 0.75, 'executed_path_length_m': 0.5,
                     'planned_cleaning_time_s': 12.5, 'cleaning_time_s': 13.25,
                     'correction_time_s': 4.0, 'correction_moves': 2}
    assert data['placements'][1]['reached_pose'] is None
    assert data['placements'][1]['planned_discs'] == [3, 4, 5]
    back = record_from_json(data, plan)
    assert back.plan_key == record.plan_key and back.finished == [0]
    assert list(back.carried) == [1] and back.carried[1].tolist() == [1]
    assert back.cleaned == {0, 2, 5}
    for read, written in zip(back.placements, record.placements):
        for name in ('planned_path_length_m', 'executed_path_length_m',
                     'planned_cleaning_time_s', 'cleaning_time_s', 'correction_time_s',
                     'correction_moves', 'lift_m'):
            assert getattr(read, name) == getattr(written, name), name
        assert read.planned_pose.tolist() == written.planned_pose.tolist()
        assert read.cleaned_discs.tolist() == written.cleaned_discs.tolist()
        assert read.planned_discs.tolist() == written.planned_discs.tolist()
        if written.reached_pose is None:
            assert read.reached_pose is None
        else:
            assert read.reached_pose.tolist() == written.reached_pose.tolist()
    assert isinstance(back.placements[0].correction_moves, int)
    assert back.placements[0].cleaned_discs.dtype == np.int64
    # No discs cleaned yet: an empty int64 array, as a report starts.
    empty = record_from_json(damaged(data, ('placements', 1, 'cleaned_discs'), []), plan)
    assert empty.placements[1].cleaned_discs.dtype == np.int64
    assert empty.placements[1].cleaned_discs.shape == (0,)
    # A lift within 1e-9 m of the plan's is the plan's, also near 0 (absolute, not relative).
    low = replace(plan, placements=(replace(plan.placements[0], lift_m=0.0),
                                    plan.placements[1]))
    near = damaged(data, ('placements', 0, 'lift_m'), 5e-10)
    assert record_from_json(near, low).placements[0].lift_m == 0.0
    with pytest.raises(ValueError, match="not the plan's placement 0"):
        record_from_json(damaged(data, ('placements', 0, 'lift_m'), 2e-9), low)


def test_the_default_directory_is_under_the_cache_root(monkeypatch, tmp_path):
    monkeypatch.setenv('BPO_ROS_CACHE', str(tmp_path / 'cache'))
    assert execution_progress.default_progress_directory() == tmp_path / 'cache' / \
        'execution_node'


def test_the_json_sorts_finished_drops_empty_carries_and_cleaned_is_the_union():
    plan = small_plan()
    record = ProgressRecord(plan_key='k', finished=[np.int64(1), 0],
                            placements=[report_of(plan, 0, [2, 0]), report_of(plan, 1, [2, 4])],
                            carried={0: [], 1: np.array([0, 1])})
    data = record_to_json(record)
    assert data['finished'] == [0, 1] and type(data['finished'][0]) is int
    assert data['carried'] == {'1': [0, 1]}
    assert json.loads(json.dumps(data)) == data
    assert record.cleaned == {0, 2, 4}
    assert ProgressRecord(plan_key='k').cleaned == set()
    # Cleaned discs read back unique and sorted, as they are counted.
    data['placements'][0]['cleaned_discs'] = [2, 0, 2]
    back = record_from_json(data, plan)
    assert back.placements[0].cleaned_discs.tolist() == [0, 2]
    assert back.finished == [0, 1]


def damaged(data, path, value):
    """Return a deep copy of ``data``, the item at ``path`` (keys, indices) set or deleted."""
    data = json.loads(json.dumps(data))
    *parents, last = path
    target = data
    for key in parents:
        target = target[key]
    if value is DELETE:
        del target[last]
    else:
        target[last] = value
    return data


DELETE = object()

#: Damage to a good record (full_record of small_plan): the item changed, its new value,
#: and words the refusal must hold (ending in '$': its whole message).
DAMAGE = [
    (('format',), 2, 'format 1'),
    (('format',), DELETE, 'format 1'),
    (('placements',), [{}] * 3, 'more placements started than the plan has$'),
    (('finished',), [2], 'a finished placement was never started$'),
    (('finished',), [-1], 'never started'),
    (('carried',), {'2': [0]}, 'placement 2 of 2'),
    (('carried',), {'-1': [0]}, 'placement -1'),
    (('carried', '1'), [6], 'outside 0..5'),
    (('carried', '1'), [-1], 'outside 0..5'),
    (('placements', 0, 'cleaned_discs'), [6], 'placement 0 cleaned_discs'),
    (('placements', 0, 'cleaned_discs'), [-1], 'outside 0..5'),
    (('placements', 1, 'planned_discs'), [3, 4, 6], 'placement 1 planned_discs'),
    (('placements', 1, 'planned_discs'), [3, 4], "not the plan's placement 1"),
    (('placements', 0, 'planned_pose'), [0.0, -0.6, 1.6], "not the plan's placement 0"),
    (('placements', 0, 'planned_pose'), [0.0, -0.6], 'planned_pose is not a finite'),
    (('placements', 0, 'planned_pose'), [0.0, None, 1.5], 'planned_pose is not a finite'),
    (('placements', 0, 'lift_m'), 0.31, "not the plan's placement 0"),
    (('placements', 0, 'reached_pose'), [0.0, 'nan', 1.5], 'reached_pose is not a finite'),
    (('placements', 0, 'reached_pose'), [[0.0, 0.0, 1.5]], 'reached_pose is not a finite'),
    (('placements', 0, 'cleaning_time_s'), -1.0,
     'placement 0 cleaning_time_s = -1.0; expected a finite number >= 0'),
    (('placements', 0, 'correction_time_s'), 'slow', 'correction_time_s'),
    (('placements', 0, 'executed_path_length_m'), True, 'executed_path_length_m = True'),
    (('placements', 0, 'planned_path_length_m'), None, 'planned_path_length_m'),
    (('placements', 0, 'correction_moves'), -2, 'correction_moves = -2'),
    (('placements', 0, 'planned_cleaning_time_s'), DELETE, 'planned_cleaning_time_s'),
    # Disc and placement numbers are whole numbers, not anything int() accepts.
    (('placements', 0, 'cleaned_discs'), [0.5, 2], 'cleaned_discs'),
    (('placements', 0, 'cleaned_discs'), ['1'],
     'placement 0 cleaned_discs is not a list of disc numbers'),
    (('placements', 0, 'cleaned_discs'), 3, 'placement 0 cleaned_discs is not a list'),
    (('placements', 0, 'cleaned_discs'), [[0, 2]], 'placement 0 cleaned_discs is not a list'),
    (('placements', 0, 'cleaned_discs'), [True], 'cleaned_discs'),
    (('placements', 0, 'correction_moves'), 1.5,
     'placement 0 correction_moves = 1.5; expected a whole number >= 0'),
    (('finished',), [0.7], 'finished is not a list of placement numbers$'),
    (('finished',), ['0'], 'finished'),
    (('carried', '1'), [1.5], 'discs carried to 1 is not a list of disc numbers'),
]


@pytest.mark.parametrize('path, value, words', DAMAGE,
                         ids=[f'{"/".join(map(str, p))}={v if v is not DELETE else "deleted"}'
                              for p, v, _ in DAMAGE])
def test_a_damaged_record_is_refused_naming_what_is_wrong(path, value, words):
    plan = small_plan()
    good = record_to_json(full_record(plan))
    record_from_json(json.loads(json.dumps(good)), plan)        # the undamaged one reads
    with pytest.raises((ValueError, KeyError, TypeError)) as refused:
        record_from_json(damaged(good, path, value), plan)
    if words.endswith('$'):
        assert str(refused.value) == words[:-1]
    else:
        assert words in str(refused.value)


def test_a_record_that_is_no_dictionary_is_refused():
    for data in (None, [], 'record', 1):
        with pytest.raises(ValueError, match='not a progress record of format 1'):
            record_from_json(data, small_plan())


# -- the store ---------------------------------------------------------------------------------

def test_the_store_saves_loads_and_clears_one_record(tmp_path):
    plan = small_plan()
    store = ProgressStore(tmp_path / 'a' / 'b')
    assert not (tmp_path / 'a').exists()            # created when first written
    record, note = store.load(plan, plan_key(plan))
    assert record is None and note == f'no recorded progress in {tmp_path / "a" / "b"}'
    store.save(full_record(plan))
    assert store.path == tmp_path / 'a' / 'b' / RECORD_FILE
    assert sorted(os.listdir(tmp_path / 'a' / 'b')) == [RECORD_FILE]
    assert json.loads(store.path.read_text())['finished'] == [0]
    record, note = store.load(plan, plan_key(plan))
    assert note == '' and record.finished == [0] and record.cleaned == {0, 2, 5}
    # Another plan's key: not this plan's record.
    other = replace(plan, robot_hash='cd' * 32)
    record, note = store.load(other, plan_key(other))
    assert record is None and note == f'the recorded progress ({store.path}) is of another plan'
    # A second save replaces the first.
    store.save(ProgressRecord(plan_key=plan_key(plan)))
    record, _ = store.load(plan, plan_key(plan))
    assert record.finished == [] and record.placements == []
    assert store.wait_durable(5.0)
    store.clear()
    assert not store.path.exists() and store.path.parent.is_dir()
    store.clear()                                   # nothing to clear: no error
    assert store.wait_durable(5.0)


def test_the_store_resolves_its_directory_and_refuses_a_file_there(tmp_path, monkeypatch):
    monkeypatch.setenv('HOME', str(tmp_path))
    store = ProgressStore('~/data/../records')
    assert store.directory == tmp_path / 'records'
    (tmp_path / 'target').mkdir()
    (tmp_path / 'link').symlink_to(tmp_path / 'target')
    assert ProgressStore(tmp_path / 'link').directory == tmp_path / 'target'
    (tmp_path / 'plain').write_text('x')
    with pytest.raises(ConfigurationError, match='plain exists and is not a directory'):
        ProgressStore(tmp_path / 'plain')


def test_what_is_not_a_regular_record_file_is_not_read(tmp_path, monkeypatch):
    plan = small_plan()
    key = plan_key(plan)
    store = ProgressStore(tmp_path / 'data')
    store.path.mkdir(parents=True)                  # a directory in the record's place
    record, note = store.load(plan, key)
    assert record is None and note == f'{store.path} is not a regular file: not read'
    store.path.rmdir()
    store.path.write_text('{not json')
    record, note = store.load(plan, key)
    assert record is None and note.startswith(f'the recorded progress ({store.path}) is '
                                              'unusable: ')
    store.path.write_text('[1, 2]')                 # JSON, not a record
    assert 'of another plan' in store.load(plan, key)[1]
    # Larger than the bound: refused before it is read.
    store.save(full_record(plan))
    size = store.path.stat().st_size
    monkeypatch.setattr(execution_progress, 'MAX_RECORD_BYTES', size - 1)
    record, note = store.load(plan, key)
    assert record is None and note == f'{store.path} is larger than {size - 1} bytes: not read'
    monkeypatch.setattr(execution_progress, 'MAX_RECORD_BYTES', size)
    assert store.load(plan, key)[0] is not None
    # A symlink is not followed, and clear removes the link alone.
    target = tmp_path / 'elsewhere.json'
    target.write_text(store.path.read_text())
    store.path.unlink()
    store.path.symlink_to(target)
    assert 'not a regular file' in store.load(plan, key)[1]
    store.clear()
    assert not store.path.is_symlink() and target.is_file()


def test_a_failed_save_keeps_the_old_record_and_leaves_no_temporary_file(tmp_path,
                                                                         monkeypatch):
    plan = small_plan()
    store = ProgressStore(tmp_path)
    store.save(full_record(plan))
    before = store.path.read_text()

    def failing_replace(source, destination):
        assert Path(source).parent == tmp_path and Path(source).name.endswith('.partial')
        raise OSError(28, 'no space left on device')

    monkeypatch.setattr(execution_progress.os, 'replace', failing_replace)
    with pytest.raises(OSError, match='no space'):
        store.save(ProgressRecord(plan_key=plan_key(plan)))
    assert sorted(os.listdir(tmp_path)) == [RECORD_FILE]
    assert store.path.read_text() == before


def test_discs_may_be_carried_to_any_placement_of_the_plan():
    plan = small_plan()
    data = record_to_json(full_record(plan))
    data['carried'] = {'0': [4], '1': [1, 0]}
    back = record_from_json(data, plan)
    assert {k: v.tolist() for k, v in back.carried.items()} == {0: [4], 1: [0, 1]}


def test_the_temporary_file_is_hidden_beside_the_record(tmp_path, monkeypatch):
    seen = []
    real_replace = os.replace

    def replace_and_see(source, destination):
        seen.append(Path(source))
        real_replace(source, destination)

    monkeypatch.setattr(execution_progress.os, 'replace', replace_and_see)
    store = ProgressStore(tmp_path)
    store.save(ProgressRecord(plan_key='k'))
    assert seen[0].parent == tmp_path and seen[0].name.startswith('.progress.')
    assert seen[0].name.endswith('.partial') and not seen[0].exists()


class Fsyncs:
    """os.fsync that records what it syncs, and can be held until released."""

    def __init__(self, monkeypatch):
        import threading
        self.synced, self.release = [], threading.Event()
        self.release.set()
        self._real = os.fsync
        monkeypatch.setattr(execution_progress.os, 'fsync', self)

    def __call__(self, descriptor):
        self.release.wait(10.0)
        self.synced.append(os.readlink(f'/proc/self/fd/{descriptor}'))
        self._real(descriptor)


def test_changes_made_while_an_fsync_runs_are_synced_too(tmp_path, monkeypatch):
    import time
    fsyncs = Fsyncs(monkeypatch)
    store = ProgressStore(tmp_path)
    fsyncs.release.clear()
    store.save(ProgressRecord(plan_key='first'))
    # The fsync of the first save is held; waiting for it ends at the timeout.
    started = time.monotonic()
    assert not store.wait_durable(0.2)
    assert 0.15 < time.monotonic() - started < 2.0
    store.save(ProgressRecord(plan_key='second'))
    store.save(ProgressRecord(plan_key='third'))
    fsyncs.release.set()
    assert store.wait_durable(5.0)
    # A pair of fsyncs (record, directory) for the first save (its file replaced since:
    # '(deleted)'), and one after the others.
    records = [s for s in fsyncs.synced if s.startswith(str(store.path))]
    assert len(records) >= 2 and records[-1] == str(store.path)
    assert fsyncs.synced.count(str(store.directory)) >= 2
    thread = store._durability._thread
    assert thread.daemon and thread.name == 'progress-fsync'   # never holds up an exit
    before = fsyncs.synced.count(str(store.directory))
    store.clear()                   # the record is gone: its directory is still synced
    assert store.wait_durable(5.0)
    assert fsyncs.synced.count(str(store.directory)) == before + 1


def test_a_record_that_cannot_be_opened_is_told_and_its_directory_still_synced(
        tmp_path, monkeypatch):
    import errno
    fsyncs = Fsyncs(monkeypatch)
    store = ProgressStore(tmp_path)
    real_open = os.open

    def refusing_open(path, flags, *rest):
        if Path(path) == store.path:
            raise PermissionError(errno.EACCES, 'permission denied', str(path))
        return real_open(path, flags, *rest)

    monkeypatch.setattr(execution_progress.os, 'open', refusing_open)
    store.save(ProgressRecord(plan_key='k'))
    assert not store.wait_durable(5.0)
    assert isinstance(store.durability_error, PermissionError)
    assert fsyncs.synced == [str(store.directory)]


def test_a_fifo_in_the_records_place_does_not_hang_the_fsyncs(tmp_path):
    store = ProgressStore(tmp_path)
    store.save(ProgressRecord(plan_key='k'))
    assert store.wait_durable(5.0)
    store.path.unlink()
    os.mkfifo(store.path)
    store._durability.request()         # as a save would: the thread opens the FIFO
    assert not store.wait_durable(5.0)  # no writer: a blocking open would hang here
    assert store.durability_error is not None
    store.save(ProgressRecord(plan_key='k'))     # a real record replaces it
    assert store.wait_durable(5.0) and store.durability_error is None


def test_a_fresh_store_has_nothing_to_sync_and_no_error(tmp_path):
    store = ProgressStore(tmp_path)
    assert store.wait_durable(0.1) and store.durability_error is None


def test_the_record_is_stamped_in_utc(monkeypatch):
    import calendar
    import time
    monkeypatch.setenv('TZ', 'EST+05')
    time.tzset()
    try:
        before = time.time()
        stamp = record_to_json(ProgressRecord(plan_key='k'))['saved_at']
        after = time.time()
    finally:
        monkeypatch.undo()
        time.tzset()
    seconds = calendar.timegm(time.strptime(stamp, '%Y-%m-%dT%H:%M:%SZ'))
    assert int(before) - 1 <= seconds <= after + 1

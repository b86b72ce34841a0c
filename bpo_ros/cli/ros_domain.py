"""
A ROS domain of this process's own, so that DDS traffic of two runs never meets.

Every script, test session and benchmark of bpo_ros keeps discovery on loopback
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and takes a free ``ROS_DOMAIN_ID`` with a
lock file per domain, held until the process exits. Ranges: shells 1..49 (scripts/env.bash
picks one per checkout), test sessions and scripted runs 50..101 (ids above 101 overlap
Linux's ephemeral ports).

Taking a domain also removes the Fast DDS shared-memory files of processes that died
without deleting their participant (killed, or left without finalisation), and points
Fast DDS at the project's profile (:func:`use_fastdds_profile`), as the nodes do at start.
"""

import fcntl
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile

_LOCKS = Path(tempfile.gettempdir()) / 'bpo_ros_test_domains'
_held = []


def domains_in_use() -> set[int]:
    """
    Domains of the live processes of this machine (their ROS_DOMAIN_ID), where readable.

    A node orphaned by a killed run keeps its domain after the run's lock is gone; a new
    run in that domain would talk to it.
    """
    used = set()
    for environ in Path('/proc').glob('[0-9]*/environ'):
        try:
            for entry in environ.read_bytes().split(b'\0'):
                if entry.startswith(b'ROS_DOMAIN_ID='):
                    used.add(int(entry.split(b'=', 1)[1] or -1))
        except (OSError, ValueError):
            continue
    return used


def remove_dead_shared_memory() -> bool:
    """
    Remove Fast DDS's shared-memory segments and ports whose owner process is gone.

    A segment or port whose lock file no one holds belongs to a process that died without
    deleting its participant (kill -9, a crash). Left there, its ports are reused by the
    next participants of the domain and their traffic came seconds late or not at all
    (test_burst after the modules that kill nodes on purpose). Fast DDS's own
    ``fastdds shm clean`` does it (the ROS wheels install it beside the interpreter).

    :return: whether the tool ran (False where it is not installed).
    """
    beside = Path(sys.executable).parent / 'fastdds'
    tool = str(beside) if beside.is_file() else shutil.which('fastdds')
    if tool is None:
        return False
    try:
        subprocess.run([tool, 'shm', 'clean'], stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=30, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return True


#: Environment variable naming Fast DDS's XML profiles file (Fast DDS 2.x).
FASTDDS_PROFILES_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'


def use_fastdds_profile() -> str | None:
    """
    Have this process's DDS participants (and its children's) use ``config/fastdds_profile.xml``.

    Call it before rclpy is initialised: Fast DDS reads the file when its first participant
    is made. A file the environment names already is kept (the user's own tuning).

    :return: the profiles file in effect; None where the shipped one is not found.
    """
    from bpo_ros.core.parameters import shipped_config_file
    if not os.environ.get(FASTDDS_PROFILES_VARIABLE):
        shipped = shipped_config_file('fastdds_profile.xml')
        if shipped is None:
            return None
        os.environ[FASTDDS_PROFILES_VARIABLE] = str(shipped)
    return os.environ[FASTDDS_PROFILES_VARIABLE]


def claim_domain(first: int = 50, last: int = 101) -> int:
    """
    Take the first free domain in [first, last], set it (and loopback discovery) in os.environ.

    Free: no other run holds its lock and no live process has it in its environment.

    :raises RuntimeError: every domain of the range is taken.
    """
    _LOCKS.mkdir(exist_ok=True)
    busy = domains_in_use()
    for domain in range(first, last + 1):
        if domain in busy:
            continue
        stream = open(_LOCKS / f'{domain}.lock', 'w')
        try:
            fcntl.flock(stream, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            stream.close()
            continue
        _held.append(stream)    # held (and the domain ours) until this process exits
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ['ROS_DOMAIN_ID'] = str(domain)
        use_fastdds_profile()
        remove_dead_shared_memory()
        return domain
    raise RuntimeError(f'no free ROS domain in {first}..{last}: every lock in {_LOCKS} is held')


def die_with_parent():
    """
    Ask Linux to stop this process when its parent dies (``preexec_fn`` of a node).

    A node started by a script or a test that is killed outright would otherwise live on,
    orphaned, in a domain the next run may take.
    """
    import ctypes
    import signal
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)    # PR_SET_PDEATHSIG
    except OSError:
        pass        # not Linux: the lock files and domains_in_use() still keep runs apart

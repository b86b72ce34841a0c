"""
A ROS domain of this process's own, so that DDS traffic of two runs never meets.

Every script, test session and benchmark of bpo_ros keeps discovery on loopback
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and takes a free ``ROS_DOMAIN_ID`` with a
lock file per domain, held until the process exits. Ranges: shells 1..49 (scripts/env.bash
picks one per checkout), test sessions and scripted runs 50..101 (ids above 101 overlap
Linux's ephemeral ports).
"""

import fcntl
import os
from pathlib import Path
import tempfile

_LOCKS = Path(tempfile.gettempdir()) / 'bpo_ros_test_domains'
_held = []


def claim_domain(first: int = 50, last: int = 101) -> int:
    """
    Take the first free domain in [first, last], set it (and loopback discovery) in os.environ.

    :raises RuntimeError: every domain of the range is taken.
    """
    _LOCKS.mkdir(exist_ok=True)
    for domain in range(first, last + 1):
        stream = open(_LOCKS / f'{domain}.lock', 'w')
        try:
            fcntl.flock(stream, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            stream.close()
            continue
        _held.append(stream)    # held (and the domain ours) until this process exits
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ['ROS_DOMAIN_ID'] = str(domain)
        return domain
    raise RuntimeError(f'no free ROS domain in {first}..{last}: every lock in {_LOCKS} is held')

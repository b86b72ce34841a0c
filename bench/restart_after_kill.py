"""
Fast DDS's kill -9 restart bug: whether a long-lived client reaches the restarted node.

A client process publishes ``--burst`` pings of ``--size`` bytes per period on ``ping`` to
an echo node (a child process of this script) that answers on ``pong`` with its pid. Each
round kills the echo node outright, removes the dead node's shared-memory files (``fastdds
shm clean``, as the README says to before a restart), starts it again and waits up to
``--wait`` seconds for an answer from the new pid. Printed per round: the seconds until
the new node answered, or "none"; at the end, how many rounds it answered and, for the
first round it did not, whether a fresh third process got answers from that node while
the old client still received them (only the old client's sends lost: the README's
known issue, eProsima/Fast-DDS#5053 and #5469).

    python bench/restart_after_kill.py                   # 14 rounds, 10 x 60 kB pings
    python bench/restart_after_kill.py --size 0 --burst 1   # small pings

Measured here (Fast DDS 2.14 of the Jazzy wheels, stop 32, a first version of this
script): with 10 x 60 kB pings the client lost the restarted node for good after 3, 5 and
8 rounds in three runs; this script, one run: answered rounds 0-3, then none of 4-13 (a
fresh process was answered meanwhile, and the old client received those answers).
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _ros_node(name: str):
    """Return a node of its own for a child process (dies with the script, our profile)."""
    from bpo_ros.cli.ros_domain import die_with_parent, use_fastdds_profile
    die_with_parent()
    use_fastdds_profile()
    import rclpy
    rclpy.init()
    return rclpy.create_node(name)


def echo_node() -> None:
    """Answer each ping with this process's pid (the echo node's side)."""
    import rclpy
    from std_msgs.msg import String
    node = _ros_node('restart_after_kill_echo')
    pong = node.create_publisher(String, 'pong', 10)
    node.create_subscription(String, 'ping', lambda _: pong.publish(String(data=str(os.getpid()))),
                             10)
    rclpy.spin(node)


def prober(seconds: float) -> None:
    """Ping and pong for ``seconds`` from a fresh process; print whether the node answered."""
    import rclpy
    from std_msgs.msg import String
    node = _ros_node('restart_after_kill_prober')
    answers = []
    node.create_subscription(String, 'pong', lambda m: answers.append(m.data), 10)
    ping = node.create_publisher(String, 'ping', 10)
    pong = node.create_publisher(String, 'pong', 10)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        ping.publish(String(data='probe'))
        pong.publish(String(data='probe'))
        rclpy.spin_once(node, timeout_sec=0.05)
    print(f'answered {any(a != "probe" for a in answers)}', flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rounds', type=int, default=14)
    parser.add_argument('--size', type=int, default=60000, help='bytes per ping')
    parser.add_argument('--burst', type=int, default=10, help='pings per period (50 ms)')
    parser.add_argument('--wait', type=float, default=30.0,
                        help='seconds a restarted node has to answer')
    parser.add_argument('--role', choices=['client', 'echo', 'prober'], default='client',
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == 'echo':
        return echo_node()
    if args.role == 'prober':
        return prober(args.wait)
    from bpo_ros.cli.ros_domain import claim_domain, remove_dead_shared_memory
    domain = claim_domain(50, 101)          # loopback only, a domain of this run's own
    import rclpy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node('restart_after_kill_client')
    answers = []
    node.create_subscription(String, 'pong', lambda m: answers.append(m.data), 10)
    ping = node.create_publisher(String, 'ping', 10)
    payload = 'x' * args.size

    def start(role='echo', *extra):
        # Only the prober's output is read; the echo node prints nothing.
        return subprocess.Popen([sys.executable, __file__, '--role', role, *extra],
                                stdout=subprocess.PIPE if role == 'prober' else None,
                                text=True)

    def send_for(seconds, until=None):
        deadline, started = time.monotonic() + seconds, time.monotonic()
        while time.monotonic() < deadline:
            for _ in range(args.burst):
                ping.publish(String(data=payload))
            rclpy.spin_once(node, timeout_sec=0.05)
            if until is not None and until():
                return time.monotonic() - started
        return None

    echo = start()
    answered, diagnosed = [], False
    try:
        first = send_for(args.wait, lambda: str(echo.pid) in answers)
        print(f'domain {domain}; first answer after '
              f'{"none" if first is None else f"{first:.2f} s"}', flush=True)
        for number in range(args.rounds):
            for _ in range(args.burst):     # a burst in flight as the node dies
                ping.publish(String(data=payload))
            echo.kill()
            echo.wait()
            remove_dead_shared_memory()
            echo = start()
            seconds = send_for(args.wait, lambda: str(echo.pid) in answers)
            answered.append(seconds is not None)
            print(f'round {number}: {"none" if seconds is None else f"{seconds:.2f} s"}',
                  flush=True)
            if seconds is None and not diagnosed:
                diagnosed, before = True, len(answers)
                probe = start('prober', '--wait', '8')
                send_for(9.0)
                third = probe.communicate(timeout=30)[0].strip()
                print(f'  a fresh process: {third}; the old client received the '
                      f"node's answers to it: {str(echo.pid) in answers[before:]}", flush=True)
    finally:
        echo.kill()
        echo.wait()
        remove_dead_shared_memory()
    print(f'answered {sum(answered)} of {len(answered)} rounds '
          f'({args.burst} x {args.size} B pings per 50 ms)')


if __name__ == '__main__':
    main()

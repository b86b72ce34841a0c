"""
Service answers under a burst of callers: how many planner_node answered and never arrived.

Starts planner_node (the reliability suite's quick settings, DDS on loopback in a domain of
this run's own), makes ``--participants`` callers (each a DDS participant of its own, in
this process) with ``--clients-each`` service clients, has every client's request answered
once, then sends ``--bursts`` bursts of one request per client at once (the table's 72 kB
cloud) and prints, per burst, each client's answer code (0 plan, 7 BUSY, None: none within
15 s), the slowest BUSY answer, and whether a later request of a client whose answer never
came is answered.

    python bench/service_burst.py                            # 20 participants x 1 client
    python bench/service_burst.py --participants 1 --clients-each 20
    python bench/service_burst.py --depth 10 --fastdds-defaults   # as before the fixes

Two causes, both in the callers' DDS side, were found with it (2026-12-15, idle machine):

- Fast DDS delivers every answer of a service to every client's reply reader, which keeps
  its last ``depth`` untaken. At the default depth 10, 1-7 of each burst's 19 BUSY
  answers never arrived at 20 one-client participants; none at CALLER_QOS's 64.
- One participant writing 20 requests of 72 kB at once overfills its shared-memory
  segment; the requests that did not fit were repaired on the writer's heartbeat, 3 s by
  default: BUSY 3.0 s late. With config/fastdds_profile.xml (heartbeat 0.1 s), 0.2 s.
"""

import argparse
import os
from pathlib import Path
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--participants', type=int, default=20)
    parser.add_argument('--clients-each', type=int, default=1)
    parser.add_argument('--bursts', type=int, default=3)
    parser.add_argument('--fastdds-defaults', action='store_true',
                        help="Fast DDS's own defaults, not config/fastdds_profile.xml")
    parser.add_argument('--depth', type=int, default=None,
                        help="the clients' reply depth (default: CALLER_QOS's, 64)")
    args = parser.parse_args(argv)
    if args.fastdds_defaults:
        empty = Path(tempfile.mkdtemp()) / 'no_profiles.xml'
        empty.write_text('<profiles><data_writer profile_name="unused"/></profiles>\n')
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(empty)
    from bpo_ros.cli.ros_domain import claim_domain
    claim_domain(50, 101)
    from bpo_interfaces.srv import ComputeBasePlacements
    from bpo_ros.nodes.conversions import points_to_cloud
    from bpo_ros.testing.ros_client import CALLER_QOS, caller_qos, SpinningClient
    from test.reliability.conftest import GOOD_SEED, PlannerClient, start_planner, table_points
    from test.reliability.test_burst import burst, handshake, set_generations

    node = start_planner(Path(tempfile.mkdtemp()))
    client = PlannerClient('service_burst', node)
    participants = [SpinningClient(f'service_burst_{i}') for i in range(args.participants)]
    try:
        qos = CALLER_QOS if args.depth is None else caller_qos(args.depth)
        made = [p.node.create_client(ComputeBasePlacements, 'compute_base_placements',
                                     qos_profile=qos)
                for p in participants for _ in range(args.clients_each)]
        assert all(c.wait_for_service(timeout_sec=30) for c in made)
        handshake(made)
        set_generations(client, 150)
        request = ComputeBasePlacements.Request(cloud=points_to_cloud(table_points(), 'map'),
                                                seed=GOOD_SEED, omit_pareto_front=True)
        for number in range(args.bursts):
            calls = burst(made, request)
            deadline = time.monotonic() + 15.0
            while not all(c['future'].done() for c in calls) and time.monotonic() < deadline:
                time.sleep(0.01)
            codes = [c['future'].result().error_code if c['future'].done() else None
                     for c in calls]
            lost = [i for i, code in enumerate(codes) if code is None]
            again = [made[i].call_async(ComputeBasePlacements.Request(
                min_placements=3, max_placements=2)) for i in lost]
            time.sleep(5.0)
            late = max((c['answered'] - c['sent'] for c, code in zip(calls, codes)
                        if code == 7), default=0.0)
            print(f'burst {number}: codes {codes}; slowest BUSY {late:.2f} s; '
                  f'{len(lost)} never answered, of which a later request was answered: '
                  f'{sum(f.done() for f in again)}', flush=True)
        print(f'node log: {node.log}')
    finally:
        for participant in participants:
            participant.close()
        client.close()
        node.stop()


if __name__ == '__main__':
    main()

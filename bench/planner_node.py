"""
planner_node round trip and memory: the washbasin with a ~50 k-point cloud in each request.

Starts planner_node in its own process (config/planner.yaml + config/washbasin.yaml), sends
``--requests`` service calls carrying the cloud, and prints the median round trip and the
node's resident memory after request 10 and after the last one.

    python bench/planner_node.py                     # 20 requests
    python bench/planner_node.py --query-threads 2 --workers 2   # both cores
"""

import argparse
import json
from pathlib import Path
import signal
import statistics
import subprocess
import sys
import tempfile
import time

from bpo_interfaces.srv import ComputeBasePlacements
from bpo_ros.cli.ros_domain import claim_domain
from bpo_ros.core.scenes import washbasin
from bpo_ros.nodes.conversions import points_to_cloud
from bpo_ros.testing.ros_client import SpinningClient

ROOT = Path(__file__).resolve().parents[1]


def resident_mb(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return float('nan')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--requests', type=int, default=20)
    parser.add_argument('--spacing', type=float, default=0.004, help='cloud spacing [m]')
    parser.add_argument('--query-threads', type=int, default=1,
                        help="the node's query_threads parameter")
    parser.add_argument('--workers', type=int, default=1,
                        help="the node's optimization.workers parameter")
    parser.add_argument('--json', type=Path,
                        default=Path(__file__).parent / 'results' / 'planner_node.json')
    arguments = parser.parse_args(argv)
    claim_domain(50, 101)           # loopback only, a domain of this run's own
    settings = tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix='planner_bench_')
    settings.write(f'planner_node:\n  ros__parameters:\n    query_threads: '
                   f'{arguments.query_threads}\n    optimization:\n      workers: '
                   f'{arguments.workers}\n')
    settings.flush()
    node = subprocess.Popen(
        [sys.executable, '-m', 'bpo_ros.nodes.planner', '--ros-args',
         '--params-file', str(ROOT / 'config' / 'planner.yaml'),
         '--params-file', str(ROOT / 'config' / 'washbasin.yaml'),
         '--params-file', settings.name],
        stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    # The benchmarks' and tests' client: a context of its own, spun in its own thread.
    spinning = SpinningClient('planner_bench')
    client = spinning.node.create_client(ComputeBasePlacements, 'compute_base_placements')
    try:
        if not client.wait_for_service(timeout_sec=60):
            raise SystemExit('planner_node did not come up within 60 s')
        points = washbasin(spacing=arguments.spacing).points
        request = ComputeBasePlacements.Request(cloud=points_to_cloud(points, 'map'))
        print(f'cloud: {len(points)} points, {len(request.cloud.data) / 1e6:.1f} MB',
              flush=True)
        trips, memory = [], {}
        for index in range(1, arguments.requests + 1):
            request.seed = index
            started = time.perf_counter()
            try:
                answer = spinning.wait(client.call_async(request), 120, f'request {index}')
            except TimeoutError as error:
                raise SystemExit(str(error)) from None
            trips.append(time.perf_counter() - started)
            if answer.error_code != 0:
                raise SystemExit(f'request {index} failed: {answer.error_msg}')
            memory[index] = resident_mb(node.pid)
            print(f'request {index:2d}: {trips[-1]:.2f} s, coverage '
                  f'{100 * answer.plan.coverage:.1f} %, node RSS {memory[index]:.0f} MB',
                  flush=True)
        middle = min(10, arguments.requests)
        growth = (memory[arguments.requests] - memory[middle]) / memory[middle]
        report = {'points': int(len(points)), 'requests': arguments.requests,
                  'query_threads': arguments.query_threads, 'workers': arguments.workers,
                  'round_trip_s_median': round(statistics.median(trips), 3),
                  'round_trip_s_all': [round(t, 3) for t in trips],
                  'rss_mb_after_request_10': round(memory[middle], 1),
                  'rss_mb_after_last_request': round(memory[arguments.requests], 1),
                  'rss_growth_10_to_last': round(growth, 4)}
        print(f'round trip median {report["round_trip_s_median"]:.2f} s; node RSS '
              f'{report["rss_mb_after_request_10"]:.0f} MB after request {middle}, '
              f'{report["rss_mb_after_last_request"]:.0f} MB after request '
              f'{arguments.requests} ({100 * growth:+.1f} %)')
        arguments.json.parent.mkdir(parents=True, exist_ok=True)
        arguments.json.write_text(json.dumps(report, indent=1))
    finally:
        spinning.close()
        node.send_signal(signal.SIGINT)
        node.wait(timeout=20)
        settings.close()


if __name__ == '__main__':
    main()

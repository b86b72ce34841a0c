"""
Execution on the simulated robot: path coverage, discs cleaned, times, node CPU and memory.

For each scene (the washbasin, the L-shaped counter) and each seed, runs the demo end to
end (planner_node, execution_node and sim_robot in their own processes, over ROS on
loopback, sim time x ``--real-time-factor``) with localisation noise σ = 2 cm / 2° (the
simulator's defaults) plus a bias of ``--bias`` metres in a direction that turns with the
seed, and prints per run and as medians: path coverage per placement before re-partition
(the paper's figure), discs cleaned after re-partition and local correction (of those the
plan covered; the executor's count and the one seen from outside, by forward kinematics
of the true poses), planned vs simulated cleaning time, the execution node's CPU share and
peak RSS, and the wall time of a whole run (the demo's).

    python bench/execution.py                         # 5 seeds, both scenes
    python bench/execution.py --seeds 2 --scenes washbasin
"""

import argparse
import json
import math
from pathlib import Path
import statistics
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
SCENES = {
    'washbasin': {'fixture': ROOT / 'config' / 'washbasin.yaml',
                  'start': (0.0, -1.5, math.pi / 2)},
    'l_counter': {'fixture': ROOT / 'config' / 'l_counter.yaml',
                  'start': (1.6, 1.6, math.pi * 1.25)},
}


def run(scene: str, seed: int, bias_m: float, real_time_factor: float, output: Path) -> dict:
    """One demo run; returns its summary.json (with the wall time) or the failure."""
    angle = 2 * math.pi * seed / 5
    bias = (bias_m * math.cos(angle), bias_m * math.sin(angle), 0.0)
    settings = SCENES[scene]
    command = [sys.executable, '-m', 'bpo_ros.cli.demo', '--quiet', '--output', str(output),
               '--fixture', str(settings['fixture']), '--seed', str(seed),
               '--real-time-factor', str(real_time_factor),
               '--start', *[str(v) for v in settings['start']],
               '--localization-bias', *[str(v) for v in bias]]
    started = time.monotonic()
    finished = subprocess.run(command, capture_output=True, text=True, timeout=900)
    wall = time.monotonic() - started
    summary_path = output / 'summary.json'
    if not summary_path.is_file():
        return {'scene': scene, 'seed': seed, 'failed': True, 'wall_s': wall,
                'output': finished.stdout[-2000:] + finished.stderr[-2000:]}
    summary = json.loads(summary_path.read_text())
    summary.update(scene=scene, seed=seed, bias=bias, wall_s=wall,
                   exit_code=finished.returncode)
    return summary


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else float('nan')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenes', nargs='+', default=list(SCENES), choices=list(SCENES))
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--bias', type=float, default=0.03, help='localisation bias [m]')
    parser.add_argument('--real-time-factor', type=float, default=10.0)
    parser.add_argument('--json', type=Path,
                        default=ROOT / 'bench' / 'results' / 'execution.json')
    arguments = parser.parse_args(argv)
    runs = []
    for scene in arguments.scenes:
        for seed in range(arguments.seeds):
            output = ROOT / 'bench' / 'results' / 'execution' / f'{scene}-{seed}'
            result = run(scene, seed, arguments.bias, arguments.real_time_factor, output)
            runs.append(result)
            if result.get('failed'):
                print(f'{scene} seed {seed}: FAILED after {result["wall_s"]:.0f} s\n'
                      f'{result["output"]}', flush=True)
                continue
            execution = result['execution']
            placements = result['placements']
            covered = execution['cleaned_discs'] + len(execution['not_cleaned_disc_indices'])
            cpu = result['usage']['processes'].get('execution_node', {})
            times = [(p['planned_cleaning_time_s'], p['simulated_cleaning_time_s'])
                     for p in placements]
            print(f'{scene} seed {seed}: code {execution["error_code"]}  path coverage per '
                  f'placement {[round(100 * p["path_coverage"], 1) for p in placements]} %  '
                  f'discs cleaned {execution["cleaned_discs"]}/{covered} (swept, ground truth '
                  f'{execution["swept_discs_ground_truth"]})  cleaning s planned/sim '
                  f'{times}  reached error cm '
                  f'{[round(100 * p["reached_error_m"], 1) for p in placements]}  '
                  f'execution_node CPU {100 * cpu.get("cpu_share", float("nan")):.0f} % '
                  f'RSS {cpu.get("peak_rss_mb", float("nan")):.0f} MB  '
                  f'wall {result["wall_s"]:.0f} s',
                  flush=True)
    print('\nmedians per scene')
    table = {}
    for scene in arguments.scenes:
        done = [r for r in runs if r['scene'] == scene and not r.get('failed')]
        if not done:
            continue
        per_placement = [p['path_coverage'] for r in done for p in r['placements']]
        cleaned = [r['execution']['cleaned_discs'] /
                   max(1, r['execution']['cleaned_discs'] +
                       len(r['execution']['not_cleaned_disc_indices'])) for r in done]
        ratio = [p['simulated_cleaning_time_s'] / p['planned_cleaning_time_s']
                 for r in done for p in r['placements'] if p['planned_cleaning_time_s'] > 0]
        cpu = [r['usage']['processes'].get('execution_node', {}).get('cpu_share')
               for r in done]
        rss = [r['usage']['processes'].get('execution_node', {}).get('peak_rss_mb')
               for r in done]
        table[scene] = {
            'runs': len(done), 'succeeded': sum(r['execution']['succeeded'] for r in done),
            'path_coverage_per_placement_median': _median(per_placement),
            'path_coverage_per_placement_min': min(per_placement),
            'discs_cleaned_share_median': _median(cleaned),
            'discs_cleaned_share_min': min(cleaned),
            'simulated_over_planned_cleaning_time_median': _median(ratio),
            'simulated_over_planned_cleaning_time_range': [min(ratio), max(ratio)]
            if ratio else None,
            'execution_node_cpu_share_median': _median(cpu),
            'execution_node_peak_rss_mb_median': _median(rss),
            'wall_s_median': _median([r['wall_s'] for r in done]),
        }
        row = table[scene]
        print(f'{scene}: {row["succeeded"]}/{row["runs"]} succeeded; path coverage per '
              f'placement median {100 * row["path_coverage_per_placement_median"]:.1f} % '
              f'(min {100 * row["path_coverage_per_placement_min"]:.1f} %); discs cleaned '
              f'median {100 * row["discs_cleaned_share_median"]:.1f} % (min '
              f'{100 * row["discs_cleaned_share_min"]:.1f} %); simulated/planned cleaning '
              f'time median {row["simulated_over_planned_cleaning_time_median"]:.3f}; '
              f'execution_node CPU {100 * row["execution_node_cpu_share_median"]:.0f} %, RSS '
              f'{row["execution_node_peak_rss_mb_median"]:.0f} MB; wall per run '
              f'{row["wall_s_median"]:.0f} s')
    arguments.json.parent.mkdir(parents=True, exist_ok=True)
    arguments.json.write_text(json.dumps({'runs': runs, 'medians': table}, indent=2,
                                         default=str))
    print(f'wrote {arguments.json}')


if __name__ == '__main__':
    main()

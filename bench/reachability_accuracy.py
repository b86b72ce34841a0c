"""
Accuracy of the reachability map against inverse kinematics (the RM4D / capability-map way).

Disc poses (tool point + approach direction) are sampled around the reference robot and
labelled by pinocchio IK from several seeds, one per branch of the arm's analytic IK plus
fixed random ones, none from the map (success: tool within 5 mm,
approach inside the cone, joint limits kept, no self-collision). A pose the map claims
but the labels deny is tried once more from the map's own configuration: IK success
proves it reachable (precision), failure stands; "prec*" is the precision against the
independent labels alone. Maps of several resolutions and joint samplings are built and
queried on the same poses; the table gives build time, file size, load time, query time,
precision, recall and accuracy.

    python bench/reachability_accuracy.py                  # the full sweep
    python bench/reachability_accuracy.py --poses 500 --resolutions 0.03 --samples 32
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import sys
import tempfile
import time

from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.inverse_kinematics import DiscIk, IkOptions
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import MapOptions
from bpo_ros.core.robot import load_robot
import numpy as np

LIFT_M = 0.2


def sample_poses(robot, count, rng):
    """Disc centres in a box around the arm mount (base frame), uniform approach directions."""
    mount = robot.base_T_mount(LIFT_M)[:3, 3]
    centres = mount + rng.uniform([-1.0, -1.0, -0.7], [1.0, 1.0, 1.0], (count, 3))
    approach = rng.normal(size=(count, 3))
    approach /= np.linalg.norm(approach, axis=1, keepdims=True)
    return centres, approach


def branch_seeds(robot, centre):
    """
    One seed per solution branch of a UR-type arm, aimed at the target's azimuth.

    Shoulder left/right x elbow up/down x wrist flipped or not: the eight branches of
    the arm's analytic IK, so that the labels do not depend on lucky random seeds.
    """
    point = np.linalg.inv(robot.base_T_mount(LIFT_M)) @ np.r_[centre, 1.0]
    azimuth = np.arctan2(point[1], point[0])
    seeds = []
    for shoulder in (0.0, np.pi):
        for elbow in (1.0, -1.0):
            for wrist in (1.0, -1.0):
                seeds.append([azimuth + shoulder, -np.pi / 2 + elbow * 0.6,
                              -elbow * 1.2, -np.pi / 2, wrist * np.pi / 2, 0.0])
    return np.array(seeds)


def ik_labels(robot, centres, approach, cone_deg, seeds):
    solver = DiscIk(robot, LIFT_M, IkOptions(approach_cone_deg=cone_deg))
    labels, times = np.zeros(len(centres), dtype=bool), []
    for j in range(len(centres)):
        started = time.perf_counter()
        labels[j] = solver.solve(centres[j], approach[j],
                                 np.vstack([branch_seeds(robot, centres[j]), seeds])).success
        times.append(time.perf_counter() - started)
    return labels, times


def evaluate(robot, options, centres, approach, labels, repeats):
    started = time.perf_counter()
    built = ReachabilityMap.build(robot, options, jobs=1)
    build_s = time.perf_counter() - started
    with tempfile.TemporaryDirectory() as folder:
        path = built.save(Path(folder) / 'map.npz')
        size_mb = path.stat().st_size / 1e6
        load_times = []
        for _ in range(repeats):
            started = time.perf_counter()
            loaded = ReachabilityMap.load(path, robot)
            load_times.append(time.perf_counter() - started)
    query_times = []
    for _ in range(repeats):
        started = time.perf_counter()
        result = ArmReach(robot, loaded).query(np.zeros((1, 3)), centres, -approach, LIFT_M)
        query_times.append(time.perf_counter() - started)
    claimed = result.reachable[0]
    # A claimed pose the labels call unreachable gets one more IK try, seeded from the
    # map's configuration: a success proves the pose reachable (the labeller's seeds
    # missed it), a failure stands.
    solver = DiscIk(robot, LIFT_M, IkOptions(approach_cone_deg=options.approach_cone_deg))
    proven = labels.copy()
    for j in np.flatnonzero(claimed & ~labels):
        proven[j] = solver.solve(centres[j], approach[j],
                                 result.joint_configuration(0, int(j))[None]).success
    tp_independent = int(np.sum(claimed & labels))
    labels = proven
    tp = int(np.sum(claimed & labels))
    fp = int(np.sum(claimed & ~labels))
    fn = int(np.sum(~claimed & labels))
    tn = int(np.sum(~claimed & ~labels))
    return {
        'resolution_m': options.resolution_m, 'samples_per_joint': options.samples_per_joint,
        'build_s': round(build_s, 2), 'file_mb': round(size_mb, 1),
        'load_s': round(statistics.median(load_times), 4),
        'query_s': round(statistics.median(query_times), 4),
        'query_us_per_pair': round(1e6 * statistics.median(query_times) / len(centres), 3),
        'precision': round(tp / max(tp + fp, 1), 4), 'recall': round(tp / max(tp + fn, 1), 4),
        'precision_independent_labels': round(tp_independent / max(int(claimed.sum()), 1), 4),
        'accuracy': round((tp + tn) / len(labels), 4),
        'confusion': {'tp': tp, 'fp': fp, 'fn': fn, 'tn': tn},
        'stored_configurations': built.metadata['stored_configurations'],
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--poses', type=int, default=2000)
    parser.add_argument('--seeds', type=int, default=12, help='IK seeds per pose')
    parser.add_argument('--resolutions', type=float, nargs='+', default=[0.05, 0.03, 0.02])
    parser.add_argument('--samples', type=int, nargs='+', default=[24, 32, 40])
    parser.add_argument('--cone', type=float, default=20.0)
    parser.add_argument('--per-bin', type=int, nargs='+', default=[4],
                        help='configurations kept per (cell, approach bin)')
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--json', type=Path,
                        default=Path(__file__).parent / 'results' / 'reachability_accuracy.json')
    arguments = parser.parse_args(argv)

    robot = load_robot()
    rng = np.random.default_rng(2026)
    centres, approach = sample_poses(robot, arguments.poses, rng)
    seeds = rng.uniform(robot.arm_joint_limits[:, 0] / 2, robot.arm_joint_limits[:, 1] / 2,
                        (arguments.seeds, len(robot.arm_joints)))
    print(f'labelling {arguments.poses} disc poses with IK ({arguments.seeds} seeds each)...',
          file=sys.stderr)
    labels, ik_times = ik_labels(robot, centres, approach, arguments.cone, seeds)
    print(f'IK: {labels.sum()} reachable of {len(labels)}; median '
          f'{1e3 * statistics.median(ik_times):.1f} ms per pose '
          f'(reachable {1e3 * statistics.median(np.array(ik_times)[labels]):.1f} ms, '
          f'unreachable {1e3 * statistics.median(np.array(ik_times)[~labels]):.1f} ms)')
    rows = []
    header = (f'{"res m":>6} {"smp/K":>6} {"build s":>8} {"MB":>6} {"load s":>7} '
              f'{"query s":>8} {"us/pair":>8} {"prec":>6} {"recall":>6} {"acc":>6} '
              f'{"prec*":>6}')
    print(header)
    for resolution in arguments.resolutions:
        for samples, per_bin in ((s, k) for s in arguments.samples for k in arguments.per_bin):
            row = evaluate(robot, MapOptions(resolution_m=resolution, samples_per_joint=samples,
                                             approach_cone_deg=arguments.cone,
                                             configurations_per_bin=per_bin),
                           centres, approach, labels, arguments.repeats)
            row['configurations_per_bin'] = per_bin
            rows.append(row)
            print(f'{resolution:6.3f} {samples:4d}/{per_bin} {row["build_s"]:8.2f} '
                  f'{row["file_mb"]:6.1f} '
                  f'{row["load_s"]:7.4f} {row["query_s"]:8.4f} {row["query_us_per_pair"]:8.3f} '
                  f'{row["precision"]:6.3f} {row["recall"]:6.3f} {row["accuracy"]:6.3f} '
                  f'{row["precision_independent_labels"]:6.3f}', flush=True)
    print('prec*: precision against the independent labels alone (no retry from the '
          "map's configuration)")
    arguments.json.parent.mkdir(parents=True, exist_ok=True)
    arguments.json.write_text(json.dumps({
        'poses': arguments.poses, 'ik_seeds': arguments.seeds, 'cone_deg': arguments.cone,
        'lift_m': LIFT_M, 'ik_reachable': int(labels.sum()),
        'ik_ms_per_pose_median': round(1e3 * statistics.median(ik_times), 2),
        'cpu_count': os.cpu_count(), 'maps': rows}, indent=2))
    print(f'wrote {arguments.json}')


if __name__ == '__main__':
    main()

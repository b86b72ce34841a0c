"""The demo's report: the per-placement table, summary.json and execution.png."""

import json
import math
from pathlib import Path

import numpy as np


def swept_discs(tool: np.ndarray, centres: np.ndarray, normals: np.ndarray,
                radius: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the discs a tool path swept, and which tool points were in contact.

    Seen from outside the execution node: a tool point counts when it is within 1 cm of a
    disc's plane and within its radius. Chunks of 2000 points bound the (points x discs)
    arrays.
    """
    swept = np.zeros(len(centres), bool)
    contact = np.zeros(len(tool), bool)
    for start in range(0, len(tool), 2000):
        points = tool[start:start + 2000]
        offset = points[:, None, :] - centres[None]
        height = np.einsum('pdk,dk->pd', offset, normals)
        lateral = np.linalg.norm(offset - height[..., None] * normals[None], axis=-1)
        touching = (np.abs(height) < 0.01) & (lateral <= radius)
        swept |= touching.any(axis=0)
        contact[start:start + 2000] = touching.any(axis=1)
    return swept, contact


def _pose_error(a, b) -> tuple[float, float]:
    """Distance [m] and yaw difference [deg] of two (x, y, yaw) poses."""
    yaw = (a[2] - b[2] + math.pi) % (2 * math.pi) - math.pi
    return float(math.hypot(a[0] - b[0], a[1] - b[1])), math.degrees(abs(yaw))


def report(plan, result, observer, robot, output: Path, wall_s: float,
           usage: dict) -> dict:
    """
    Print the table, write summary.json and execution.png; return the summary.

    :param observer: the demo's outside view (``tool_path(robot)``, ``latest_pose()``).
    """
    from bpo_ros.nodes.conversions import pose_yaw
    centres = np.array([[d.centre.x, d.centre.y, d.centre.z] for d in plan.discs])
    normals = np.array([[d.normal.x, d.normal.y, d.normal.z] for d in plan.discs])
    radius = plan.discs[0].radius
    tool, _ = observer.tool_path(robot)
    swept, contact = swept_discs(tool, centres, normals, radius)
    covered = sorted(set(range(len(centres))) - set(plan.uncovered_disc_indices))
    truth_final = observer.latest_pose()

    rows = []
    print('\n #   planned x, y m, yaw deg   reached err cm/deg   discs cleaned/planned   '
          'path cov   clean s planned/sim')
    for k, placement in enumerate(result.placements):
        planned = np.array(pose_yaw(placement.planned_pose))
        reached = np.array(pose_yaw(placement.reached_pose))
        distance, yaw = _pose_error(reached, planned)
        rows.append({
            'planned_pose': [round(float(v), 4) for v in planned],
            'reached_pose': [round(float(v), 4) for v in reached],
            'reached_error_m': round(distance, 4), 'reached_error_deg': round(yaw, 2),
            'planned_discs': len(placement.planned_disc_indices),
            'cleaned_discs': len(placement.cleaned_disc_indices),
            'planned_path_length_m': round(placement.planned_path_length, 3),
            'executed_path_length_m': round(placement.executed_path_length, 3),
            'path_coverage': round(placement.path_coverage, 4),
            'planned_cleaning_time_s': round(placement.planned_cleaning_time, 2),
            'simulated_cleaning_time_s': round(placement.cleaning_time, 2),
            'correction_moves': int(placement.correction_moves)})
        print(f'{k:2d}   {planned[0]:6.3f} {planned[1]:6.3f} {math.degrees(planned[2]):6.1f}'
              f'      {100 * distance:5.1f} / {yaw:4.1f}        '
              f'{len(placement.cleaned_disc_indices):4d} / '
              f'{len(placement.planned_disc_indices):4d}'
              f'            {100 * placement.path_coverage:5.1f} %   '
              f'{placement.planned_cleaning_time:6.1f} / {placement.cleaning_time:6.1f}')
    cleaned = len(result.cleaned_disc_indices)
    print(f'\npath coverage {100 * result.path_coverage:.1f} %   discs cleaned {cleaned} of '
          f'{len(covered)} the plan covered (swept, seen from outside: '
          f'{int(swept[covered].sum()) if covered else 0})   execution {result.duration:.1f} s '
          f'sim time, demo {wall_s:.0f} s wall')
    summary = {
        'plan': {'placements': len(plan.placements), 'discs': len(plan.discs),
                 'coverage': plan.coverage, 'verified_coverage': plan.verified_coverage,
                 'robust_coverage': plan.robust_coverage,
                 'time_s': plan.time, 'seed': plan.seed},
        'execution': {'succeeded': result.error_code == 0, 'error_code': int(result.error_code),
                      'error_msg': result.error_msg, 'duration_s': result.duration,
                      'cleaned_discs': cleaned,
                      'not_cleaned_disc_indices': list(result.not_cleaned_disc_indices),
                      'swept_discs_ground_truth': int(swept[covered].sum()) if covered else 0,
                      'final_true_pose': None if truth_final is None
                      else [round(float(v), 4) for v in truth_final]},
        'path_coverage': {'overall': result.path_coverage,
                          'per_placement': list(result.path_coverage_per_placement)},
        'placements': rows, 'wall_time_s': round(wall_s, 1), 'usage': usage,
    }
    (output / 'summary.json').write_text(json.dumps(summary, indent=2))
    _plot(output / 'execution.png', plan, result, centres, tool, contact, swept, covered,
          robot)
    print(f'wrote {output / "summary.json"} and {output / "execution.png"}')
    return summary


def _plot(path: Path, plan, result, centres, tool, contact, swept, covered, robot):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from bpo_ros.core.placements import transform_polygon
    from bpo_ros.nodes.conversions import pose_yaw

    figure, axes = plt.subplots(figsize=(9, 6))
    axes.scatter(centres[:, 0], centres[:, 1], s=30, c='#dddddd', label='discs')
    done = np.array(result.cleaned_disc_indices, dtype=int)
    if len(done):
        axes.scatter(centres[done, 0], centres[done, 1], s=30, c='#9ecae1',
                     label='cleaned (execution node)')
    missed = np.array([i for i in covered if i not in set(done.tolist())], dtype=int)
    if len(missed):
        axes.scatter(centres[missed, 0], centres[missed, 1], s=60, marker='x', c='red',
                     label='not cleaned')
    uncovered = np.array(plan.uncovered_disc_indices, dtype=int)
    if len(uncovered):
        axes.scatter(centres[uncovered, 0], centres[uncovered, 1], s=60, marker='x',
                     c='black', label='not covered by the plan')
    if len(tool):
        in_contact = np.where(contact, tool[:, 1], np.nan)
        axes.plot(tool[:, 0], in_contact, lw=0.8, c='#08519c', label='tool path in contact')
    for k, placement in enumerate(result.placements):
        for pose, style, label in ((placement.planned_pose, '--', 'planned'),
                                   (placement.reached_pose, '-', 'reached')):
            outline = transform_polygon(robot.footprint, np.array([pose_yaw(pose)]))[0]
            outline = np.vstack([outline, outline[:1]])
            axes.plot(outline[:, 0], outline[:, 1], style, c=f'C{k + 1}',
                      label=f'placement {k} {label}')
    axes.set_aspect('equal')
    axes.set_xlabel('x [m]')
    axes.set_ylabel('y [m]')
    axes.set_title(f'execution: path coverage {100 * result.path_coverage:.1f} %, '
                   f'{len(done)} of {len(covered)} discs cleaned')
    axes.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)

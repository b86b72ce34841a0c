"""
Searching lift levels (issue 9): the exact optimum of one level's matrix, each's, and all.

The screening asks the reachability map at one lift height for every candidate placement:
the level, of six over the lift's travel, whose sample of candidates covers most
(``placement_query.search_lift``; before, the level reaching most (candidate, disc) pairs
of the sample, which chose 0.4 m where 0.5 m raised every scene's optimum by 2-6 pp).
Would searching (placement, lift level) candidates pay? For
each scene, with the shipped options (the robust objective, the environment check), the
search problem (``search_problem``, the very matrix NSGA-II searches) is built at the
lift the product chooses ("today"), and at each of the six levels on its own (``lift_m``);
the stacked matrix holds the rows of all six (a candidate is a pose and a lift; rows are
independent, so stacking the levels' matrices is exact). For m = 2, 3, 4 the exact
area-weighted maximum coverage (``exact_max_coverage`` of bench/plan_quality.py, HiGHS;
no spacing constraint) of today's matrix, the best single level's and the stacked one's:
the gain of the stacked optimum over today's in percentage points, the MILP times, and per
level the favoured rows (and those left after dropping rows inside others), reached pairs
and discs and the screening's CPU time.

The rows inside others are dropped here once per matrix (exact for coverage; plan_quality's
own pass is quadratic in the rows and took minutes on the stack). HiGHS is handed the best
set known: greedy improved by single swaps and, for m = 2, the optimum found by trying
every pair (exact). A MILP stopped at ``--milp-time-limit`` (HiGHS's presolve alone can
overrun it on the stack; the time limit is not checked within it) is marked ``*`` with
the best bound beside, ``e`` when it stopped but the pairs proved the optimum (m = 2).

    python bench/lift_levels.py                           # all scenes, m = 2, 3, 4
    python bench/lift_levels.py --scenes washbasin --placements 2 --milp-time-limit 20
"""

import argparse
import json
from pathlib import Path
import sys
import time

from bpo_ros.core.arm_reach import ArmReach
from bpo_ros.core.environment import Occupancy
from bpo_ros.core.errors import NoFavouredPlacementError
from bpo_ros.core.optimization import greedy_covered_area
from bpo_ros.core.placements import FloorFootprint, search_problem
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import default_map_path
from bpo_ros.core.robot import load_robot
from bpo_ros.core.scenes import scene_options, SCENES
from bpo_ros.core.surface import fit_slds, fixture_points as obstacle_points
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from plan_quality import exact_max_coverage, undominated  # noqa: E402, I100

#: Lift levels of the screening (``search_lift``'s: six over the lift's travel).
LEVELS = 6


def best_pair_area(reachable: np.ndarray, areas: np.ndarray) -> float:
    """Return the largest area at most two rows cover, by trying every pair (exact)."""
    weighted = reachable * areas
    single = weighted.sum(axis=1)
    other = reachable.astype(float).T
    best = float(single.max()) if len(single) else 0.0
    for start in range(0, len(reachable), 1024):
        union = single[start:start + 1024, None] + single[None] - \
            weighted[start:start + 1024] @ other
        best = max(best, float(union.max()))
    return best


def screen(arm_reach, discs, fixture_points, options, fixture, occupancy, lift_m):
    """
    Build the search problem at ``lift_m`` (None: the product's choice); time its CPU.

    :returns: the reachable matrix (rows x discs; no rows when no placement is favoured),
        the lift searched [m] and the screening's CPU and wall time [s].
    """
    cpu, wall = time.process_time(), time.perf_counter()
    try:
        problem, favoured, _ = search_problem(
            arm_reach, discs, fixture_points, options.placements, (), lift_m, occupancy,
            fixture, options.robust if options.objective == 'robust' else None)
        reachable, lift = problem.reachable, favoured.stats['search_lift_m']
    except NoFavouredPlacementError:
        reachable, lift = np.zeros((0, len(discs)), dtype=bool), lift_m
    return reachable, lift, time.process_time() - cpu, time.perf_counter() - wall


def optimum(reachable, areas, m, time_limit_s, known_area=0.0) -> dict:
    """
    Return the exact maximum coverage of m rows of ``reachable`` (HiGHS), as a dict.

    The best known set handed to HiGHS: ``known_area``'s, a local search's, and for m = 2
    the optimum by enumerating the pairs, which is exact whatever HiGHS does in its time
    (``pairs``: that optimum as a fraction; its bound then is that optimum too).
    """
    if not reachable.any():
        return {'coverage': 0.0, 'bound': 0.0, 'highs_bound': 0.0, 'solve_s': 0.0,
                'hit_limit': False, 'unproved': False, 'local_search': 0.0, 'pairs': None}
    total = float(areas.sum())
    local = greedy_covered_area(reachable, areas, m)
    pairs = best_pair_area(reachable, areas) if m == 2 else None
    known_area = max(known_area, local, pairs or 0.0)
    best, bound, seconds = exact_max_coverage(reachable, areas, m, time_limit_s, known_area)
    highs_bound = float(bound)
    if pairs is not None:
        bound = min(bound, pairs / total)
    return {'coverage': float(best), 'bound': float(bound), 'highs_bound': highs_bound,
            'solve_s': seconds, 'hit_limit': bool(highs_bound > best + 1e-6),
            'unproved': bool(bound > best + 1e-6), 'local_search': local / total,
            'pairs': None if pairs is None else pairs / total}


def run_scene(name, robot, reachability_map, placements_counts, time_limit_s) -> dict:
    """Screen one scene at today's lift and at every level; the MILPs per m."""
    scene = SCENES[name]()
    options = scene_options(scene)
    arm_reach = ArmReach(robot, reachability_map)
    discs = fit_slds(scene.points, options.surface)
    fixture_points = obstacle_points(scene.points, options.surface)
    fixture = FloorFootprint(fixture_points, options.placements.footprint_resolution_m,
                             options.placements.clearance_m)
    occupancy = Occupancy(fixture_points, options.occupancy_resolution_m) \
        if options.environment_collision else None
    areas = discs.areas
    low, high = robot.lift_limits_m
    levels = np.linspace(low, high, LEVELS)
    today, today_lift, today_cpu, today_wall = screen(
        arm_reach, discs, fixture_points, options, fixture, occupancy, None)
    per_level = []
    for level in levels:
        reachable, _, cpu, wall = screen(arm_reach, discs, fixture_points, options, fixture,
                                         occupancy, float(level))
        per_level.append({'lift_m': float(level), 'reachable': reachable, 'cpu_s': cpu,
                          'wall_s': wall, 'kept': undominated(reachable)})
    today_level = int(np.argmin(np.abs(levels - today_lift)))
    same = np.array_equal(today, per_level[today_level]['reachable'])
    stacked = np.vstack([level['reachable'] for level in per_level])
    reducing = time.perf_counter()
    stacked_kept = undominated(np.vstack([level['kept'] for level in per_level]))
    reduce_s = time.perf_counter() - reducing
    result = {
        'scene': name, 'discs': len(discs), 'objective': options.objective,
        'environment_check': occupancy is not None,
        'lift_limits_m': [float(low), float(high)],
        'today': {'lift_m': float(today_lift), 'level': today_level,
                  'rows': int(len(today)), 'pairs': int(today.sum()),
                  'cpu_s': today_cpu, 'wall_s': today_wall,
                  'same_as_its_level': bool(same)},
        'levels': [{'lift_m': level['lift_m'], 'rows': int(len(level['reachable'])),
                    'pairs': int(level['reachable'].sum()),
                    'reached_discs': int(level['reachable'].any(axis=0).sum()),
                    'undominated_rows': int(len(level['kept'])),
                    'cpu_s': level['cpu_s'], 'wall_s': level['wall_s']}
                   for level in per_level],
        'stacked': {'rows': int(len(stacked)), 'pairs': int(stacked.sum()),
                    'reached_discs': int(stacked.any(axis=0).sum()),
                    'undominated_rows': int(len(stacked_kept)), 'reduce_s': reduce_s},
        'by_m': {},
    }
    today_kept = undominated(today)
    result['today']['reached_discs'] = int(today.any(axis=0).sum())
    result['today']['undominated_rows'] = int(len(today_kept))
    for m in placements_counts:
        levels_m = []
        for index, level in enumerate(per_level):
            if same and index == today_level:
                levels_m.append(None)         # today's matrix: solved below, once
                continue
            levels_m.append(optimum(level['kept'], areas, m, time_limit_s))
        today_m = optimum(today_kept, areas, m, time_limit_s)
        if same:
            levels_m[today_level] = today_m
        best_level = int(np.argmax([level['coverage'] for level in levels_m]))
        # Any one level's set is a set of the stacked matrix: the best one is feasible.
        stacked_m = optimum(stacked_kept, areas, m, time_limit_s,
                            known_area=levels_m[best_level]['coverage'] * float(areas.sum()))
        result['by_m'][m] = {
            'today': today_m, 'levels': levels_m, 'best_level': best_level,
            'best_level_lift_m': per_level[best_level]['lift_m'], 'stacked': stacked_m,
            'gain_pp': 100 * (stacked_m['coverage'] - today_m['coverage']),
            'gain_pp_at_most': 100 * (stacked_m['bound'] - today_m['coverage']),
            'gain_pp_at_least': 100 * (stacked_m['coverage'] - today_m['bound']),
        }
        print(f'  {name} m={m}: today {100 * today_m["coverage"]:.2f} %, best level '
              f'{100 * levels_m[best_level]["coverage"]:.2f} %, stacked '
              f'{100 * stacked_m["coverage"]:.2f} % (bound {100 * stacked_m["bound"]:.2f} %)',
              flush=True)
    return result


def _percent(solved: dict) -> str:
    """Coverage [%]: ``*`` and the bound when not proved optimal, ``e`` when by the pairs."""
    text = f'{100 * solved["coverage"]:6.2f}'
    if solved['unproved']:
        return text + f'* (<= {100 * solved["bound"]:6.2f})'
    return text + ('e' if solved['hit_limit'] else ' ') + ' ' * 12


def _short(solved: dict) -> str:
    """Coverage [%]: ``*`` when not proved optimal, ``e`` when proved by the pairs."""
    mark = '*' if solved['unproved'] else 'e' if solved['hit_limit'] else ' '
    return f'{100 * solved["coverage"]:6.2f}' + mark


def print_table(result: dict) -> None:
    """Print one scene's screening per level and its optima per m."""
    today, stacked = result['today'], result['stacked']
    print(f'\n{result["scene"]}: {result["discs"]} discs, objective {result["objective"]}, '
          f'environment check {"on" if result["environment_check"] else "off"}; chosen '
          f'lift {today["lift_m"]:.3f} m (level {today["level"]} of 0..{LEVELS - 1}; its '
          f'matrix {"equals" if today["same_as_its_level"] else "DIFFERS FROM"} that '
          "level's)")
    ms = list(result['by_m'])
    print(f'  {"level":>5} {"lift m":>7} {"rows":>6} {"kept":>5} {"pairs":>8} {"discs":>5} '
          f'{"screen CPU s":>12} {"wall s":>6}   ' + '  '.join(f'opt m={m} %' for m in ms))

    def line(label, lift, row, cpu_s, wall_s, tail):
        print(f'  {label:>5} {lift:>7} {row["rows"]:6d} {row["undominated_rows"]:5d} '
              f'{row["pairs"]:8d} {row["reached_discs"]:5d} {cpu_s:12.2f} {wall_s:6.2f}   '
              + tail)
    for index, level in enumerate(result['levels']):
        line(f'{index}{"<" if index == today["level"] else " "}', f'{level["lift_m"]:.3f}',
             level, level['cpu_s'], level['wall_s'],
             '  '.join(f'{_short(result["by_m"][m]["levels"][index]):>10}' for m in ms))
    line('today', f'{today["lift_m"]:.3f}', today, today['cpu_s'], today['wall_s'],
         '(search_problem with lift_m=None: search_lift, then that level)')
    line('stack', 'all', stacked, sum(level['cpu_s'] for level in result['levels']),
         sum(level['wall_s'] for level in result['levels']),
         f"(the six levels' rows; kept rows found in {stacked['reduce_s']:.1f} s)")
    print(f'  {"m":>2} {"today %":>22} {"best level % (lift m)":>30} {"stacked %":>22}   '
          f'MILP s today / best / stacked   gain pp (stacked - today)')
    for m, row in result['by_m'].items():
        best = row['levels'][row['best_level']]
        gain = f'{row["gain_pp"]:+6.2f}'
        if row['stacked']['unproved'] or row['today']['unproved']:
            gain += (f' (proved: {max(row["gain_pp_at_least"], 0.0):+.2f} to '
                     f'{row["gain_pp_at_most"]:+.2f})')
        print(f'  {m:>2} {_percent(row["today"])} {_percent(best)} '
              f'({row["best_level_lift_m"]:.3f}) {_percent(row["stacked"])}   '
              f'{row["today"]["solve_s"]:6.2f} / {best["solve_s"]:6.2f} / '
              f'{row["stacked"]["solve_s"]:6.2f}   {gain}')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenes', nargs='+', default=list(SCENES), choices=sorted(SCENES))
    parser.add_argument('--placements', type=int, nargs='+', default=[2, 3, 4])
    parser.add_argument('--milp-time-limit', type=float, default=60.0,
                        help="HiGHS's time limit per MILP [s]; its bound is printed when hit")
    parser.add_argument('--json', type=Path, default=None,
                        help='also write the results to this file')
    arguments = parser.parse_args(argv)
    started = time.perf_counter()
    robot = load_robot()
    reachability_map = ReachabilityMap.load(default_map_path(robot), robot)
    results = [run_scene(name, robot, reachability_map, arguments.placements,
                         arguments.milp_time_limit) for name in arguments.scenes]
    for result in results:
        print_table(result)
    print(f'\nMILP time limit {arguments.milp_time_limit:g} s (* = hit, not proved: best '
          'known, the bound beside; e = hit, proved by trying every pair); gain = stacked - '
          f'today; wall {time.perf_counter() - started:.1f} s')
    if arguments.json is not None:
        arguments.json.parent.mkdir(parents=True, exist_ok=True)
        arguments.json.write_text(json.dumps(results, indent=1, default=float))
        print(f'wrote {arguments.json}', file=sys.stderr)


if __name__ == '__main__':
    main()

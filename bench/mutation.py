"""
Mutation testing of the deciding parts: how many planted bugs the unit tests catch.

    nice -n 19 python bench/mutation.py                    # every target
    nice -n 19 python bench/mutation.py optimization_selection --jobs 1   # 5-7 min
    nice -n 19 python bench/mutation.py optimization --jobs 1 --commit HEAD  # 18 min, load 15
    nice -n 19 python bench/mutation.py objectives verification --jobs 1
    python bench/mutation.py --list                        # the targets and their tests

Runs mutmut (``mutmut run``) on a copy of the work tree in a temporary directory (the tree
itself is never written), one target at a time: a target is a core module, the functions
of it to mutate (mutmut mutant-name globs), and the unit tests run against its mutants
(mutmut runs only the tests that call the mutated function). It prints, per target, the
mutants killed, survived and timed out and the score (killed + timed out over all),
then every surviving mutant's diff, to be judged: a test missing, or an equivalent
mutant (list those in ``EQUIVALENT`` below with why). Not part of the test suite: it
is slow (each mutant is a test run).

mutmut runs each mutant in a worker forked from its own process. Before 0729621 the map
query's thread pool survived that fork without its threads, so every mutant whose tests
split a query over threads hung until mutmut's limit stopped it, and counted as timed
out: where a target's tests split queries, its timeouts measured before then say nothing
(arm_reach's, placement_query's). A target is a core module
by its bare name, or another module of bpo_ros dotted (``nodes.conversions``).
"""

import argparse
from collections import Counter
import concurrent.futures
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]

#: Fast unit tests of the deciding parts (no whole plans).
UNIT_TESTS = ['test/core/test_inverse_kinematics.py', 'test/core/test_verification.py',
              'test/core/test_objectives.py']

#: NSGA-II, greedy cover and the selection's oracles (brute-force Pareto fronts, hand-computed
#: crowding distances) against the optimization modules' mutants. Not test_parallel_runs:
#: with its worker processes, the mutants no other test kills (< for <= on a random draw
#: among them) ran past mutmut's wall limit on a loaded machine (34 s, the tests' time
#: estimated at 3.6 s) and were counted as caught. test_optimization_mutants checks the
#: runs' parallel path in this process instead (a thread pool for the worker processes,
#: the same results per seed) and ``_pool`` on real pools that run no NSGA-II.
OPTIMIZATION_TESTS = ['test/core/test_optimization.py', 'test/core/test_optimization_oracles.py',
                      'test/core/test_objectives.py', 'test/core/test_optimization_mutants.py']

#: name: (module, mutant-name globs, tests).
TARGETS = {
    'inverse_kinematics': ('inverse_kinematics', ['*'], UNIT_TESTS),
    'verification': ('verification', ['*'], UNIT_TESTS),
    'objectives': ('objectives', ['*'], UNIT_TESTS),
    # Selection and filtering: the greedy seeds, repair, mating and environmental selection.
    'optimization': ('optimization', ['*'], OPTIMIZATION_TESTS),
    # Split out of optimization (e84b35d): the chromosome's repair, mutation and mating,
    # and our own dominance-matrix NSGA-II sort and selection.
    'optimization_encoding': ('optimization_encoding', ['*'], OPTIMIZATION_TESTS),
    'optimization_selection': ('optimization_selection', ['*'], OPTIMIZATION_TESTS),
    # The pipeline's stage logic: the front's filter, the choice, a set's plan, the
    # result's summary, the front's plans, the final plan and the stage clock (b059267's
    # seams of plan),
    # against the fast stage tests (plan() itself is run by the
    # whole-plan tests: minutes a mutant, so they are deselected here).
    'pipeline': ('pipeline', ['*x__non_dominated__*', '*x_select__*', '*x__plan_of_set__*',
                              '*xǁPlanningResultǁsummary__*', '*x__front__*',
                              '*x__final_plan__*', '*xǁ_Stagesǁ*'],
                 ['test/core/test_pipeline_stages.py', 'test/core/test_pipeline_mutants.py',
                  '-k', 'not whole_plan']),
    # Fine-tuning (the paper's local base search) against the brute-force local search and
    # the local-optimum check of test_refinement.
    'refinement': ('refinement', ['*'], ['test/core/test_refinement.py']),
    # The execution's local base search: its poses and its choice, against the by-hand
    # grid of test_local_base_search (the re-partition is the execution tests').
    'local_base_search': ('local_base_search',
                          ['*x_correction_poses__*', '*x_best_correction__*'],
                          ['test/core/test_local_base_search.py']),
    # The coverage path of a placement's patch: passes, strips, their order and the path on
    # the surface, against test_coverage_path's hand-checked patches.
    'coverage_path': ('coverage_path', ['*'], ['test/core/test_coverage_path.py', '-k',
                                               'not planner_times']),
    # The favoured-placement filter against the by-hand grid, footprint distances and map
    # answers of test_placements.
    'placements': ('placements', ['*x_favoured_placements__*', '*x_collision_free__*',
                                  '*x_candidate_*', '*xǁFloorFootprintǁ*',
                                  '*x_default_region__*'],
                   ['test/core/test_placements.py']),
    # Footprints and keep-out polygons on the floor against test_floor_polygons' oracles
    # (exact rational geometry, no code shared) and the keep-out refusals.
    'floor_polygons': ('floor_polygons', ['*'], ['test/core/test_floor_polygons.py',
                                                 'test/core/test_placements.py']),
    # Open tours (the time objective's per-placement path) against test_tour's brute force.
    'tour': ('tour', ['*'], ['test/core/test_tour.py']),
    # The cleaning-time model (the time objective's and the execution's) against a
    # simulated move, and the path's lengths and subsets against a walk of its waypoints.
    'cleaning_time': ('cleaning_time', ['*'], ['test/core/test_cleaning_time.py']),
    'coverage_path_types': ('coverage_path_types', ['*'],
                            ['test/core/test_cleaning_time.py', 'test/core/test_coverage_path.py',
                             '-k', 'not planner_times']),
    # The cloud's checks, thinning, fixture cluster and files against test_point_cloud's
    # plain-Python oracles (a breadth-first walk of cells, a dictionary of voxels).
    # (test_surface's voxel means of clouds too wide for one integer a voxel: rows of three.)
    'point_cloud': ('point_cloud', ['*'], ['test/core/test_point_cloud.py',
                                           'test/core/test_surface.py', '-k', 'not ten_million']),
    # The fixture's distance field against the dilated grid, every sample looked up and
    # coal's exact capsules (test_reachability's occupancy tests); its refusals, fields
    # per radius and grids (test_environment).
    'environment': ('environment', ['*'], ['test/core/test_environment.py',
                                           'test/core/test_reachability.py', '-k',
                                           'occupancy or occupied or environment']),
    # Scale-like discs against test_surface's planes, grids and areas (not its ten million
    # points: 10 s a mutant, for the thinning's memory bound).
    'surface': ('surface', ['*'], ['test/core/test_surface.py', '-k', 'not ten_million']),
    # The base's pose controller (turn, drive, turn; the command lag) against the simulated
    # base of test_base_control and test_base_control_lag.
    'base_control': ('base_control', ['*'], ['test/core/test_base_control.py',
                                             'test/core/test_base_control_lag.py']),
    # The executor's progress record (its key, JSON, checks and file) against
    # test_execution_progress's hand-damaged records, and the durable save of test_execution.
    'execution_progress': ('execution_progress', ['*'],
                           ['test/core/test_execution_progress.py', 'test/core/test_execution.py',
                            '-k', 'progress or save or fsync']),
    # Floor poses (wrap, arc, limits, compose, invert) against test_floor_pose's matrices,
    # atan2 and finely integrated unicycle.
    'floor_pose': ('floor_pose', ['*'], ['test/core/test_floor_pose.py']),
    # Rest-to-rest joint moves and the sampling of segments (not toppra_segment: the
    # sweeps' tests, minutes a mutant) against test_trajectory_timing's closed forms.
    'trajectory_timing': ('trajectory_timing', ['*x_trapezoid__*', '*x_line_knots__*',
                                                '*x_sample_segments__*', '*x__sample_times__*',
                                                '*x_joint_move__*'],
                          ['test/core/test_trajectory_timing.py']),
    # TOPP-RA's spline (its compiled kernels are numba's, which mutmut leaves alone; hand
    # mutants are their test) against scipy's CubicSpline and toppra.
    'topp_ra': ('topp_ra', ['xǁCubicPathǁ*'], ['test/core/test_topp_ra.py']),
    # Batch forward kinematics and manipulability against pinocchio and the UR closed form.
    'kinematics': ('kinematics', ['*'], ['test/core/test_kinematics.py']),
    # The simulated robot's physics (base, joint followers, localisation) against
    # test_simulation's circles, cubic Hermite knots and noise statistics.
    'simulation': ('simulation', ['*'], ['test/core/test_simulation.py']),
    # The robot description's loading and checks against test_robot's and test_kinematics'
    # edited copies of the reference robot.
    'robot': ('robot', ['*'], ['test/core/test_robot.py', 'test/core/test_kinematics.py']),
    # The executable plan, its checks and the reports' sums against test_execution_plan's
    # made-up plans and hand-placed footprints.
    'execution_plan': ('execution_plan', ['*'], ['test/core/test_execution_plan.py']),
    # The map query object (keys, ranking, the base and fixture checks, threads) against
    # test_reachability's brute-force answers and test_query_fast_paths' slow paths.
    'arm_reach': ('arm_reach', ['*'], ['test/core/test_reachability.py',
                                       'test/core/test_query_fast_paths.py']),
    # The robust check and the search lift against test_placements' and
    # test_query_fast_paths' pose-by-pose answers.
    'placement_query': ('placement_query', ['*'], ['test/core/test_placements.py',
                                                   'test/core/test_query_fast_paths.py']),
    # The pose controller's command-lag estimate against test_base_control_lag's lagging
    # simulated bases and test_command_lag's cycles worked out by hand.
    'command_lag': ('command_lag', ['*'], ['test/core/test_base_control_lag.py',
                                           'test/core/test_base_control.py',
                                           'test/core/test_command_lag.py']),
    # The executor's run and its stages (drive, relocalise, replan, follow, correct, record)
    # against test_execution's simulated robot (and test_execution_stages' stage by stage).
    'execution': ('execution', ['*'], ['test/core/test_execution.py']),
    'execution_stages': ('execution_stages', ['*'], ['test/core/test_execution.py',
                                                     'test/core/test_execution_stages.py']),
    # The map file: writing, reading, the content hash and the integrity checks against
    # test_reachability_format's tampered copies of a built map (each message written by
    # hand), and the map options' files.
    'reachability_format': ('reachability_format', ['*'], [
        'test/core/test_reachability_format.py', 'test/core/test_reachability.py',
        'test/core/test_config.py', 'test/core/test_cache_root.py']),
    # The arm's sweep (seeds, the joint path's segments, the chosen sweep) and its path IK
    # against test_trajectory's waypoint checks, test_replanned_sweep's reached poses and
    # test_trajectory_ik's whole turns, hovers and cones worked out by hand.
    'trajectory': ('trajectory', ['*'], ['test/core/test_trajectory.py',
                                         'test/core/test_replanned_sweep.py']),
    'trajectory_ik': ('trajectory_ik', ['*'], ['test/core/test_trajectory_ik.py',
                                               'test/core/test_trajectory.py',
                                               'test/core/test_replanned_sweep.py']),
    # The robot's collision pairs split between the build and the queries, the primitives'
    # lowest points and the queries' base check, against test_collision_split's sampled
    # surfaces and coal's own distances, and the map tests that build with the split.
    'collision_split': ('collision_split', ['*'], ['test/core/test_collision_split.py',
                                                   'test/core/test_reachability.py',
                                                   '-k', 'split or self_colliding or '
                                                   'whole_robot or base']),
    # The nodes' message conversions (clouds, poses, plans, trajectories, results) against
    # test_conversions' hand-packed clouds and plans, and its fuzzed clouds.
    'conversions': ('nodes.conversions', ['*'], ['test/nodes/test_conversions.py',
                                                 'test/nodes/test_conversions_fuzz.py']),
}

#: Surviving mutants judged equivalent (same behaviour for every input the code can
#: receive, or differing only on a boundary of measure zero), by mutant name: why.
#: The names are those of mutmut and shift when a function changes: judge again.
_IK = 'bpo_ros.core.inverse_kinematics.xǁDiscIkǁ'
_FLOAT = 'float arithmetic follows (a division, a difference with float arrays): an ' \
         'integer input gives the same numbers'
EQUIVALENT = {
    _IK + '__init____mutmut_27': 'no joint range is exactly 2 pi - 1e-9: > and >= agree',
    _IK + '__init____mutmut_31': 'real joint ranges are over 1 rad or under a turn',
    _IK + '__init____mutmut_40': 'the aim is a margin; the cone decides success',
    _IK + '__init____mutmut_42': "the template's arm entries are overwritten before every "
                                 'use (full[arm_q] = q)',
    _IK + '__init____mutmut_50': "the robot's approach axis is a float vector already",
    _IK + '__init____mutmut_52': 'as _50',
    _IK + '_finish__mutmut_18': _FLOAT,
    _IK + '_finish__mutmut_20': _FLOAT,
    _IK + '_finish__mutmut_26': 'a unit-vector cosine is never below -1 by more than '
                                'rounding (exactly opposite approaches: measure zero)',
    _IK + '_finish__mutmut_32': 'as _26',
    _IK + '_finish__mutmut_36': 'an error exactly at the tolerance: a boundary of measure zero',
    _IK + '_finish__mutmut_37': 'as _36, for the cone',
    _IK + '_finish__mutmut_46': 'stop_at_first_collision: speed, not answer',
    _IK + '_finish__mutmut_52': 'as _46',
    _IK + '_finish__mutmut_53': 'as _46',
    _IK + '_iterate__mutmut_9': _FLOAT,
    _IK + '_iterate__mutmut_11': _FLOAT,
    _IK + '_iterate__mutmut_25': "seeds are float arrays (the map's table); an integer one "
                                 'gives the same values',
    _IK + '_iterate__mutmut_27': 'as _25',
    _IK + '_iterate__mutmut_69': 'angle == aim + 1e-9 exactly: measure zero',
    _IK + '_iterate__mutmut_70': 'a 2e-9 rad narrower early stop; the final check decides',
    _IK + '_iterate__mutmut_77': 'a distance exactly half the tolerance: measure zero',
    _IK + '_iterate__mutmut_96': 'at angle == aim the rotation error is zero either way',
    _IK + '_iterate__mutmut_97': 'norm == 1e-9 exactly: measure zero',
    _IK + '_iterate__mutmut_102': 'a longer rotation error about the same axis (angle + '
                                  'aim for angle - aim): a gain, cut by the step limit; '
                                  'success is decided by the final check',
    _IK + '_iterate__mutmut_103': 'reached only with norm <= 1e-9; angle == aim there: '
                                  'measure zero',
    _IK + '_iterate__mutmut_109': 'any axis across the approach works; the error is '
                                  'renormalised',
    _IK + '_iterate__mutmut_113': 'a cross product norm exactly 1e-6: measure zero',
    _IK + '_iterate__mutmut_120': 'as _109',
    _IK + '_iterate__mutmut_121': 'as _109',
    _IK + '_iterate__mutmut_122': 'as _109',
    _IK + '_iterate__mutmut_125': 'exactly opposite approach only (a constructed seed): a '
                                  'shorter turn about the same axis; the next iterate is '
                                  'off the branch',
    _IK + '_iterate__mutmut_151': 'a step exactly max_step_rad is scaled by 1',
    _IK + '_limit__mutmut_3': 'q == low: the wrap gives low itself, the clip q',
    _IK + '_limit__mutmut_4': 'q == high: the clip gives q, the wrap the same pose a whole '
                              'number of turns away',
    _IK + '_limit__mutmut_28': 'as _3',
    _IK + '_limit__mutmut_29': 'as _4',
    _IK + 'solve__mutmut_4': _FLOAT,
    _IK + 'solve__mutmut_6': _FLOAT,
    _IK + 'solve__mutmut_31': 'ties in the miss distance: either miss is as good',
    _IK + 'solve_tiers__mutmut_4': _FLOAT,
    _IK + 'solve_tiers__mutmut_6': _FLOAT,
}
_ENCODING = 'bpo_ros.core.optimization_encoding.'
_DRAW = 'random() is exactly the threshold with probability 2**-53'
EQUIVALENT.update({
    _ENCODING + 'x_neighbours__mutmut_41': 'one more neighbour searched, the same first '
                                           'count + 1 kept (k-d tree answers sorted)',
    _ENCODING + 'x_neighbours__mutmut_45': 'a slice past the end of count + 1 answers: the '
                                           'same slice',
    _ENCODING + 'xǁChromosomesǁ__init____mutmut_12': "the neighbourhood's size is a tuning "
                                                     'choice: 13 nearest are still a local '
                                                     'step; no contract names 12',
    _ENCODING + 'xǁChromosomesǁ_spaced_choice__mutmut_2': 'one more random try before the '
                                                          'exact fallback: other draws, the '
                                                          'same answers possible',
    _ENCODING + 'xǁChromosomesǁcrossover__mutmut_2': _DRAW,
    _ENCODING + 'xǁChromosomesǁmutate__mutmut_17': _DRAW,
    _ENCODING + 'xǁChromosomesǁmutate__mutmut_25': _DRAW,
})
_SORT = 'bpo_ros.core.optimization_selection.x_sort_nondominated__mutmut_'
_GUARDS = 'two guards keep a ranked fitness out of the next front (rank < 0 in current, ' \
          'its dominator count set to -1): either alone suffices'
EQUIVALENT.update({
    _SORT + '18': 'weighted fitnesses are float tuples: the array is float64 anyway',
    _SORT + '20': 'as _18',
    _SORT + '38': 'np.full of the int -1 is int64 without the dtype',
    _SORT + '41': 'as _38',
    _SORT + '43': 'any negative mark means unranked (only rank < 0 is read)',
    _SORT + '53': _GUARDS,
    _SORT + '54': _GUARDS,
    _SORT + '63': _GUARDS,
    _SORT + '64': _GUARDS,
    _SORT + '65': _GUARDS + ' (+1: a ranked fitness is never dominated by a later one)',
    _SORT + '66': _GUARDS,
    'bpo_ros.core.optimization_selection.x_select_nsga2__mutmut_12':
        'k == 0: the extension is sorted(...)[:0], nothing',
    'bpo_ros.core.optimization_selection.x_sample_indices__mutmut_4':
        "the list's initial values: every slot is written before it is returned",
})
_TOPP = 'bpo_ros.core.topp_ra.xǁCubicPathǁ'
_TOPP_DTYPE = ('the conversion to float: integer knots, values and parameters give the same '
               'floats in the arithmetic that follows (tested with integers)')
EQUIVALENT.update({
    **{_TOPP + f'__init____mutmut_{n}': _TOPP_DTYPE for n in (3, 5, 8, 10)},
    **{_TOPP + f'__call____mutmut_{n}': _TOPP_DTYPE for n in (5, 7)},
    _TOPP + '__call____mutmut_9': 'reshape(-2): numpy infers any negative length, as -1',
    _TOPP + '__call____mutmut_23': ('a parameter on a knot evaluated on the piece before it: '
                                    'the spline is C2 there, the same to rounding'),
    _TOPP + '__call____mutmut_27': ('the first piece evaluated by the second: not-a-knot makes '
                                    'them one cubic (one piece with two knots: clip gives 0)'),
})
_OBJECTIVES = 'bpo_ros.core.objectives.'
EQUIVALENT.update({
    _OBJECTIVES + 'x__driving__mutmut_22': 'm == 1: permutations(range(1)) is [(0,)], the '
                                           'zeros((1, 1)) it replaces',
    _OBJECTIVES + 'x__driving__mutmut_27': 'as _22',
    _OBJECTIVES + 'x__driving__mutmut_33': 'the one order twice: the second is no strict gain',
    _OBJECTIVES + 'x__driving__mutmut_53': 'in a valid order active genes lead, so gene j + 1 '
                                           'active implies gene 0 active: the same legs',
    _OBJECTIVES + 'x__driving__mutmut_73': 'a length exactly best + 1e-12: measure zero',
    _OBJECTIVES + 'x__driving__mutmut_84': 'numpy >= 2.3: take_along_axis defaults to axis -1, '
                                           'the axis given',
    _OBJECTIVES + 'xǁPlacementProblemǁmount_positions__mutmut_4': _FLOAT,
    _OBJECTIVES + 'xǁPlacementProblemǁmount_positions__mutmut_6': _FLOAT,
    _OBJECTIVES + 'xǁPlacementProblemǁmount_positions__mutmut_17': 'numpy takes any negative '
                                                                   'size as the one inferred '
                                                                   '(-2 as -1)',
    _OBJECTIVES + 'xǁTourCacheǁtour__mutmut_3': 'the memo key as float64 bytes: as injective '
                                                'on disc indices as int32',
})
_GREEDY = 'bpo_ros.core.optimization.x_greedy_cover__mutmut_'
EQUIVALENT.update({
    _GREEDY + '4': 'astype(None) is float64',
    _GREEDY + '30': 'a chosen placement gains 0 (its discs are covered): never the argmax '
                    'of a positive gain, and with nothing else left the gain test stops',
    _GREEDY + '31': 'as _30',
    _GREEDY + '50': 'any negative mark is below every gain (>= 0)',
    _GREEDY + '104': 'as _50, in the swaps',
    _GREEDY + '61': 'covered_area([]) by the array path is 0.0 as well',
    _GREEDY + '69': 'None is falsy like False',
    _GREEDY + '78': 'reach[[]].any(axis=0) is all False, as the zeros are',
    _GREEDY + '82': 'float zeros are False in np.where(rest, ...)',
    _GREEDY + '84': 'as _82',
    _GREEDY + '99': 'the others gain 0 over the rest they cover: never a strict gain',
    _GREEDY + '100': 'as _99',
    _GREEDY + '108': 'a gain exactly 1e-12 above what the slot adds: measure zero',
})
_RUNS = 'bpo_ros.core.optimization.x_'
EQUIVALENT.update({
    _RUNS + '_offspring__mutmut_19': _DRAW,
    _RUNS + '_offspring__mutmut_25': _DRAW,
    _RUNS + 'nsga2__mutmut_96': 'first_front_only returns the first front before k is read '
                                '(k only cuts the later fronts)',
    _RUNS + 'nsga2__mutmut_118': 'np.array of Python ints is int64 without the dtype '
                                 "(numpy >= 2's default integer)",
    _RUNS + 'nsga2__mutmut_120': 'as _118',
    **{_RUNS + f'nsga2_runs__mutmut_{k}': 'a run in a worker not given the shared neighbour '
       'search makes its own: the same neighbours, the same fronts (test_parallel_runs), '
       'only slower' for k in (53, 59)},
    _RUNS + '_pool__mutmut_8': 'the default (1, None) for (0, None): with no pool either '
                               'makes one',
    _RUNS + '_pool__mutmut_13': 'shutdown(wait=None): None is falsy like False',
})
_PIPELINE = 'bpo_ros.core.pipeline.'
EQUIVALENT.update({
    _PIPELINE + 'x__plan_of_set__mutmut_26': 'an inactive gene is masked by active[:, None]: '
                                             'any fill row gives False',
    _PIPELINE + 'x__plan_of_set__mutmut_44': 'as _26: reach is False there, the gap unused',
    _PIPELINE + 'x__plan_of_set__mutmut_99': 'one placement: np.diff of one row is empty, '
                                             'its length 0.0 either way',
    _PIPELINE + 'x_select__mutmut_1': "the default objective: any name but 'robust' is "
                                      'nominal',
    _PIPELINE + 'x_select__mutmut_2': 'as _1',
    _PIPELINE + 'x_select__mutmut_16': 'coverage exactly target - 1e-9: measure zero',
    _PIPELINE + 'x_select__mutmut_55': 'coverage exactly best - 1e-6: measure zero',
    _PIPELINE + 'x_select__mutmut_21': "after the min_time fallback only 'not knee' "
                                       'matters: the max_coverage lines run',
    _PIPELINE + 'x_select__mutmut_22': 'as _21',
    _PIPELINE + 'x__final_plan__mutmut_34': "the nominal objective's plan given its own reach "
                                            'as the nominal: no disc unowned but reachable, '
                                            'coverage and manipulability the same sums (the '
                                            'robust coverage is overwritten after)',
    _PIPELINE + 'x_select__mutmut_23': 'as _21',
})

_REFINE = 'bpo_ros.core.refinement.'
_TIME_ALONE = 'the in-loop time is the tours, whose sum is fixed by the covered discs, and ' \
              'the drive between base positions: the partition (mount offsets, a duplicate ' \
              'placement cleaning nothing) changes neither'
EQUIVALENT.update({
    _REFINE + 'x__better__mutmut_2': 'a coverage exactly 1e-6 above: measure zero',
    _REFINE + 'x__better__mutmut_12': 'as _2',
    _REFINE + 'x__better__mutmut_15': 'a time exactly 1e-6 below: measure zero',
    _REFINE + 'x__scores_replacing__mutmut_23': _TIME_ALONE,
    _REFINE + 'x__scores_replacing__mutmut_34': _TIME_ALONE,
    _REFINE + 'x__best_move__mutmut_11': _TIME_ALONE + ' (the current set and itself again)',
    _REFINE + 'x__best_move__mutmut_46': 'a bound of the set plus the candidate is no lower: '
                                         'fewer pruned, the same best',
    _REFINE + 'x__best_move__mutmut_67': 'a bound exactly 1e-6 below: measure zero',
    _REFINE + 'x__best_move__mutmut_70': 'nothing pruned (the pruning only saves queries): '
                                         'the same best',
    _REFINE + 'x__best_move__mutmut_32': 'a second row past the one candidate is never read',
    _REFINE + 'x__best_move__mutmut_36': 'as _32',
    _REFINE + 'x__best_move__mutmut_115': 'coverages within 1e-6 of each other are equal ones '
                                          '(area sums of the same discs): rounding at 6 or 7 '
                                          'digits ties the same sets',
    _REFINE + 'x__neighbours__mutmut_5': 'no travel: a lift sweep of the one height, the '
                                         'current lift itself',
    _REFINE + 'x__neighbours__mutmut_39': "'xy' indexing lists the same moves in another "
                                          'order: only exact ties of coverage and time '
                                          '(measure zero) see it',
    _REFINE + 'x_refine__mutmut_4': 'poses and lifts reach it as float arrays (the '
                                    "search's); float() of them is the same",
    _REFINE + 'x_refine__mutmut_6': 'as _4',
    _REFINE + 'x_refine__mutmut_9': 'as _4',
    _REFINE + 'x_refine__mutmut_11': 'as _4',
    _REFINE + 'x_refine__mutmut_52': 'None is falsy like False',
    _REFINE + 'x_refine__mutmut_54': 'the slot loop checks the same flag with the same '
                                     'message before any work',
    _REFINE + 'x_refine__mutmut_62': "the round's lift sweeps asked ahead are only kept "
                                     'rows (a lift sweep reads no lift): the same answers',
    _REFINE + 'x_refine__mutmut_63': 'other rows asked ahead (the pose grid): kept rows '
                                     'only, the same answers',
    _REFINE + 'x_refine__mutmut_71': 'as _63',
    _REFINE + 'x_refine__mutmut_72': 'as _63',
    _REFINE + 'x_refine__mutmut_82': 'rows asked ahead for moves into keep-outs too: kept '
                                     'rows only, each stage filters its own moves',
    _REFINE + 'x_refine__mutmut_94': 'any stage name but lift is the pose grid',
    _REFINE + 'x_refine__mutmut_95': 'as _94',
    _REFINE + 'xǁ_MapAnswersǁ__init____mutmut_5': 'a float room compares as the int',
    _REFINE + 'xǁ_MapAnswersǁ__init____mutmut_10': 'only for a surface of one disc: room '
                                                   'for half the rows (a memory bound)',
    _REFINE + 'xǁ_MapAnswersǁ_missing__mutmut_2': 'the indices are asked only when there are '
                                                  'some: a list of ints is int64 anyway',
    _REFINE + 'xǁ_MapAnswersǁ_missing__mutmut_4': 'as _2',
    _REFINE + 'xǁ_MapAnswersǁrobust__mutmut_50': 'the rows are bool already',
    _REFINE + 'xǁ_MapAnswersǁrobust__mutmut_52': 'as _50',
})
_LOCAL = 'bpo_ros.core.local_base_search.x_correction_poses__mutmut_'
_EQUALLY_NEAR = 'poses equally near listed in another order: nearest first says nothing of ' \
                'their order'
EQUIVALENT.update({
    _LOCAL + '102': 'a pose exactly 1e-9 nearer than the reached one: measure zero',
    _LOCAL + '17': _EQUALLY_NEAR,
    _LOCAL + '42': _EQUALLY_NEAR + ' (an unstable sort)',
    _LOCAL + '44': 'as _42',
    _LOCAL + '57': "numpy reads the sort kind case-blind: 'STABLE' is 'stable'",
})
_PLACE = 'bpo_ros.core.placements.'
_INTS = 'regions and poses are floats (checked options, the cloud); ints would convert alike'
_SHORTCUT = 'a shortcut made looser or stricter on the safe side: it only skips or spends ' \
            'work, the answer is the full test'
_NEAR = 'the reach filter is a superset of the reaching candidates (slack of 0.3 m here, ' \
        '0.7 of the reach is caught): a looser one only asks the map more'
EQUIVALENT.update({
    _PLACE + 'x_candidate_count__mutmut_3': _INTS,
    _PLACE + 'x_candidate_count__mutmut_5': _INTS,
    _PLACE + 'x_candidate_count__mutmut_16': 'only for an empty region, which the options '
                                             'and the default region never give',
    _PLACE + 'x_candidate_count__mutmut_26': 'as _16',
    _PLACE + 'x_candidate_placements__mutmut_13': _INTS,
    _PLACE + 'x_candidate_placements__mutmut_15': _INTS,
    _PLACE + 'x_candidate_placements__mutmut_22': _INTS,
    _PLACE + 'x_candidate_placements__mutmut_24': _INTS,
    _PLACE + 'x_collision_free__mutmut_12': _SHORTCUT + ' (a larger bounding radius)',
    _PLACE + 'x_collision_free__mutmut_14': 'as _12',
    _PLACE + 'x_collision_free__mutmut_38': 'a gap exactly the radius: measure zero',
    _PLACE + 'x_favoured_placements__mutmut_44': 'transform_polygon reads x and y only',
    _PLACE + 'x_favoured_placements__mutmut_59': 'another block size, the same answers',
    _PLACE + 'x_favoured_placements__mutmut_65': _NEAR + ' (the discs mirrored: still near)',
    _PLACE + 'x_favoured_placements__mutmut_74': _NEAR + ' (a block near or not as a whole)',
    _PLACE + 'x_favoured_placements__mutmut_76': 'a gap exactly the reach: measure zero',
    _PLACE + 'x_favoured_placements__mutmut_99': 'exactly the bound of pairs: measure zero',
    _PLACE + 'x_favoured_placements__mutmut_143': 'no candidate kept: no favoured one either '
                                                  'way, the same error',
    _PLACE + 'x_favoured_placements__mutmut_145': 'as _143',
    _PLACE + 'x_favoured_placements__mutmut_146': 'as _143 (one False is none favoured)',
    _PLACE + 'xǁFloorFootprintǁ__init____mutmut_27': 'exactly the bound of cells: one cell',
    **{_PLACE + f'xǁFloorFootprintǁfootprints_hit__mutmut_{k}': 'the samples are float64 '
       "already (collision_free's, from samples_of): the loop would compile for another type "
       'alike' for k in (27, 29)},
    _PLACE + 'xǁFloorFootprintǁ__init____mutmut_53': 'no clearance: the distance transform '
                                                     'is 0 on the occupied cells, as the '
                                                     'shortcut gives',
    _PLACE + 'xǁFloorFootprintǁ__init____mutmut_63': 'no clearance: any positive distance '
                                                     'of the free cells is beyond it',
    _PLACE + 'xǁFloorFootprintǁ__init____mutmut_66': 'a distance exactly the clearance plus '
                                                     '1e-9: measure zero',
    _PLACE + 'xǁFloorFootprintǁclear_around__mutmut_4': 'a fixture always has an occupied '
                                                        'cell (the field is asked then)',
    _PLACE + 'xǁFloorFootprintǁclear_around__mutmut_7': 'as _4: the branch is never taken',
    _PLACE + 'xǁFloorFootprintǁclear_around__mutmut_8': 'as _7',
    _PLACE + 'xǁFloorFootprintǁclear_around__mutmut_9': 'as _7',
    _PLACE + 'xǁFloorFootprintǁclear_around__mutmut_10': 'as _7',
    _PLACE + 'xǁFloorFootprintǁclear_around__mutmut_22': _SHORTCUT + ' (the border cells '
                                                         'not known clear)',
    _PLACE + 'xǁFloorFootprintǁclear_around__mutmut_23': 'as _22',
    _PLACE + 'xǁFloorFootprintǁclear_around__mutmut_25': 'axis +1 of a 2-d array is its '
                                                         'last, -1',
    _PLACE + 'xǁFloorFootprintǁclear_around__mutmut_35': 'a distance exactly the bound: '
                                                         'measure zero',
    _PLACE + 'xǁFloorFootprintǁclear_around__mutmut_40': _SHORTCUT,
    _PLACE + 'xǁFloorFootprintǁclear_around__mutmut_41': _SHORTCUT,
})

_POLY = 'bpo_ros.core.floor_polygons.x_'
_ON_EDGE = 'a point exactly on an edge, or level with a vertex: measure zero'
_WARNINGS = 'numpy floating-point warnings only (the divisions by a level edge are masked)'
_OTHER_END = 'the same edges, each walked from its other end'
_BLOCKS = 'another block size, the same answers'
EQUIVALENT.update({
    **{_POLY + f'footprints_overlap__mutmut_{k}': _ON_EDGE
       for k in (69, 72, 103, 128, 131, 165)},
    **{_POLY + f'footprints_overlap__mutmut_{k}': _WARNINGS
       for k in (73, 74, 75, 76, 132, 133, 134, 135)},
    **{_POLY + f'points_in_polygon__mutmut_{k}': _WARNINGS for k in (26, 27, 28, 29)},
    _POLY + 'points_in_polygon__mutmut_44': _ON_EDGE,
    _POLY + 'points_in_polygon__mutmut_19': _OTHER_END,
    _POLY + 'footprints_overlap__mutmut_26': _OTHER_END,
    _POLY + 'footprints_overlap__mutmut_120': _OTHER_END,
    **{_POLY + f'footprints_overlap__mutmut_{k}': _BLOCKS for k in (46, 58, 192, 199)},
    _POLY + 'footprints_overlap__mutmut_52': _BLOCKS + ' (len(b0) >= polygons / sides: the '
                                                       'larger term is the int one)',
    _POLY + 'footprints_overlap__mutmut_175': 'the box filter skipped for the rows not hit '
                                              'yet: more segment tests, the same answers',
    _POLY + 'footprints_overlap__mutmut_180': 'as _175: a looser box filter',
    _POLY + 'footprints_overlap__mutmut_181': 'boxes that only touch: measure zero (the '
                                              'segment test decides the rest)',
    _POLY + 'footprints_overlap__mutmut_182': 'as _181',
    _POLY + 'polygons_overlap__mutmut_6': 'integer vertices give the same comparisons (the '
                                          'arithmetic is float)',
    _POLY + 'polygons_overlap__mutmut_8': 'as _6',
    _POLY + 'validate_keep_out__mutmut_13': 'a thing without a length is refused either way, '
                                            'by its shape',
    _POLY + 'validate_keep_out__mutmut_90': 'an area of exactly 1e-12 m^2: measure zero',
})

_TOUR = 'bpo_ros.core.tour.x_'
_DTYPE = 'the arrays given are of that type already (float distances and points, int ' \
         'orders); the compiled loops would compile for another alike'
_SCRATCH = 'unused spare room in a scratch array'
_HELD_KARP_UNSET = "a table entry no walk reads (a set's non-members, a start's parent: " \
                   'the walk stops at any negative)'
EQUIVALENT.update({
    **{_TOUR + name: _DTYPE for name in (
        'distance_matrix__mutmut_3', 'distance_matrix__mutmut_5', 'held_karp__mutmut_18',
        'held_karp__mutmut_21', 'nearest_neighbour__mutmut_14', 'nearest_neighbour__mutmut_16',
        'open_tour__mutmut_4', 'open_tour__mutmut_6', 'path_length__mutmut_3',
        'path_length__mutmut_5', 'two_opt__mutmut_4', 'two_opt__mutmut_6',
        'two_opt__mutmut_12', 'two_opt__mutmut_14', 'two_opt__mutmut_17',
        'two_opt__mutmut_19', 'two_opt__mutmut_30', 'two_opt__mutmut_32')},
    **{_TOUR + f'distances__mutmut_{k}': 'one side of the subtraction converted is enough: '
                                         'numpy widens the other to float64 exactly first'
       for k in (3, 5, 7, 9)},
    _TOUR + 'held_karp__mutmut_118': 'the shortest path walked from its other end: the same '
                                     'length (the distances are symmetric)',
    _TOUR + 'held_karp__mutmut_2': 'one point through the table: (0.0, [0]) as well',
    **{_TOUR + f'held_karp__mutmut_{k}': _HELD_KARP_UNSET for k in (23, 59, 77, 97, 98)},
    _TOUR + 'held_karp__mutmut_52': 'the sets one larger are not filled yet (inf) when a size '
                                    'is: a non-member end still costs inf',
    _TOUR + 'held_karp__mutmut_63': 'as _52',
    _TOUR + 'held_karp__mutmut_86': "take_along_axis's default axis is the last (numpy >= "
                                    '2.3), axis 2 here',
    _TOUR + 'open_tour__mutmut_19': 'full_matrices changes U, not the right singular vectors',
    _TOUR + 'open_tour__mutmut_21': 'as _19',
    _TOUR + 'open_tour__mutmut_25': 'as _19',
    _TOUR + 'open_tour__mutmut_8': 'one point through held_karp: (0.0, [0]) as well',
    _TOUR + 'or_opt__mutmut_1': 'a bound on moves no path of OR_OPT_LIMIT points reaches',
    _TOUR + 'two_opt__mutmut_1': 'as or_opt__mutmut_1, for rounds',
    _TOUR + 'or_opt__mutmut_122': 'another of equally good moves (an exact tie of gains); '
                                  'the best move is the contract',
    _TOUR + 'or_opt__mutmut_126': 'a run reversed in place is also a run of one fewer moved '
                                  'reversed (the same gain), and the move put back where it '
                                  'was gains exactly 0',
    _TOUR + 'or_opt__mutmut_13': 'range(0, n) is range(n)',
    _TOUR + 'or_opt__mutmut_25': 'a run that is the whole path is the last start',
    **{_TOUR + f'or_opt__mutmut_{k}': 'another sentinel or placeholder index, masked by the '
                                      'open ends (has_left, has_right)'
       for k in (64, 67, 80, 87)},
    _TOUR + 'path_length__mutmut_12': 'one point: an empty sum, 0.0 either way',
    _TOUR + 'path_length__mutmut_7': 'as _12, and no point: an empty sum too',
    _TOUR + 'two_opt__mutmut_22': _SCRATCH,
    _TOUR + 'two_opt__mutmut_25': _SCRATCH,
    _TOUR + 'two_opt__mutmut_34': _SCRATCH,
    _TOUR + 'two_opt__mutmut_33': 'a move touching the last position touches the one before '
                                  'it too, which is marked: the same moves are refused',
})
_TIME = 'bpo_ros.core.cleaning_time.x_'
_PATH = 'bpo_ros.core.coverage_path_types.xǁCoveragePathǁ'
_DISTINCT = 'the ids are distinct: any sort gives the same order'
EQUIVALENT.update({
    _TIME + 'motion_time_s__mutmut_21': 'at the length of the ramps both profiles take 2 v / a',
    _TIME + 'motion_time_s__mutmut_7': 'np.maximum with 0.0 makes floats of any lengths',
    _TIME + 'motion_time_s__mutmut_9': 'as _7',
    **{_PATH + f'contact_length_per_disc__mutmut_{k}': _DISTINCT for k in (11, 13, 15)},
    _PATH + 'contact_length_per_disc__mutmut_4': _DTYPE,
    _PATH + 'contact_length_per_disc__mutmut_6': _DTYPE,
    _PATH + 'contact_length_per_disc__mutmut_8': 'reshape(-2) is reshape(-1) (any negative '
                                                 'size is the unknown one)',
    _PATH + 'subset__mutmut_3': 'an integer mask of 0 and 1 has the same non-zero entries',
    _PATH + 'subset__mutmut_5': 'as _3',
})

_CLOUD = 'bpo_ros.core.point_cloud.x_'
_RESHAPE = 'reshape(None) of a 1-D array is itself, reshape(-2) is reshape(-1)'
_ONE_TO_ONE = 'another one-to-one key of the voxel indices'
EQUIVALENT.update({
    _CLOUD + 'check_cloud__mutmut_12': 'a start of 1 m below the bound: the largest value is '
                                       'what is compared',
    _CLOUD + 'in_box__mutmut_3': 'integer bounds compare alike',
    _CLOUD + 'in_box__mutmut_5': 'as _3',
    **{_CLOUD + f'largest_cluster__mutmut_{k}': _DTYPE for k in (9, 116, 118)},
    **{_CLOUD + f'largest_cluster__mutmut_{k}': 'weak components of the directed cell graph '
                                                '(the default connection) are its undirected '
                                                'ones' for k in (121, 123, 124)},
    _CLOUD + 'largest_cluster__mutmut_14': 'cells less the lowest of all coordinates are still '
                                           'at least 0 and below the span: the same keys',
    _CLOUD + 'largest_cluster__mutmut_20': 'a wider span: the same distinct keys',
    _CLOUD + 'largest_cluster__mutmut_38': _RESHAPE,
    _CLOUD + 'largest_cluster__mutmut_40': _RESHAPE,
    **{_CLOUD + f'largest_cluster__mutmut_{k}': 'offsets with a first component below 0 are '
                                                'filtered out ((i, j, k) > (0, 0, 0)) anyway'
       for k in (54, 55)},
    _CLOUD + 'largest_cluster__mutmut_66': 'the zero offset joins a cell to itself',
    _CLOUD + 'largest_cluster__mutmut_71': 'the opposite offsets find the same pairs from their '
                                           'other cell (the graph is undirected)',
    _CLOUD + 'load_cloud__mutmut_12': 'allow_pickle=None is falsy, as False',
    _CLOUD + 'load_cloud__mutmut_14': "np.load's default is allow_pickle=False",
    _CLOUD + 'voxel_means__mutmut_39': 'a higher box top: a wider span, the same voxels',
    _CLOUD + 'voxel_means__mutmut_44': 'the grid shifted by exactly one voxel: the same '
                                       'partition of the points',
    _CLOUD + 'voxel_means__mutmut_47': 'float spans of whole numbers give the same keys, '
                                       'exactly, below 2^53',
    _CLOUD + 'voxel_means__mutmut_51': 'a wider span: the same distinct keys',
    _CLOUD + 'voxel_means__mutmut_52': 'rows of three for every cloud: the same voxels, '
                                       'slower',
    _CLOUD + 'voxel_means__mutmut_61': 'a product exactly 2^62: measure zero',
    _CLOUD + 'voxel_means__mutmut_62': 'as _52, for all but the tiniest boxes',
    _CLOUD + 'voxel_means__mutmut_64': 'keys below 2^63 still fit an int64',
    _CLOUD + 'voxel_means__mutmut_66': 'np.unique of 1-D keys along axis 0 is along None',
    _CLOUD + 'voxel_means__mutmut_69': _ONE_TO_ONE,
    _CLOUD + 'voxel_means__mutmut_71': _ONE_TO_ONE,
    **{_CLOUD + f'voxel_means__mutmut_{k}': _RESHAPE for k in (108, 110, 143, 145)},
    **{_CLOUD + f'voxel_means__mutmut_{k}': 'every voxel owns a point: bincount is as long '
                                            'without its length' for k in (119, 126, 154, 163)},
})

_SURF = 'bpo_ros.core.surface.x'
_OPTS = _SURF + 'ǁSurfaceOptionsǁ__post_init____mutmut_'
_SVD = 'full_matrices changes U only: the same singular values and right vectors'
_ONE_REFUSED = 'outlier_neighbours = 1 is refused by SurfaceOptions: > 0 and > 1 agree'
EQUIVALENT.update({
    **{_SURF + f'__nearest__mutmut_{k}': _BLOCKS for k in (11, 13, 18)},
    _SURF + '__snapped_with_normals__mutmut_33': 'the first of two nearest is the nearest',
    _SURF + '__snapped_with_normals__mutmut_43': 'None stored in a bool array is False',
    **{_SURF + f'__snapped_with_normals__mutmut_{k}': _DTYPE for k in (5, 7)},
    **{_SURF + f'__snapped_with_normals__mutmut_{k}': _SVD for k in (50, 52, 56)},
    _SURF + '__snapped_with_normals__mutmut_62': 'a normal exactly across the hint: measure '
                                                 'zero',
    _SURF + '__snapped_with_normals__mutmut_9': 'the hint is only asked for its side (a sign): '
                                                'any positive scale will do',
    _SURF + '__thinned__mutmut_1': 'a cloud of exactly the bound of working points thinned '
                                   'or not: either keeps the bound',
    _SURF + '_clean_cloud__mutmut_21': 'an empty cloud is refused by check_cloud with the '
                                       'same message',
    _SURF + '_clean_cloud__mutmut_84': _ONE_REFUSED,
    _SURF + '_fixture_points__mutmut_67': _ONE_REFUSED,
    _SURF + '_fit_slds__mutmut_102': 'a surface wide enough for discs has two or more '
                                     'quarter-radius voxels: the sum is at least 2',
    _SURF + '_fit_slds__mutmut_20': _SVD,
    _SURF + '_fit_slds__mutmut_29': 'a spread exactly the bound: measure zero',
    _SURF + '_fit_slds__mutmut_87': 'astype(None) is float64',
    **{_SURF + f'_fixture_points__mutmut_{k}': _DTYPE for k in (11, 13)},
    _SURF + '_fixture_points__mutmut_15': 'reshape(-2, 3) is reshape(-1, 3)',
    _SURF + '_fixture_points__mutmut_50': 'a copy of the same points',
    **{_OPTS + str(k): _DTYPE for k in (12, 14, 36, 38)},
    _OPTS + '23': 'a hint of length exactly 1e-9: measure zero',
    _OPTS + '41': 'an unconvertible box has the wrong shape either way: the same error',
})

#: Surviving mutants judged not equivalent, which no test kills: why.
_PLAN = 'bpo_ros.core.execution_plan.x_'
EQUIVALENT.update({
    _PLAN + 'executable_plan__mutmut_46': "getattr's default None or 0.0: both are false",
    _PLAN + 'validate_plan__mutmut_134': 'a robot without a lift adds None to the known joints; '
                                          'controller joints are names (strings), never None',
    _PLAN + 'validate_plan__mutmut_42': 'a normal of length exactly 1e-9: a boundary of '
                                         'measure zero',
})
_PROGRESS = 'bpo_ros.core.execution_progress.x'
_NATIVE = "numpy's default dtype here is the one named (little-endian float64, int64 for " \
    'the shape): the same bytes'
EQUIVALENT.update({
    **{_PROGRESS + f'_plan_key__mutmut_{n}': _NATIVE for n in (9, 11)},
    _PROGRESS + '_plan_key__mutmut_10': 'without the shapes, two valid plans collide only '
                                        "where a disc list's int64 bytes run on as the next "
                                        "pose's float64 (denormal coordinates) or centres "
                                        'pass rows to normals (an invalid plan)',
    _PROGRESS + 'ǁProgressStoreǁclear__mutmut_2': 'unlink after is_file(): missing only if '
                                                  'another process removed it in between',
    _PROGRESS + 'ǁProgressStoreǁclear__mutmut_3': 'as clear__mutmut_2',
    _PROGRESS + 'ǁProgressStoreǁsave__mutmut_39': 'the temporary exists (mkstemp made it) '
                                                  'until os.replace moves it, after which it '
                                                  'is not unlinked',
    _PROGRESS + 'ǁProgressStoreǁsave__mutmut_41': 'as save__mutmut_39',
    _PROGRESS + 'ǁProgressStoreǁsave__mutmut_9': "json's default separators: the same JSON "
                                                 'with spaces',
    _PROGRESS + 'ǁProgressStoreǁsave__mutmut_11': 'as save__mutmut_9',
    _PROGRESS + 'ǁ_Durabilityǁrequest__mutmut_3': 'the count of pending changes is compared '
                                                  'with 0 and lowered by what was read of it: '
                                                  'steps of 2 work as steps of 1',
})
_POSE = 'bpo_ros.core.base_control.xǁPoseControllerǁ'
_BOUNDARY = 'a comparison with a tolerance, share or limit: the two differ only where a ' \
    'float error or speed equals it exactly (measure zero)'
EQUIVALENT.update({
    **{_POSE + name: _BOUNDARY for name in (
        '_drive_heading_error__mutmut_1', '_reenter__mutmut_21', '_reenter__mutmut_35',
        '_reenter__mutmut_8', 'update__mutmut_104', 'update__mutmut_132', 'update__mutmut_162',
        'update__mutmut_59', 'update__mutmut_88', 'update__mutmut_93', 'update__mutmut_97')},
    **{_POSE + f'__init____mutmut_{n}': 'an initial value read by nothing before it is set: '
       '_direction by _start_path (the only way into turn_to_path and drive), _line and '
       '_held_heading when a drive begins, _last_phase only compared with a phase'
       for n in (17, 18, 19, 20, 21, 22, 23)},
    _POSE + '_heading_error__mutmut_6': 'the direction is +1 or -1: < 0, <= 0 and < 1 agree',
    _POSE + '_heading_error__mutmut_7': 'as _heading_error__mutmut_6',
    **{_POSE + name: 'inside wrap_angle, adding or taking pi is the same angle (abs() of the '
       'wrapped value is pi either way at the seam)'
       for name in ('_heading_error__mutmut_9', '_start_path__mutmut_21',
                    '_start_path__mutmut_24')},
    _POSE + 'update__mutmut_125': 'settled None or False: both false where it is read',
})
_FLOOR = 'bpo_ros.core.floor_pose.x_'
EQUIVALENT.update({
    **{_FLOOR + f'compose_floor_poses__mutmut_{n}': _FLOAT for n in (3, 5, 7, 9)},
    _FLOOR + 'compose_floor_poses__mutmut_15': 'transform_polygon reads the x and y columns of '
                                               'the points it is given: a third is ignored',
    _FLOOR + 'wrap_angle__mutmut_3': 'adding or taking pi before the modulo 2 pi: 2 pi apart, '
                                     'the same remainder',
})
_KIN = 'bpo_ros.core.kinematics.x_'
EQUIVALENT.update({
    **{_KIN + f'_geometry_radius__mutmut_{n}': 'URDF has no capsule or cone: hpp-fcl gives '
       'a URDF robot boxes, cylinders, spheres and meshes only' for n in (7, 8, 9, 10, 11, 12)},
    **{_KIN + name: _FLOAT for name in (
        '_geometry_radius__mutmut_26', '_geometry_radius__mutmut_28', '_joint_axis__mutmut_18',
        '_joint_axis__mutmut_20', 'forward_kinematics__mutmut_5', 'forward_kinematics__mutmut_7',
        'manipulability__mutmut_3', 'manipulability__mutmut_5')},
    _KIN + '_joint_axis__mutmut_21': "pinocchio normalises an unaligned joint's axis when it "
                                     'reads the URDF (0.72 0.96 1.6 comes out unit): times or '
                                     'over a norm of 1 is the same',
    _KIN + 'manipulability__mutmut_9': 'a square Jacobian: det(J J^T) = det(J^T J), either '
                                       'branch',
})
_TIMING = 'bpo_ros.core.trajectory_timing.x_'
EQUIVALENT.update({
    **{_TIMING + name: _BOUNDARY for name in (
        '_sample_times__mutmut_28', 'trapezoid__mutmut_46', 'trapezoid__mutmut_47',
        'trapezoid__mutmut_5')},
    _TIMING + '_sample_times__mutmut_14': 'np.min over an empty axis of a (0, k) array is '
                                          'the empty array the other branch makes',
    **{_TIMING + f'joint_move__mutmut_{n}': _FLOAT for n in (6, 8, 14, 16, 22, 24, 30, 32)},
    **{_TIMING + f'joint_move__mutmut_{n}': "numpy's reshape(-2) flattens as reshape(-1) "
       'does (a column of joint values comes out flat either way)' for n in (10, 18, 26, 34)},
    _TIMING + 'joint_move__mutmut_98': 'the waypoint rows are indexed by no mark: empty '
                                       'whatever their length',
    **{_TIMING + f'trapezoid__mutmut_{n}': "a segment's own marks_s and contact flag are not "
       'read for a joint move (sample_segments takes the marks it is given; None is false)'
       for n in (120, 122, 129)},
    **{_TIMING + f'trapezoid__mutmut_{n}': 'the clip of the evaluation time: sample_segments '
       'evaluates inside [0, duration] only' for n in (39, 40)},
})
_SIM = 'bpo_ros.core.simulation.x'
_FOLLOWER = _SIM + 'ǁJointTrajectoryFollowerǁ'
EQUIVALENT.update({
    **{_FOLLOWER + name: _FLOAT for name in (
        '_vector__mutmut_4', '_vector__mutmut_6', 'accept__mutmut_7', 'accept__mutmut_9')},
    **{_FOLLOWER + name: "numpy's reshape(-2), and reshape(None) of what is already flat, "
       'as reshape(-1): joint values and times are given flat (a column is refused by the '
       'shape check after it either way)' for name in (
        '_vector__mutmut_2', '_vector__mutmut_8', 'accept__mutmut_5', 'accept__mutmut_11')},
    **{_FOLLOWER + name: _BOUNDARY for name in (
        'sample__mutmut_3', 'step__mutmut_49')},
    _FOLLOWER + 'sample__mutmut_19': 'at a knot time exactly, left or right of it gives s = 1 '
                                     'of the segment before or s = 0 of the one after: the '
                                     'same point',
    _FOLLOWER + 'accept__mutmut_130': 'the last knot is in the future whenever any is (times '
                                      'increase): setting it again changes nothing',
    _FOLLOWER + 'step__mutmut_2': 'accept() sets the clock that a first step would: a step '
                                  'before any trajectory only holds the joints',
    _FOLLOWER + '__init____mutmut_68': 'stalled None or False: both false where it is read',
    **{_SIM + f'ǁLocalisationModelǁfix__mutmut_{n}': 'zero-mean Gaussian noise: its '
       'negative has the same law (the fixes are checked statistically)' for n in (25, 28, 32)},
})
_ROBOT = 'bpo_ros.core.robot.x'
EQUIVALENT.update({
    **{_ROBOT + name: _BOUNDARY for name in (
        '__approach_axis__mutmut_24', '__footprint__mutmut_46', '__place_mount__mutmut_52')},
    **{_ROBOT + name: _FLOAT for name in (
        '__approach_axis__mutmut_3', '__approach_axis__mutmut_5', '__arm__mutmut_50',
        '__arm__mutmut_52', 'ǁRobotǁbase_T_mount__mutmut_3', 'ǁRobotǁbase_T_mount__mutmut_5')},
    _ROBOT + '__footprint__mutmut_51': 'an area of 0 is refused before (no area)',
    _ROBOT + '__footprint__mutmut_8': 'a 1-D array is refused by the shape check either way',
    **{_ROBOT + f'__place_mount__mutmut_{n}': 'the arm mount rides on the lift, upstream of '
       "the arm: the arm's values (none, or 0 broadcast) do not move it"
       for n in (6, 13, 15, 16, 27)},
    **{_ROBOT + f'__read_urdf__mutmut_{n}': 'the first two of what buildModelsFromUrdf '
       'returns are the model and the collision model whatever geometry it is asked for'
       for n in (18, 20, 22)},
    **{_ROBOT + f'__self_collision_model__mutmut_{n}': "pinocchio's addCollisionPair keeps "
       'one pair of two objects (i, j) and (j, i) alike: all j, or j < i, add the same pairs'
       for n in (5, 6)},
    **{_ROBOT + f'_load_robot__mutmut_{n}': 'placeholders _place_mount replaces before any '
       'read' for n in (91, 92, 162, 164)},
})
NOT_KILLED = {
    _POSE + '_reenter__mutmut_23': 'no phase for one update: the next update chooses the same '
                                   'phase afresh (turn_to_path), one control period later, '
                                   'the command braking meanwhile; not told apart by a test',
    _POSE + 'update__mutmut_112': 'as _reenter__mutmut_23, for the realign exit of the drive',
    _POSE + 'update__mutmut_145': "the first turn's reversals not counted: matters only where "
                                  "a stall's stale estimate raised the lag and the first turn "
                                  'circles its target; the stall tests show it in the final '
                                  'turn only',
    _POSE + 'update__mutmut_146': 'as update__mutmut_145',
    _POSE + 'update__mutmut_173': "a lag probe also begun on 'done': it sees no command until "
                                  "the next phase's, which it matches the same way; no test "
                                  'case found a difference',
    _POSE + 'update__mutmut_174': 'as update__mutmut_173',
    _TOUR + 'two_opt__mutmut_23': 'the moves array too small for every move: the compiled '
                                  'loop writes past it unchecked only when nearly all moves '
                                  'improve, and what it overwrites is not observable',
    _TOUR + 'two_opt__mutmut_24': 'as _23',
    _SURF + '_clean_cloud__mutmut_85': 'outlier removal also on a cloud of exactly as many '
                                       'points as neighbours: the neighbours of each point are '
                                       'the whole cloud (60 of 60 kept in the test), not '
                                       'shown to drop nothing',
    _SURF + '_fixture_points__mutmut_68': 'as _clean_cloud__mutmut_85',
    _SURF + '_fit_slds__mutmut_91': 'the areas one short only where the last disc owns no '
                                    'voxel mean; each centre is a cloud point, nearest its '
                                    "own voxel's mean in every case tried",
    _REFINE + 'x__best_move__mutmut_68': 'the pruning made stricter (bound >= now + 1e-6): '
                                         'it loses only a move whose rows tie the current '
                                         'coverage exactly and save time; no test case '
                                         'found such a tie',
    _FOLLOWER + 'step__mutmut_59': "the end test with numpy's default rtol (1e-5): a "
                                   'trajectory ends up to 1e-5 of its last position short '
                                   '(3e-5 rad at 3 rad); no test places a joint that close',
    _FOLLOWER + 'step__mutmut_60': 'as step__mutmut_59 (atol 1e-8)',
    _ROBOT + '__arm__mutmut_13': 'a two-joint arm refused: no test robot has two arm joints',
    _ROBOT + '__arm__mutmut_14': 'as __arm__mutmut_13',
    _ROBOT + '__footprint__mutmut_28': 'the area read for its sign and against 1e-6 m2: 1.5 '
                                       'for 0.5 moves that bound to 3.3e-7 m2; no footprint '
                                       'tried is that small',
    _ROBOT + '__self_collision_model__mutmut_8': 'pairs of consecutive geometry objects '
                                                 'skipped: in the reference URDF these are '
                                                 'always on one joint or on neighbours',
}
NOT_KILLED.update({
    _KIN + 'arm_chain__mutmut_8': "the mount check's message: load_robot refuses a lift that "
                                  'does not carry the mount first, so only a robot without a '
                                  'lift reaches it; no test robot is one',
    _KIN + 'arm_chain__mutmut_9': 'as arm_chain__mutmut_8',
})
_REACH = 'bpo_ros.core.arm_reach.x'
_QUERY = 'bpo_ros.core.placement_query.'
_CONV = 'bpo_ros.nodes.conversions.x_'
_BLOCKS = ("the robust check's blocks (their rows' order, their size), whether a block's "
           'perturbed poses are asked one by one, and the threads of its queries decide '
           'which queries ask what, not the answer (each pair is its own): '
           'test_the_robust_check_is_the_whole_queries_of_the_perturbed_poses gets the same '
           'answer for every block size and mode')
#: arm_reach._placing's casts.
_CAST = ('the array is of that type already (the callers pass float q1, int64 base '
         'indices and float transforms); dtype None keeps it')
EQUIVALENT.update({
    _REACH + 'ǁArmReachǁ_placing__mutmut_5': _CAST,
    _REACH + 'ǁArmReachǁ_placing__mutmut_7': _CAST,
    _REACH + 'ǁArmReachǁ_placing__mutmut_9': _CAST,
    _REACH + 'ǁArmReachǁ_placing__mutmut_11': _CAST,
    _REACH + 'ǁArmReachǁ_placing__mutmut_13': _CAST,
    _REACH + 'ǁArmReachǁ_placing__mutmut_15': _CAST,
    _REACH + 'ǁArmReachǁ_placing__mutmut_16': "the mounts' fourth row [0 0 0 1] kept: the "
                                              'kernel reads rows 0 to 2 only',
    _QUERY + 'x_search_lift__mutmut_74':
        'numpy reshape takes any negative size as the one to infer (numpy 2.4: -2 as -1)',
    **{_QUERY + f'x_robust_reachable__mutmut_{n}': _BLOCKS
       for n in (33, 34, 41, 42, 43, 47, 49, 56, 61, 62, 79, 100, 144, 146)},
    **{_QUERY + f'x_robust_reachable__mutmut_{n}': 'the array is of that type already '
       '(nominal is bool, poses and lifts float: the map answers and the candidate grid); '
       'dtype None keeps it' for n in (3, 5, 12, 14, 21, 23)},
    _QUERY + 'x_robust_reachable__mutmut_130': 'as x_search_lift__mutmut_74 (reshape -2)',
    _QUERY + 'x_robust_reachable__mutmut_157': 'as x_search_lift__mutmut_74 (reshape -2)',
    _QUERY + 'x_perturbed_poses__mutmut_6': "transform_polygon reads the offsets' columns "
                                            '0 and 1 only: a third column changes nothing',
    **{_CONV + name: "a ROS message field's default is 0.0: leaving it out is setting it"
       for name in ('arrays_to_polygon__mutmut_7', 'yaw_pose__mutmut_8', 'yaw_pose__mutmut_17',
                    'yaw_pose__mutmut_18')},
    **{_CONV + name: 'as x_search_lift__mutmut_74 (reshape -2)'
       for name in ('cloud_to_points__mutmut_124', 'polygons_to_arrays__mutmut_11')},
    **{_CONV + name: 'numpy makes float64 of Python floats (and astype(None) is float64)'
       for name in ('cloud_to_points__mutmut_126', 'polygons_to_arrays__mutmut_7',
                    'polygons_to_arrays__mutmut_9')},
    _CONV + 'cloud_to_points__mutmut_102': 'bytes(data) of bytes is the same bytes, and '
                                           "np.frombuffer reads rclpy's array('B') as well",
    _CONV + 'message_to_executable_plan__mutmut_19': 'radii spread by exactly 1e-9 m: a '
                                                     'boundary of measure zero',
    _REACH + 'ǁArmReachǁ_placing__mutmut_17': 'a 4-column transform sliced to 5 columns is '
                                              'the same 4 columns',
    _REACH + 'ǁArmReachǁ_base_tops__mutmut_19': 'no stationary part: +inf sends every '
                                                'candidate to coal, which answers the same '
                                                '(more checks, not other answers)',
    _REACH + 'ǁArmReachǁ_base_tops__mutmut_27': 'numpy makes float64 of astype(None)',
    **{_REACH + f'ǁArmReachǁ_prepared__mutmut_{n}': 'a normal exactly 1e-9 long or a cone '
       "exactly 1e-9 past the map's: a boundary of measure zero" for n in (38, 43, 60)},
    **{_REACH + f'ǁArmReachǁ_prepared__mutmut_{n}': "the mounts' fourth row or a fifth "
       'column sliced in: the kernels read rows 0 to 2, columns 0 to 3' for n in (70, 71)},
    **{_REACH + f'ǁArmReachǁreaches__mutmut_{n}': 'the threads a query splits over: the '
       'same answers (each pair its own)' for n in (88, 90, 117, 125)},
    **{_REACH + f'ǁArmReachǁreaches__mutmut_{n}': 'dtype None: float64 normals (as given), '
       'a float asked or answer array read as the bool and int8 ones'
       for n in (19, 21, 34, 36, 127, 129)},
})
NOT_KILLED.update({
    _REACH + 'ǁArmReachǁ_base_tops__mutmut_3': "the lift's rise divided by the lift axis's "
                                               "share of the mount's z: 1 for the reference "
                                               'robot (its lift is the mount z); a tilted '
                                               'lift would tell, no test robot has one',
    _REACH + 'ǁArmReachǁ_base_tops__mutmut_4': "the lift's lower limit added, not taken: "
                                               '0 for the reference robot, whose map every '
                                               'query test uses (a map of another robot '
                                               'costs a build)',
})

_LAG = 'bpo_ros.core.command_lag.xǁCommandLagǁ'
#: _commanded_at's guards: reached only where the walk back found a command whose total
#: (then) is at most the motion, and its successor's (or the total now) above it.
_LATER = ('the walk back stops at the first command whose total is at most the motion; its '
          "successor's is above it, so the two differ and so do their times (a period of "
          '0 s adds nothing to the total): later_s > given_s wherever this runs')
_RATE = ('the rate there is the total between the command found (at most the motion) and '
         'its successor (above it) over their time apart: always positive where it is read')
EQUIVALENT.update({
    _LAG + '__init____mutmut_13': 'only differences of the totals are read (probe starts, '
                                  'the commands kept): an offset cancels',
    _LAG + '__init____mutmut_18': "an axis's moving time is read only once its probe was "
                                  'measured, which needs motion commanded there, and that '
                                  'sets it: the start value is never read',
    _LAG + '__init____mutmut_19': 'as __init____mutmut_18',
    _LAG + '__init____mutmut_7': 'record sets the command before any phase begins: the first '
                                 "advance's distance is in every probe's start and cancels",
    **{_LAG + f'_commanded_at__mutmut_{n}': _LATER for n in (9, 13, 14)},
    **{_LAG + f'_commanded_at__mutmut_{n}': _RATE for n in (18, 21, 23)},
    _LAG + '_commanded_at__mutmut_39': "the fall-back is reached only when the probe's start "
                                       'command was dropped, older than MAX_LAG_S: both '
                                       'sides are then at least MAX_LAG_S, the value taken',
    _LAG + 'measure__mutmut_111': "a measured probe's bound is never read (phase_began "
                                  'replaces the probe whole)',
    _LAG + 'measure__mutmut_17': 'sign is +1 or -1: dividing by it is multiplying',
    _LAG + 'measure__mutmut_4': "a probe's commanded and start are None together",
    _LAG + 'measure__mutmut_78': 'motion of exactly the restart threshold: a boundary of '
                                 'measure zero',
    _LAG + 'phase_began__mutmut_16': 'as measure__mutmut_4',
    _LAG + 'predicted__mutmut_1': 'a lag of 0 predicts over no time: the loop keeps nothing',
    _LAG + 'predicted__mutmut_7': 'a command given exactly at the lag back adds a step of 0 s '
                                  'and the one before it a negative one: neither is kept',
    _LAG + 'predicted__mutmut_15': 'steps are never negative and an arc of 0 s is the same '
                                   'pose',
    _LAG + 'predicted__mutmut_16': 'as predicted__mutmut_15',
    _LAG + 'record__mutmut_21': 'one more command older than MAX_LAG_S kept: the prediction '
                                'stops before it and the lag is capped at MAX_LAG_S there',
    _LAG + 'record__mutmut_24': 'as record__mutmut_21',
})
_STAGES = 'bpo_ros.core.execution_stages.xǁPlacementStagesǁ'
#: A value met exactly where the code compares with it (a time, a distance, a tolerance).
_MEASURE_ZERO = 'a boundary of measure zero'
EQUIVALENT.update({
    _STAGES + '__init____mutmut_7': 'the cancel callable is only tested for truth: None and '
                                    'False are both false',
    _STAGES + '_fresh_fix__mutmut_6': 'the fix deadline met exactly: ' + _MEASURE_ZERO,
    _STAGES + 'relocalise__mutmut_7': 'without a localiser the odometry anchor is only '
                                      'inverted (invert_floor_pose reads three elements); a '
                                      'fourth zero is never read',
    _STAGES + 'drive__mutmut_37': 'the drive timeout met exactly: ' + _MEASURE_ZERO,
    _STAGES + 'drive__mutmut_68': 'a drive of exactly 1e-6 m: ' + _MEASURE_ZERO,
    _STAGES + 'follow__mutmut_37': 'a path error of exactly the tolerance: ' + _MEASURE_ZERO,
    _STAGES + 'follow__mutmut_82': "the trajectory's end met exactly (the arm then is at its "
                                   'last sample or not, whichever the next period sees): ' +
                                   _MEASURE_ZERO,
    _STAGES + 'follow__mutmut_83': 'a final error of exactly the goal tolerance: ' + _MEASURE_ZERO,
    _STAGES + 'follow__mutmut_84': "the follow's time bound met exactly: " + _MEASURE_ZERO,
    _STAGES + 'stow__mutmut_9': 'the stow target is compared with float joint positions '
                                '(float arithmetic) and joint_move converts it to float '
                                'itself: the dtype given is never seen',
    _STAGES + 'stow__mutmut_11': 'as stow__mutmut_9',
})
_CP = 'bpo_ros.core.coverage_path.x'
_CP_RUNS = 'bpo_ros.core.coverage_path.xǁ_Runsǁ'
_CP_CASE = "numpy reads a sort's kind case-insensitively: 'STABLE' is 'stable'"
_CP_SHIFT = ("any shift longer than a line's span of intervals (extent along the passes + "
             '2 reach) plus a waypoint spacing keeps the lines apart: 1 m more always does')
_CP_ANGLE = ('the fold and the second row direction are taken modulo a quarter and a half '
             'turn: an offset of a whole period gives the same candidates')
EQUIVALENT.update({
    _CP + '__check_size__mutmut_23': 'a bound of exactly MAX_WAYPOINTS: ' + _MEASURE_ZERO,
    _CP + '__checked_inputs__mutmut_33': 'np.unique flattens the indices whatever their '
                                         'shape (reshape(None) keeps it)',
    _CP + '__checked_inputs__mutmut_36': _RESHAPE,
    **{_CP + f'__claim__mutmut_{n}': 'the line index rounds into [0, line_count - 1] '
                                     'unless the extent across is a whole number of '
                                     'spacings within 1e-9: ' + _MEASURE_ZERO
       for n in (11, 12, 20)},
    _CP + '__claim__mutmut_33': 'one more bound is never read (lines go to line_count - 1)',
    _CP + '__claim__mutmut_39': _CP_CASE,
    _CP + '__directions__mutmut_28': 'two centres exactly 1e-12 apart: ' + _MEASURE_ZERO,
    **{_CP + f'__directions__mutmut_{n}': _CP_ANGLE for n in (43, 51, 55, 63, 65)},
    _CP + '__fastest_runs__mutmut_21': 'a time exactly 1e-9 below the best: ' + _MEASURE_ZERO,
    _CP + '__onto_surface__mutmut_103': 'einsum subscripts in capitals name the same axes',
    _CP + '__onto_surface__mutmut_110': "a steep disc's plane height is computed and then "
                                        'discarded by the where: its divisor is never seen',
    **{_CP + f'__onto_surface__mutmut_{n}': 'discs farther than twice the reach weigh 0: '
                                            'asking more lines near gives the same blend'
       for n in (16, 17)},
    **{_CP + f'__onto_surface__mutmut_{n}': 'one more bound is never read'
       for n in (25, 33)},
    _CP + '__onto_surface__mutmut_36': 'a normal exactly 0.3 along w: ' + _MEASURE_ZERO,
    _CP + '__onto_surface__mutmut_41': "each line's slice to the end is rewritten by the "
                                       "lines after it; every sample's last write is its own "
                                       "line's",
    _CP + '__onto_surface__mutmut_78': "1e-12 on the closest disc's weight only keeps the sum "
                                       'from 0 where every weight is 0; minus it gives the '
                                       'same ratio there',
    **{_CP + f'__patch_frame__mutmut_{n}': _SVD + ' (axes[2] is read only with 3 centres '
                                                  'or more)' for n in (17, 19, 21)},
    **{_CP + f'__patch_frame__mutmut_{n}': 'only spread[0] and spread[1] are read; a longer '
                                           'padding changes neither'
       for n in (25, 26)},
    **{_CP + f'__patch_frame__mutmut_{n}': _MEASURE_ZERO for n in (8, 33, 37, 51, 54)},
    _CP + '__patch_frame__mutmut_40': 'the sign is +1 or -1 (0 is excluded by the 0.5 test '
                                      'before it): dividing by it is multiplying',
    _CP + '__patch_frame__mutmut_71': 'u is a unit vector: its largest component is never 0',
    _CP + '_plan_coverage_path__mutmut_20': 'a normal exactly 1e-9 long: ' + _MEASURE_ZERO,
    _CP + '_plan_coverage_path__mutmut_25': 'as _plan_coverage_path__mutmut_20',
    _CP_RUNS + '__init____mutmut_13': 'an extent across of a whole number of spacings: ' +
                                      _MEASURE_ZERO,
    **{_CP_RUNS + f'__init____mutmut_{n}': _CP_SHIFT for n in (49, 52, 53, 54)},
    **{_CP_RUNS + f'__init____mutmut_{n}': 'equal lows lie on one line; whichever comes '
                                           "first, the second's low is within the first's "
                                           'interval and opens nothing'
       for n in (57, 59)},
    _CP_RUNS + '__init____mutmut_62': _CP_CASE,
    _CP_RUNS + '__init____mutmut_75': 'a gap of exactly a waypoint spacing: ' + _MEASURE_ZERO,
    **{_CP_RUNS + f'__init____mutmut_{n}': 'forward is read only as a truth value and an '
                                           'index mask: 0.0 / 1.0 behave as False / True'
       for n in (89, 91)},
    **{_CP_RUNS + f'_pieces__mutmut_{n}': 'a run of length 0 (a disc exactly at the reach '
                                          'from a line): ' + _MEASURE_ZERO
       for n in (6, 10, 16)},
    **{_CP_RUNS + f'lines_near__mutmut_{n}': 'a disc exactly at the reach from a line: ' +
                                             _MEASURE_ZERO for n in (10, 24)},
    **{_CP_RUNS + f'lines_near__mutmut_{n}': 'a clip the per-disc count (at least 0) makes '
                                             'moot: an empty range stays empty'
       for n in (5, 18, 30)},
    _CP_RUNS + 'lines_near__mutmut_42': 'the reach asked is at least half a spacing, so every '
                                        'disc has a line within it: the count is never 0',
    _CP_RUNS + 'lines_near__mutmut_71': _CP_CASE,
})
_ENV = 'bpo_ros.core.environment.xǁOccupancyǁ'
_ENV_DTYPE = 'numpy takes dtype None as float64: the same floats'
EQUIVALENT.update({
    _ENV + '_check_size__mutmut_4': _ENV_DTYPE,
    **{_ENV + f'{name}__mutmut_{n}': _ENV_DTYPE for name in ('collides', 'grid')
       for n in (3, 5)},
    _ENV + '_field__mutmut_6': 'fields keyed to 0.01 mm instead of 0.1 mm: radii that close '
                               'build one field each instead of sharing one, each right',
    _ENV + '_field__mutmut_46': 'the clearance kept as floats instead of floored to uint8: '
                                'only a lower bound for the certification, and the exact '
                                'distance is one too',
    _ENV + '_field__mutmut_51': 'a clearance of 256 voxels wraps to 0 in uint8: those voxels '
                                'are looked up instead of certified, with the same answer',
    _ENV + '_field__mutmut_53': "a voxel centre exactly at the bound from an occupied one's: "
                                'a boundary of measure zero for skeleton samples',
})
_CP_TIES = ("numpy's default sort kept the order of equal keys in every case tried (exact "
            'grids included); only then does the order of discs at equal distances matter')
NOT_KILLED.update({
    **{_CP + f'__claim__mutmut_{n}': _CP_TIES for n in (35, 37)},
    **{_CP_RUNS + f'lines_near__mutmut_{n}': _CP_TIES for n in (67, 69)},
    _CP + '__claim__mutmut_50': ('stopping the claims at the first disc whose line has no '
                                 'free waypoint left: differs only if a later disc is '
                                 "nobody's nearest; the patches built for it moved the "
                                 "passes' direction instead (test_waypoints_go_to_their_"
                                 'nearest_disc checks the rule on two others)'),
    _CP + '__directions__mutmut_21': 'the sample of centres for the row direction (every '
                                     'second centre from 1002 instead of 1000): the median '
                                     'moves by the jitter of a few centres',
    _CP + '__fastest_runs__mutmut_22': 'ties within 1e-9 going to the later candidate: the '
                                       'same direction where the rows are the long axis; '
                                       'other ties need a patch of exactly equal times',
})
NOT_KILLED.update({
    _STAGES + '_matching_instant__mutmut_17': "the matching window's resolution (50 "
                                              'instants over the start latency instead of 21): '
                                              'the instant found moves by less than a '
                                              'window step; test_a_controller_that_starts_late '
                                              'checks it within 0.6 of the 21-instant step',
    _STAGES + '_matching_instant__mutmut_24': 'as _matching_instant__mutmut_17 (22 instants)',
})

_EXEC = 'bpo_ros.core.execution.xǁExecutionǁ'
_SWEPT = 'bpo_ros.core.execution.xǁ_SweptSoFarǁ'
_SETDIFF_DTYPE = "setdiff1d's result keeps its first argument's dtype"
EQUIVALENT.update({
    _EXEC + '_clean__mutmut_32': 'seeding the IK with the planned pose where the base stands '
                                 'exactly on it: the same map configurations, the first set '
                                 'of seeds again, the same sweep kept (ties keep the first)',
    **{_EXEC + f'_clean__mutmut_{n}': "no sweep's empty result is only setdiff1d's second "
                                      'argument: ' + _SETDIFF_DTYPE + ', and an empty float '
                                      'array removes the same nothing' for n in (41, 43)},
    _EXEC + 'run__mutmut_15': 'succeeded is only tested for truth: None and False are both '
                              'false',
    **{_EXEC + f'__init____mutmut_{n}': 'the failure flags are only tested for truth: None '
                                        'and False are both false' for n in (34, 36)},
    _EXEC + '__init____mutmut_15': "the default log's return value is never read",
    _EXEC + '__init____mutmut_33': 'run sets the record before anything records progress '
                                   '(a plan refused, or a record that cannot be read, raises '
                                   'before the try whose finally records it)',
    **{_EXEC + f'_execute_placement__mutmut_{n}': "a plan's disc indices are integers "
                                                  '(executable_plan and the message '
                                                  'conversion make them so): asarray keeps '
                                                  'an integer dtype without being told'
       for n in (19, 21)},
    _EXEC + '_execute_placement__mutmut_44': "the cleaned discs are setdiff1d's second "
                                             'argument: ' + _SETDIFF_DTYPE,
    _EXEC + '_execute_placement__mutmut_48': "fromiter's count only sizes its buffer ahead: "
                                             'the same array without it',
    **{_EXEC + f'_execute_placement__mutmut_{n}': 'a pose reached exactly the redrive distance '
                                                  'or yaw off: ' + _MEASURE_ZERO
       for n in (62, 66)},
    _SWEPT + 'update__mutmut_7': 'a waypoint exactly 1e-9 s past the time followed: ' +
                                 _MEASURE_ZERO,
    _SWEPT + 'cleaned__mutmut_1': 'as update__mutmut_7',
})
_FORMAT = 'bpo_ros.core.reachability_format.x_'
EQUIVALENT.update({
    _FORMAT + '_metadata_problem__mutmut_42': 'a placeholder of shape (1,) fails the (n, 2) '
                                              'shape test as the empty one does',
    _FORMAT + 'direction_bin__mutmut_13': 'numpy reads any negative length as the one it '
                                          'works out',
    **{_FORMAT + f'direction_bin__mutmut_{n}': 'the compiled kernel compiles a version for '
                                               'integer directions too: the same bins (the '
                                               'integer test passes either way)'
       for n in (3, 5)},
    _FORMAT + 'direction_bin_geometry__mutmut_74': 'a corner is never the centre: its cosine '
                                                   'is below 1, below either clip',
    _FORMAT + 'integrity_problem__mutmut_122': "a dtype's kind is one letter, never X",
    **{_FORMAT + f'integrity_problem__mutmut_{n}': 'any index below 0 is below 0 by any '
                                                   'axis: the same refusal'
       for n in (158, 159)},
    _FORMAT + 'integrity_problem__mutmut_181': 'astype(None) is astype(float64)',
    _FORMAT + 'integrity_problem__mutmut_19': "source None and '' both leave the prefix out",
    _FORMAT + 'integrity_problem__mutmut_44': 'a table of 6 n^2 bins per cell is a multiple '
                                              'of 3, never 2^28',
    **{_FORMAT + f'integrity_problem__mutmut_{n}': 'the grid values were checked to be numbers '
                                                   'already: the float array or the int one '
                                                   'is as finite'
       for n in (78, 80)},
    **{_FORMAT + f'read_map_file__mutmut_{n}': "allow_pickle's default is False"
       for n in (7, 9)},
    **{_FORMAT + f'write_map_file__mutmut_{n}': 'the temporary file a failed write removes '
                                                'exists (mkstemp made it; only os.replace '
                                                'moves it, and nothing fails after)'
       for n in (38, 40)},
})

_SWEEP = 'bpo_ros.core.trajectory.'
_FLOAT_POSES = ('poses are floats or numbers PlacementIk and the map query make floats '
                "of: asarray's dtype changes nothing they compute")
EQUIVALENT.update({
    **{_SWEEP + f'x_build_arm_trajectory__mutmut_{n}': 'start_q of numbers: the same joint '
                                                       'values, as ints or floats'
       for n in (5, 7)},
    _SWEEP + 'x_build_arm_trajectory__mutmut_9': 'reshape(-2) is reshape(-1)',
    **{_SWEEP + f'x_build_arm_trajectory__mutmut_{n}': 'reachable as given: subset and '
                                                       'flatnonzero read 0 and 1 as False and '
                                                       'True (subset makes it bool)'
       for n in (18, 20)},
    _SWEEP + 'xǁ_Segmentsǁtool_move__mutmut_16': "a move's first chord is zero only where "
                                                 'all are: joint lines are evenly spaced, a '
                                                 "strip's waypoints distinct",
    _SWEEP + 'xǁ_Segmentsǁtool_move__mutmut_18': 'a move exactly 1e-12 long: ' + _MEASURE_ZERO,
    **{_SWEEP + f'xǁ_Segmentsǁsweep_strips__mutmut_{n}': 'a mark of no segment (index below '
                                                         '0) is timed 0.0 whatever its index '
                                                         'and time (sample_segments)'
       for n in (129, 130)},
    **{_SWEEP + f'x__seed_sets__mutmut_{n}': _FLOAT_POSES for n in (31, 33)},
    **{_SWEEP + f'x_plan_sweep__mutmut_{n}': _FLOAT_POSES for n in (10, 12, 23, 25)},
    **{_SWEEP + f'x_plan_sweep__mutmut_{n}': 'disc indices are integers: asarray keeps '
                                             'their integer dtype without being told'
       for n in (4, 6)},
    **{_SWEEP + f'x_plan_sweep__mutmut_{n}': 'a list of Python bools is a bool array '
                                             'without being told'
       for n in (63, 65)},
})

_PATH_IK = 'bpo_ros.core.trajectory_ik.'
_BOUNDARY_1E9 = 'a joint exactly 1e-9 rad past a limit: ' + _MEASURE_ZERO
_TIERS = ("DiscIk.solve_tiers takes its tolerances as arguments: the options' position "
          'tolerance is never read on this path')
EQUIVALENT.update({
    _PATH_IK + 'x_hover__mutmut_47': 'a hover step exactly max_step_rad: ' + _MEASURE_ZERO,
    **{_PATH_IK + f'x_solve_path_ik__mutmut_{n}': 'seeds are numbers: float or not, the same '
                                                  'values (and NaN needs float already)'
       for n in (4, 6)},
    **{_PATH_IK + f'xǁPlacementIkǁ__init____mutmut_{n}': _FLOAT_POSES for n in (4, 6)},
    _PATH_IK + 'xǁPlacementIkǁ__init____mutmut_8': 'reshape(-2) is reshape(-1)',
    **{_PATH_IK + f'xǁPlacementIkǁ__init____mutmut_{n}': _TIERS for n in (28, 30, 32, 33)},
    _PATH_IK + 'xǁPlacementIkǁ__init____mutmut_50': 'a range exactly 1e-9 short of a turn: ' +
                                                    _MEASURE_ZERO,
    **{_PATH_IK + f'xǁPlacementIkǁnearest_turn__mutmut_{n}': _BOUNDARY_1E9 for n in (14, 17)},
    **{_PATH_IK + f'xǁPlacementIkǁstrip_turns__mutmut_{n}': _BOUNDARY_1E9 for n in (19, 22)},
    _PATH_IK + 'xǁ_PathSolverǁbranches__mutmut_17': 'seeds exactly 1 rad apart: ' +
                                                    _MEASURE_ZERO,
    _PATH_IK + 'xǁ_PathSolverǁ_solve_run__mutmut_25': 'a look every CANCEL_BLOCK_WAYPOINTS '
                                                      'waypoints either way, in another phase',
    _PATH_IK + 'xǁ_PathSolverǁ_solve_run__mutmut_57': 'a step exactly max_step_rad: ' +
                                                      _MEASURE_ZERO,
    **{_PATH_IK + f'xǁ_PathSolverǁrun_from__mutmut_{n}': 'seeds are float arrays: the same '
                                                         'bytes, the same cache key'
       for n in (3, 5)},
})

_SPLIT = 'bpo_ros.core.collision_split.'
_ROUND_KIND = ("a kind other than 'arm' and 'other' is compared with neither: any name is "
               "'round'")
_AXIS_EDGE = "an axis's z exactly 1e-9 from 1: " + _MEASURE_ZERO
_CENTRE_XY = "only the centre's x and y are read: [:4] reads the same"
_FIRST_COLLISION = ('computeCollisions stopping at the first colliding pair or not: the '
                    'same answer, whether any pair collides')
EQUIVALENT.update({
    _SPLIT + 'x__highest_point__mutmut_3': 'z * -1.0 and z / -1.0 are the same double',
    _SPLIT + 'x__round_about_axis__mutmut_4': _CENTRE_XY,
    _SPLIT + 'x__round_about_axis__mutmut_36': _AXIS_EDGE,
    **{_SPLIT + f'x_lowest_point__mutmut_{n}': "a sphere's AABB radius is its radius: the "
                                               'fallback gives the same lowest point'
       for n in (10, 11, 12)},
    _SPLIT + 'x_split_collisions__mutmut_13': 'the arm joints are not read (the mount and '
                                              'the parts below it are placed by the lift '
                                              'alone): NaN for them changes nothing',
    **{_SPLIT + f'x_split_collisions__mutmut_{n}': _ROUND_KIND for n in (48, 49, 50)},
    **{_SPLIT + f'xǁQueryCollisionsǁfree__mutmut_{n}': _FIRST_COLLISION
       for n in (22, 28, 29)},
})

#: What the tests need: the package, the config and the core's unit tests.
_TREE = ('bpo_ros', 'config', 'test/__init__.py', 'test/conftest.py', 'test/data', 'test/core',
         'test/nodes', 'pytest.ini')


def _dotted(module: str) -> str:
    """Return ``module`` under bpo_ros, dotted: a bare name is the core's (nodes.x a node's)."""
    return module if '.' in module else f'core.{module}'


def _source(module: str) -> str:
    """Return ``module``'s file, from the tree's root (bpo_ros/core/x.py)."""
    return 'bpo_ros/' + _dotted(module).replace('.', '/') + '.py'


def copy_tree(destination: Path, commit: str | None = None):
    """
    Copy what the tests need into ``destination``: of the work tree, or of ``commit``.

    A commit's files come from ``git archive`` (the work tree is not touched): other
    sessions' uncommitted edits in the shared tree are then left out of the run.
    """
    if commit is not None:
        archive = subprocess.run(['git', '-C', str(ROOT), 'archive', '--format=tar', commit,
                                  *_TREE], check=True, capture_output=True).stdout
        subprocess.run(['tar', '-x', '-C', str(destination)], input=archive, check=True)
        return
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc')
    for name in _TREE:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, destination / name, ignore=ignore)
        else:
            (destination / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(ROOT / name, destination / name)


def write_config(destination: Path, module: str, tests: list[str]):
    lines = ['[mutmut]', 'source_paths = bpo_ros',
             f'only_mutate = {_source(module)}',
             'pytest_add_cli_args_test_selection =']
    lines += [f'    {test}' for test in tests]
    # A mutant that loops for ever (the fronts' peeling never ending) is stopped after
    # multiplier x (its tests' time + constant) of wall time: mutmut's 15 x (t + 1 s)
    # made that 70 s a mutant here; 3 x (t + 1 s) stopped equivalent mutants (< and <=
    # on a random draw) of a loaded machine, whose pytest start-up alone takes seconds.
    # The config folder too: tests compare config/*.yaml with the parameter tables.
    lines += ['also_copy =', '    config']
    lines += ['pytest_add_cli_args =', '    -p', '    no:cacheprovider',
              'use_git_change_detection = false', 'timeout_multiplier = 4.0',
              'timeout_constant = 5.0', '']
    (destination / 'setup.cfg').write_text('\n'.join(lines))


def _environment_first_on_path(directory: Path) -> dict:
    """Return this environment with ``directory`` first on PYTHONPATH."""
    inherited = [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(directory)] + inherited))


def mutmut(directory: Path, *arguments) -> str:
    # The tree first; then what the environment had (the interface package's install,
    # which the node modules' tests import).
    environment = _environment_first_on_path(directory)
    result = subprocess.run([sys.executable, '-m', 'mutmut', *arguments], cwd=directory,
                            env=environment, capture_output=True, text=True)
    if result.returncode:
        raise RuntimeError(f'mutmut {" ".join(arguments)} failed:\n{result.stdout}\n'
                           f'{result.stderr}')
    return result.stdout


def run_target(name: str, jobs: int, keep: Path | None, commit: str | None = None,
               only: list[str] | None = None) -> tuple[Counter, list[str]]:
    module, globs, tests = TARGETS[name]
    globs = only or globs
    directory = Path(tempfile.mkdtemp(prefix=f'bpo_mutation_{name}_'))
    try:
        copy_tree(directory, commit)
        write_config(directory, module, tests)
        patterns = [f'bpo_ros.{_dotted(module)}.' + (glob.lstrip('*') or '*') for glob in globs]
        mutmut(directory, 'run', '--max-children', str(jobs), *patterns)
        listing = mutmut(directory, 'results', '--all', 'true')
        statuses = {}
        for line in listing.splitlines():
            found = re.match(r'\s*(\S+): (.+)$', line)
            if found and any(re.fullmatch(_regex(p), found[1]) for p in patterns):
                statuses[found[1]] = found[2].strip()
        survivors = sorted(m for m, s in statuses.items() if s == 'survived')
        for mutant in _killed_by_whole_selection(directory, tests, survivors, jobs):
            statuses[mutant] = 'killed by the whole selection'
        survivors = sorted(m for m, s in statuses.items() if s == 'survived')
        diffs = [mutmut(directory, 'show', m) for m in survivors]
        # Timed-out mutants count as caught; their changed lines are printed so that a
        # slow equivalent one (a loaded machine) can be told from a real endless loop.
        for mutant in sorted(m for m, s in statuses.items() if s == 'timeout'):
            changed = [line for line in mutmut(directory, 'show', mutant).splitlines()
                       if line[:1] in '+-' and line[:3] not in ('+++', '---')]
            print(f'  timeout {mutant}: {" | ".join(changed)}', flush=True)
        return Counter(statuses.values()), list(zip(survivors, diffs))
    finally:
        if keep is None:
            shutil.rmtree(directory, ignore_errors=True)
        else:
            shutil.move(str(directory), str(keep / directory.name))


def _killed_by_whole_selection(directory: Path, tests: list[str], survivors: list[str],
                               jobs: int) -> list[str]:
    """
    Return the survivors a run of the target's whole test selection kills.

    mutmut runs a mutant against the tests its stats saw call the mutated function, and it
    gives a function's calls to the test during whose run (setup included) they happened:
    a fixture a module shares is built in its first test's setup, so the module's other
    tests never count as calling what the fixture called, and their checks never run on
    its mutants (trajectory: 4 of 6 such survivors tried by hand failed the whole
    test_trajectory). Each survivor is run here against all the target's tests, the mutant
    chosen as mutmut chooses it (``MUTANT_UNDER_TEST``), ``jobs`` at a time.
    """
    if not survivors:
        return []

    def run(mutant: str, timeout_s: float | None = None) -> tuple[bool, float]:
        environment = dict(_environment_first_on_path(directory / 'mutants'),
                           MUTANT_UNDER_TEST=mutant)
        started = time.monotonic()
        try:
            code = subprocess.run([sys.executable, '-m', 'pytest', '-x', '-q', '-p',
                                   'no:cacheprovider', *tests], cwd=directory / 'mutants',
                                  env=environment, capture_output=True,
                                  timeout=timeout_s).returncode
        except subprocess.TimeoutExpired:
            code = -1       # as mutmut counts one past its limit: caught
        return code != 0, time.monotonic() - started
    failed, unmutated_s = run('')
    if failed:
        raise RuntimeError(f'the tests {tests} fail on the unmutated code in {directory}')
    limit = 4.0 * unmutated_s + 60.0
    with concurrent.futures.ThreadPoolExecutor(max(1, jobs)) as pool:
        outcomes = list(pool.map(lambda mutant: run(mutant, limit)[0], survivors))
    return [mutant for mutant, killed in zip(survivors, outcomes) if killed]


def _regex(glob: str) -> str:
    return re.escape(glob).replace(r'\*', '.*')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('targets', nargs='*', metavar='target',
                        help=f'of {", ".join(TARGETS)} (default: all)')
    parser.add_argument('--jobs', type=int, default=2, help='mutants run at once (default 2)')
    parser.add_argument('--keep', type=Path, help='move each run directory here (mutmut '
                        'browse / show work there)')
    parser.add_argument('--commit', help='mutate and test this commit (git archive) instead '
                        "of the work tree, e.g. HEAD: leaves other sessions' uncommitted "
                        'edits out')
    parser.add_argument('--only', nargs='+', metavar='GLOB', help='mutate only these '
                        "mutant-name globs of the target (e.g. '*nsga2_runs*'): a quick "
                        'check of new tests, not a score')
    parser.add_argument('--list', action='store_true', help='print the targets and exit')
    arguments = parser.parse_args(argv)
    unknown = sorted(set(arguments.targets) - set(TARGETS))
    if unknown:
        parser.error(f'unknown target(s) {unknown}; known: {", ".join(TARGETS)}')
    arguments.targets = arguments.targets or list(TARGETS)
    if arguments.list:
        for name, (module, globs, tests) in TARGETS.items():
            print(f'{name}: {_source(module)} {" ".join(globs)}; '
                  f'tests {" ".join(tests)}')
        return 0
    rows = []
    for name in arguments.targets:
        start = time.monotonic()
        counts, survivors = run_target(name, arguments.jobs, arguments.keep,
                                       arguments.commit, arguments.only)
        minutes = (time.monotonic() - start) / 60
        total = sum(counts.values())
        caught = counts['killed'] + counts['timeout'] + counts['killed by the whole selection']
        score = 100.0 * caught / total if total else float('nan')
        rows.append((name, counts, total, score,
                     sum(mutant in EQUIVALENT for mutant, _ in survivors), minutes))
        print(f'{name}: {score:.1f} % of {total} mutants killed '
              f'({dict(sorted(counts.items()))}, {minutes:.1f} min)', flush=True)
        for mutant, diff in survivors:
            verdict = EQUIVALENT.get(mutant) or (
                f'NOT KILLED, judged not equivalent: {NOT_KILLED[mutant]}'
                if mutant in NOT_KILLED else 'NOT JUDGED: a test may be missing')
            print(f'  survived {mutant}: {verdict}\n' +
                  '\n'.join('    ' + line for line in diff.strip().splitlines()[2:]))
    print('\ntarget               mutants  killed  survived  timeout  score  (wall time)')
    for name, counts, total, score, equivalent, minutes in rows:
        caught = counts['killed'] + counts['timeout'] + counts['killed by the whole selection']
        judged = 100.0 * caught / (total - equivalent) if total > equivalent else float('nan')
        killed = counts['killed'] + counts['killed by the whole selection']
        print(f'{name:20s} {total:7d} {killed:7d} {counts["survived"]:9d} '
              f'{counts["timeout"]:8d}  {score:5.1f} %  ({minutes:.1f} min)'
              + (f'  ({equivalent} judged equivalent: {judged:.1f} % of the rest)'
                 if equivalent else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())

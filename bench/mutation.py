"""
Mutation testing of the core's deciding parts: how many planted bugs the unit tests catch.

    nice -n 19 python bench/mutation.py                    # every target (about 15 min)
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
"""

import argparse
from collections import Counter
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
import tempfile

ROOT = Path(__file__).resolve().parents[1]

#: Fast unit tests of the deciding parts (no whole plans).
UNIT_TESTS = ['test/core/test_inverse_kinematics.py', 'test/core/test_verification.py',
              'test/core/test_objectives.py']

#: NSGA-II, greedy cover and the selection's oracles (brute-force Pareto fronts, hand-computed
#: crowding distances) against the optimization modules' mutants.
OPTIMIZATION_TESTS = ['test/core/test_optimization.py', 'test/core/test_optimization_oracles.py',
                      'test/core/test_objectives.py', 'test/core/test_parallel_runs.py']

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
    # The pipeline's stage logic: the front's filter, the choice, a set's plan and the
    # result's summary, against the fast stage tests (plan() itself is run by the
    # whole-plan tests: minutes a mutant, so they are deselected here).
    'pipeline': ('pipeline', ['*x__non_dominated__*', '*x_select__*', '*x__plan_of_set__*',
                              '*xǁPlanningResultǁsummary__*'],
                 ['test/core/test_pipeline_stages.py', '-k', 'not whole_plan']),
}

#: Surviving mutants judged equivalent (same behaviour for every input the code can
#: receive, or differing only on a boundary of measure zero), by mutant name: why.
#: The names are those of mutmut and shift when a function changes: judge again.
_IK = 'bpo_ros.core.inverse_kinematics.xǁDiscIkǁ'
EQUIVALENT = {
    _IK + '__init____mutmut_27': 'no joint range is exactly 2 pi - 1e-9: > and >= agree',
    _IK + '__init____mutmut_31': 'real joint ranges are over 1 rad or under a turn',
    _IK + '__init____mutmut_40': 'the aim is a margin; the cone decides success',
    _IK + '_limit__mutmut_24': 'q == low: the wrap gives low itself',
    _IK + '_limit__mutmut_25': 'q == high: the wrap gives low, the same pose for a wrapping joint',
    _IK + 'solve__mutmut_14': 'seeds are float arrays; asarray of them is float either way',
    _IK + 'solve__mutmut_16': 'as _14',
    _IK + 'solve__mutmut_5': 'as _14, for the direction (divided by its norm: float anyway)',
    _IK + 'solve__mutmut_7': 'as _5',
    _IK + 'solve__mutmut_129': 'a step exactly max_step_rad is scaled by 1',
    _IK + 'solve__mutmut_152': 'a unit-vector cosine is never below -1 by more than rounding',
    _IK + 'solve__mutmut_158': 'as _152',
    _IK + 'solve__mutmut_162': 'an error exactly at the tolerance: a boundary of measure zero',
    _IK + 'solve__mutmut_163': 'as _162, for the angle',
    _IK + 'solve__mutmut_172': 'stop_at_first_collision: speed, not answer',
    _IK + 'solve__mutmut_178': 'as _172',
    _IK + 'solve__mutmut_179': 'as _172',
    _IK + 'solve__mutmut_195': 'ties in the miss distance: either miss is as good',
    _IK + 'solve__mutmut_42': 'the early stop at exactly half the tolerance: measure zero',
    _IK + 'solve__mutmut_45': 'as _42, for the aim angle',
    _IK + 'solve__mutmut_46': 'a 1e-9 rad slack of the early stop; the final check decides',
    _IK + 'solve__mutmut_57': 'angle == aim: the rotation error is zero either way',
    _IK + 'solve__mutmut_58': 'norm == 1e-9 exactly: measure zero',
    _IK + 'solve__mutmut_64': 'angle == aim with opposite vectors cannot occur (aim < 180 deg)',
    _IK + 'solve__mutmut_70': 'any axis across the approach works; the error is renormalised',
    _IK + 'solve__mutmut_74': 'as _58',
    _IK + 'solve__mutmut_81': 'as _70',
    _IK + 'solve__mutmut_82': 'as _70',
    _IK + 'solve__mutmut_83': 'as _70',
}
_GREEDY = 'bpo_ros.core.optimization.x_greedy_cover__mutmut_'
EQUIVALENT.update({
    _GREEDY + '4': 'astype(None) is float64',
    _GREEDY + '33': 'a chosen placement gains 0 (its discs are covered): never the argmax '
                    'of a positive gain, and with nothing else left the gain test stops',
    _GREEDY + '34': 'as _33',
    _GREEDY + '53': 'any negative mark is below every gain (>= 0)',
    _GREEDY + '107': 'as _53, in the swaps',
    _GREEDY + '64': 'covered_area([]) by the array path is 0.0 as well',
    _GREEDY + '72': 'None is falsy like False',
    _GREEDY + '81': 'reach[[]].any(axis=0) is all False, as the zeros are',
    _GREEDY + '85': 'float zeros are False in np.where(rest, ...)',
    _GREEDY + '87': 'as _85',
    _GREEDY + '102': 'the others gain 0 over the rest they cover: never a strict gain',
    _GREEDY + '103': 'as _102',
    _GREEDY + '111': 'a gain exactly 1e-12 above what the slot adds: measure zero',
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
    _PIPELINE + 'x_select__mutmut_23': 'as _21',
})


def copy_tree(destination: Path):
    """Copy what the tests need (the package, the tests, the config) into ``destination``."""
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc')
    for name in ('bpo_ros', 'config'):
        shutil.copytree(ROOT / name, destination / name, ignore=ignore)
    (destination / 'test').mkdir()
    for name in ('__init__.py', 'conftest.py'):
        shutil.copy(ROOT / 'test' / name, destination / 'test' / name)
    shutil.copytree(ROOT / 'test' / 'data', destination / 'test' / 'data', ignore=ignore)
    shutil.copytree(ROOT / 'test' / 'core', destination / 'test' / 'core', ignore=ignore)
    shutil.copy(ROOT / 'pytest.ini', destination / 'pytest.ini')


def write_config(destination: Path, module: str, tests: list[str]):
    lines = ['[mutmut]', 'source_paths = bpo_ros', f'only_mutate = bpo_ros/core/{module}.py',
             'pytest_add_cli_args_test_selection =']
    lines += [f'    {test}' for test in tests]
    lines += ['pytest_add_cli_args =', '    -p', '    no:cacheprovider',
              'use_git_change_detection = false', '']
    (destination / 'setup.cfg').write_text('\n'.join(lines))


def mutmut(directory: Path, *arguments) -> str:
    environment = dict(os.environ, PYTHONPATH=str(directory))
    result = subprocess.run([sys.executable, '-m', 'mutmut', *arguments], cwd=directory,
                            env=environment, capture_output=True, text=True)
    if result.returncode:
        raise RuntimeError(f'mutmut {" ".join(arguments)} failed:\n{result.stdout}\n'
                           f'{result.stderr}')
    return result.stdout


def run_target(name: str, jobs: int, keep: Path | None) -> tuple[Counter, list[str]]:
    module, globs, tests = TARGETS[name]
    directory = Path(tempfile.mkdtemp(prefix=f'bpo_mutation_{name}_'))
    try:
        copy_tree(directory)
        write_config(directory, module, tests)
        patterns = [f'bpo_ros.core.{module}.' + (glob.lstrip('*') or '*') for glob in globs]
        mutmut(directory, 'run', '--max-children', str(jobs), *patterns)
        listing = mutmut(directory, 'results', '--all', 'true')
        statuses = {}
        for line in listing.splitlines():
            found = re.match(r'\s*(\S+): (.+)$', line)
            if found and any(re.fullmatch(_regex(p), found[1]) for p in patterns):
                statuses[found[1]] = found[2].strip()
        survivors = sorted(m for m, s in statuses.items() if s == 'survived')
        diffs = [mutmut(directory, 'show', m) for m in survivors]
        return Counter(statuses.values()), list(zip(survivors, diffs))
    finally:
        if keep is None:
            shutil.rmtree(directory, ignore_errors=True)
        else:
            shutil.move(str(directory), str(keep / directory.name))


def _regex(glob: str) -> str:
    return re.escape(glob).replace(r'\*', '.*')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('targets', nargs='*', metavar='target',
                        help=f'of {", ".join(TARGETS)} (default: all)')
    parser.add_argument('--jobs', type=int, default=2, help='mutants run at once (default 2)')
    parser.add_argument('--keep', type=Path, help='move each run directory here (mutmut '
                        'browse / show work there)')
    parser.add_argument('--list', action='store_true', help='print the targets and exit')
    arguments = parser.parse_args(argv)
    unknown = sorted(set(arguments.targets) - set(TARGETS))
    if unknown:
        parser.error(f'unknown target(s) {unknown}; known: {", ".join(TARGETS)}')
    arguments.targets = arguments.targets or list(TARGETS)
    if arguments.list:
        for name, (module, globs, tests) in TARGETS.items():
            print(f'{name}: bpo_ros/core/{module}.py {" ".join(globs)}; tests {" ".join(tests)}')
        return 0
    rows = []
    for name in arguments.targets:
        counts, survivors = run_target(name, arguments.jobs, arguments.keep)
        total = sum(counts.values())
        caught = counts['killed'] + counts['timeout']
        score = 100.0 * caught / total if total else float('nan')
        rows.append((name, counts, total, score,
                     sum(mutant in EQUIVALENT for mutant, _ in survivors)))
        print(f'{name}: {score:.1f} % of {total} mutants killed '
              f'({dict(sorted(counts.items()))})', flush=True)
        for mutant, diff in survivors:
            verdict = EQUIVALENT.get(mutant, 'NOT JUDGED: a test may be missing')
            print(f'  survived {mutant}: {verdict}\n' +
                  '\n'.join('    ' + line for line in diff.strip().splitlines()[2:]))
    print('\ntarget               mutants  killed  survived  timeout  score')
    for name, counts, total, score, equivalent in rows:
        caught = counts['killed'] + counts['timeout']
        judged = 100.0 * caught / (total - equivalent) if total > equivalent else float('nan')
        print(f'{name:20s} {total:7d} {counts["killed"]:7d} {counts["survived"]:9d} '
              f'{counts["timeout"]:8d}  {score:5.1f} %'
              + (f'  ({equivalent} judged equivalent: {judged:.1f} % of the rest)'
                 if equivalent else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())

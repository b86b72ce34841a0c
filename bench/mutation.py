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

#: name: (module, mutant-name globs, tests).
TARGETS = {
    'inverse_kinematics': ('inverse_kinematics', ['*'], UNIT_TESTS),
    'verification': ('verification', ['*'], UNIT_TESTS),
    'objectives': ('objectives', ['*'], UNIT_TESTS),
    # Selection and filtering: the greedy seeds, repair, mating and environmental selection.
    'optimization': ('optimization', ['*'], UNIT_TESTS),
    # The pipeline's stage logic: the front's filter, the choice, a set's plan, and the
    # environment check's bookkeeping (plan() itself is run by the whole-plan tests).
    'pipeline': ('pipeline', ['*x__non_dominated__*', '*x_select__*', '*x__plan_of_set__*',
                              '*x__covered_area__*'],
                 UNIT_TESTS + ['test/core/test_pipeline.py']),
}

#: Surviving mutants judged equivalent (same behaviour for every input the code can
#: receive), by mutant name: why.
EQUIVALENT = {}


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
    parser.add_argument('targets', nargs='*', default=list(TARGETS), choices=list(TARGETS),
                        metavar='target', help=f'of {", ".join(TARGETS)} (default: all)')
    parser.add_argument('--jobs', type=int, default=2, help='mutants run at once (default 2)')
    parser.add_argument('--keep', type=Path, help='move each run directory here (mutmut '
                        'browse / show work there)')
    parser.add_argument('--list', action='store_true', help='print the targets and exit')
    arguments = parser.parse_args(argv)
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
        rows.append((name, counts, total, score))
        print(f'{name}: {score:.1f} % of {total} mutants killed '
              f'({dict(sorted(counts.items()))})', flush=True)
        for mutant, diff in survivors:
            verdict = EQUIVALENT.get(mutant, 'NOT JUDGED: a test may be missing')
            print(f'  survived {mutant}: {verdict}\n' +
                  '\n'.join('    ' + line for line in diff.strip().splitlines()[2:]))
    print('\ntarget               mutants  killed  survived  timeout  score')
    for name, counts, total, score in rows:
        equivalent = sum(1 for m in EQUIVALENT if m.startswith(f'bpo_ros.core.{name}.'))
        print(f'{name:20s} {total:7d} {counts["killed"]:7d} {counts["survived"]:9d} '
              f'{counts["timeout"]:8d}  {score:5.1f} %'
              + (f'  ({equivalent} survivors judged equivalent)' if equivalent else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())

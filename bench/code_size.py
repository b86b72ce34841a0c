"""
Modules and functions longer than issue 11's limits (about 450 and 60 lines).

    python bench/code_size.py                      # bpo_ros/core and bpo_ros/nodes
    python bench/code_size.py bpo_ros/core --function-lines 60 --module-lines 450

A function's length runs from its ``def`` line to its last line, docstring and nested
functions included; the lines of code beside it leave the docstring out (a function whose
code is short but whose parameters are documented at length is not long). For each
function whose code is over the limit it says whether its docstring gives a reason for
the length: a sentence with "on purpose" (the form the core's docstrings use, e.g.
"One function on purpose: ...").
"""

import argparse
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def long_functions(path: Path, limit: int):
    """Yield (line, qualified name, length, code lines, reason) of functions with long code."""
    tree = ast.parse(path.read_text(), filename=str(path))

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f'{prefix}{child.name}'
                if not isinstance(child, ast.ClassDef):
                    length = child.end_lineno - child.lineno + 1
                    first = child.body[0]
                    documented = isinstance(first, ast.Expr) and \
                        isinstance(getattr(first, 'value', None), ast.Constant) and \
                        isinstance(first.value.value, str)
                    code = length - (first.end_lineno - first.lineno + 1 if documented else 0)
                    if code > limit:
                        reason = 'on purpose' in (ast.get_docstring(child) or '')
                        yield child.lineno, name, length, code, reason
                yield from visit(child, name + '.')

    yield from visit(tree, '')


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('folders', nargs='*', default=['bpo_ros/core', 'bpo_ros/nodes'])
    parser.add_argument('--function-lines', type=int, default=60)
    parser.add_argument('--module-lines', type=int, default=450)
    arguments = parser.parse_args()
    files = sorted(path for folder in arguments.folders
                   for path in (ROOT / folder).rglob('*.py'))
    print(f'modules over {arguments.module_lines} lines:')
    for path in files:
        lines = len(path.read_text().splitlines())
        if lines > arguments.module_lines:
            print(f'  {path.relative_to(ROOT)}  {lines}')
    print(f'functions with over {arguments.function_lines} lines of code (lines in all, of '
          'code; reason: the docstring says why):')
    for path in files:
        for line, name, length, code, reason in long_functions(path, arguments.function_lines):
            print(f'  {path.relative_to(ROOT)}:{line}  {name}  {length}, {code}  '
                  f'{"reason given" if reason else "NO REASON"}')


if __name__ == '__main__':
    main()

"""
A table of node parameters, declared once: name, default (its type), meaning, range.

Each node's table (the planner's in :mod:`bpo_ros.core.config`, the execution's in
:mod:`bpo_ros.core.execution_config`) is one :class:`ParameterTable`: the node declares
every entry as a ROS parameter with a descriptor built from it, values are checked
against it, and the node's ``config/*.yaml`` file is generated from it (a test keeps the
two equal).
"""

from dataclasses import dataclass
import math
import os
from pathlib import Path
import sys

from bpo_ros.core.errors import ConfigurationError
import yaml


@dataclass(frozen=True)
class Parameter:
    """One parameter: dotted name, default (its type is the parameter's), meaning, range."""

    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    #: A float array whose length must be a multiple of this (0: any length).
    group: int = 0
    read_only: bool = False


class ParameterTable:
    """The parameters of one node, with their checks and their parameter file."""

    def __init__(self, node: str, parameters: tuple[Parameter, ...],
                 finite_lists: bool = True, list_noun: str = 'values'):
        """
        Hold a node's parameters.

        :param finite_lists: refuse a non-finite number in a list here; False leaves it to
            the options the values become (the planner's name the box or vector it is in).
        :param list_noun: what a list's entries are called in the length message.
        """
        self.node = node
        self.parameters = parameters
        self.finite_lists = finite_lists
        self.list_noun = list_noun
        self._by_name = {p.name: p for p in parameters}

    def __iter__(self):
        return iter(self.parameters)

    def __len__(self) -> int:
        return len(self.parameters)

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def check(self, name: str, value, source: str = 'parameter'):
        """Validate one value; return it converted to the default's type."""
        if name not in self._by_name:
            raise ConfigurationError(f'{source}: unknown parameter {name!r} of {self.node}')
        spec = self._by_name[name]
        default = spec.default
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigurationError(f'{source}: {name} = {value!r}; expected true or false')
            return value
        if isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigurationError(f'{source}: {name} = {value!r}; expected a whole number')
        elif isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value):
                raise ConfigurationError(f'{source}: {name} = {value!r}; expected a finite '
                                         'number')
            value = float(value)
        elif isinstance(default, str):
            if not isinstance(value, str):
                raise ConfigurationError(f'{source}: {name} = {value!r}; expected text')
        elif isinstance(default, list):
            kinds = (str,) if default and isinstance(default[0], str) else (int, float)
            if not isinstance(value, (list, tuple)) or not all(
                    isinstance(v, kinds) and not isinstance(v, bool) for v in value):
                what = 'text' if kinds == (str,) else 'numbers'
                raise ConfigurationError(f'{source}: {name} = {value!r}; expected a list of '
                                         f'{what}')
            if kinds != (str,):
                value = [float(v) for v in value]
                if self.finite_lists and not all(math.isfinite(v) for v in value):
                    raise ConfigurationError(f'{source}: {name} = {value!r}; expected finite '
                                             'numbers')
            else:
                value = list(value)
            if spec.group and len(value) % spec.group:
                raise ConfigurationError(f'{source}: {name} has {len(value)} {self.list_noun}; '
                                         f'expected a multiple of {spec.group}')
        if spec.low is not None and not spec.low <= value <= spec.high:
            raise ConfigurationError(
                f'{source}: {name} = {value!r}; expected a value in [{spec.low}, {spec.high}]')
        if spec.choices and value not in spec.choices:
            raise ConfigurationError(
                f'{source}: {name} = {value!r}; expected one of {", ".join(spec.choices)}')
        return value

    def defaults(self) -> dict:
        """Every parameter at its default."""
        return {p.name: (list(p.default) if isinstance(p.default, list) else p.default)
                for p in self.parameters}

    def load_file(self, path: str | Path) -> dict:
        """
        Read ``<node>: ros__parameters:`` (or ``/**:``) of a ROS parameter file, flattened.

        :raises ConfigurationError: unreadable file, unknown names, bad values (named with
            the file).
        """
        path = Path(path)
        try:
            content = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as error:
            raise ConfigurationError(f'cannot read parameter file {path}: {error}') from None
        if not isinstance(content, dict):
            raise ConfigurationError(f'{path}: expected "{self.node}: ros__parameters: ..."')
        values = {}
        for key in ('/**', self.node, f'/{self.node}'):
            section = content.get(key)
            if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
                values.update(flatten(section['ros__parameters']))
        if not values and content:
            raise ConfigurationError(f'{path}: no "{self.node}: ros__parameters:" section')
        return {name: self.check(name, value, str(path)) for name, value in values.items()
                if name != 'use_sim_time'}

    def file_text(self, header: list[str]) -> str:
        """Write the table as a ROS parameter file with every default (``header``: comments)."""
        lines = [f'# {line}'.rstrip() for line in header]
        lines += [f'{self.node}:', '  ros__parameters:']
        section, done = None, set()
        for spec in self.parameters:
            group, _, key = spec.name.rpartition('.')
            indent = '      ' if group else '    '
            if group and group != section:
                if group in done:
                    # YAML would keep only the last block of a repeated key.
                    raise ValueError(f'{self.node}: parameters of group {group!r} are not '
                                     'contiguous in the table')
                section = group
                done.add(group)
                lines.append(f'    {group}:')
            elif not group and section is not None:
                raise ValueError(f'{self.node}: {spec.name} follows group {section!r}; put '
                                 'ungrouped parameters first')
            notes = spec.description
            if spec.low is not None:
                notes += f' [{spec.low} .. {spec.high}]'
            if spec.choices:
                notes += f' ({" | ".join(spec.choices)})'
            if spec.read_only:
                notes += ' (read at start)'
            lines += [f'{indent}# {notes}', f'{indent}{key}: {_yaml_value(spec.default)}']
        return '\n'.join(lines) + '\n'


def _yaml_value(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, list):
        return '[' + ', '.join(_yaml_value(v) for v in value) + ']'
    return str(value)


def flatten(tree: dict, prefix: str = '') -> dict:
    """Nested mappings -> one mapping of dotted names."""
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten(value, f'{name}.'))
        else:
            flat[name] = value
    return flat


def cache_root() -> Path:
    """
    Return the directory under which bpo_ros keeps its maps and the nodes' data.

    ``$BPO_ROS_CACHE``, else ``$XDG_CACHE_HOME/bpo_ros``, else ``~/.cache/bpo_ros``.
    """
    return Path(os.environ.get('BPO_ROS_CACHE') or os.path.join(
        os.environ.get('XDG_CACHE_HOME') or os.path.expanduser('~/.cache'), 'bpo_ros'))


#: The source tree's config directory (installed: ``<prefix>/share/bpo_ros/config``).
SOURCE_CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'


def shipped_config_file(name: str) -> Path | None:
    """
    Return the shipped ``config/<name>``: of the source tree, else of the installed package.

    The source tree's is in :data:`SOURCE_CONFIG_DIR`; the installed one is
    ``<prefix>/share/bpo_ros/config/<name>`` of the first prefix in ``$AMENT_PREFIX_PATH``
    that has it (where ament_index finds the package), or of ``sys.prefix``. None if there
    is none.
    """
    source = SOURCE_CONFIG_DIR / name
    if source.is_file():
        return source
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        installed = Path(prefix) / 'share' / 'bpo_ros' / 'config' / name
        if installed.is_file():
            return installed
    return None


def resolve_path(text: str) -> Path:
    """
    Resolve a file path, or ``package://bpo_ros/<path>`` for a file shipped in bpo_ros.

    :raises ConfigurationError: a ``package://`` URI of another package (resolve those
        with ROS tools before passing them here).
    """
    prefix = 'package://'
    if not text.startswith(prefix):
        return Path(text).expanduser()
    package, _, relative = text[len(prefix):].partition('/')
    if package != 'bpo_ros':
        raise ConfigurationError(f'{text}: only package://bpo_ros/... is resolved here')
    return Path(__file__).resolve().parent.parent / relative


def data_directory(path, what: str) -> Path:
    """
    Resolve a node's data directory (``~`` expanded, symlinks followed); it may not exist.

    :param what: how the message names it, before the path.
    :raises ConfigurationError: it exists and is not a directory.
    """
    directory = Path(path).expanduser().resolve()
    if directory.exists() and not directory.is_dir():
        raise ConfigurationError(f'{what} {directory} exists and is not a directory')
    return directory

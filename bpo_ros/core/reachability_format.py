"""
The reachability map's format: build options, keys, the file, and where the default map is.

A map is a set of named arrays and a JSON metadata record. Its keys are
``cell * bins + approach bin``: a cell is a (radial distance, height) ring about the first
arm joint's axis in the arm mount frame (``radial_cells`` across, counted up from
``lowest_height_cell``), and an approach bin one of the ``6 * n^2`` bins of a cube map
over the unit sphere (:func:`direction_bin`). The file is an ``.npz`` of the arrays plus
the metadata as UTF-8 JSON, written atomically; reading it checks every array's shape
and value range against the metadata, and the SHA-256 of the arrays and the metadata
against the one the metadata records (:func:`integrity_problem`).

The default map's build parameters live in ``config/reachability_map.yaml``; the node,
the ``plan`` command and setup find the default map through :func:`default_map_path`.
"""

from dataclasses import asdict, dataclass
import hashlib
import json
import math
import os
from pathlib import Path
import tempfile
import zipfile

from bpo_ros.core.errors import check_number, ConfigurationError, ReachabilityMapError
from bpo_ros.core.parameters import cache_root, resolve_path, shipped_config_file
from bpo_ros.core.query_kernels import direction_bins
from bpo_ros.core.robot import Robot
import numpy as np
import yaml

#: 3: the content hash covers the metadata too, which records ``height_cells`` (in version
#: 2 the hash covered the arrays alone: an edited ``radial_cells`` loaded and misread
#: every key, and the key table's size came from the largest key).
FORMAT_VERSION = 3
#: Most entries of a map's dense (cell, approach bin) -> row table (int32: 1 GiB), which
#: loading allocates from the metadata: the default map's holds 4.8 M.
MAX_KEY_TABLE = 2 ** 28
#: The arrays of a map file (see ReachabilityMap for what each holds).
ARRAY_NAMES = frozenset({'keys', 'candidates', 'config_grid_index', 'config_azimuth',
                         'config_approach', 'config_manipulability', 'config_lowest_m'})


@dataclass(frozen=True)
class MapOptions:
    """Build parameters of a reachability map (see config/reachability_map.yaml)."""

    #: Cell edge in radial distance and height, in the arm mount frame [m].
    resolution_m: float = 0.02
    #: Samples of each sampled joint over its range, or one turn if the range is wider.
    samples_per_joint: int = 40
    #: Widest approach cone queries may ask for [deg].
    approach_cone_deg: float = 20.0
    #: Approach bins per cube face edge: 6 * n^2 bins over the sphere.
    direction_bins_per_face: int = 12
    #: Configurations kept per (cell, approach bin), best manipulability first.
    configurations_per_bin: int = 3
    #: Clearance the arm keeps from the rest of the robot: configurations closer than this
    #: count as self-colliding [m]. A margin keeps near-contact poses, which a controller
    #: cannot hold, out of the map.
    collision_margin_m: float = 0.01

    def __post_init__(self):
        for name, low, high, whole in (('resolution_m', 0.001, 1.0, False),
                                       ('samples_per_joint', 2, 200, True),
                                       ('approach_cone_deg', 0.5, 90.0, False),
                                       ('direction_bins_per_face', 1, 64, True),
                                       ('configurations_per_bin', 1, 32, True),
                                       ('collision_margin_m', 0.0, 0.2, False)):
            check_number(name, getattr(self, name), low, high, whole,
                         prefix='reachability map option ')

    @classmethod
    def from_mapping(cls, values: dict, source: str = 'options') -> 'MapOptions':
        """Make options from a mapping, refusing unknown keys (named after ``source: ``)."""
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigurationError(
                f'{source}: ' * bool(source) +
                f'unknown reachability map option(s) {unknown}; known: {sorted(known)}')
        return cls(**values)


# --- approach direction bins: a cube map over the unit sphere ---------------------------

def direction_bin(directions: np.ndarray, per_face: int) -> np.ndarray:
    """Index of the cube-map bin of each unit direction, (...,) int64."""
    d = np.asarray(directions, dtype=float)
    flat = np.ascontiguousarray(d.reshape(-1, 3))
    bins = np.empty(len(flat), dtype=np.int64)
    direction_bins(flat, int(per_face), bins)
    return bins.reshape(d.shape[:-1])


def direction_bin_geometry(per_face: int) -> tuple[np.ndarray, np.ndarray]:
    """Return each bin's centre direction (B, 3) and angular radius (B,) [rad]."""
    edges = np.linspace(-1.0, 1.0, per_face + 1)
    mids = 0.5 * (edges[1:] + edges[:-1])
    centres, radii = [], []
    for face in range(6):
        axis, sign = face // 2, (-1.0 if face % 2 else 1.0)
        u_axis, v_axis = (axis + 1) % 3, (axis + 2) % 3
        for iu in range(per_face):
            for iv in range(per_face):
                def point(u, v):
                    p = np.zeros(3)
                    p[axis], p[u_axis], p[v_axis] = sign, u, v
                    return p / np.linalg.norm(p)
                centre = point(mids[iu], mids[iv])
                corners = [point(edges[iu + a], edges[iv + b]) for a in (0, 1) for b in (0, 1)]
                centres.append(centre)
                radii.append(max(math.acos(min(1.0, float(centre @ c))) for c in corners))
    return np.array(centres), np.array(radii)


# --- the file ---------------------------------------------------------------------------

#: Metadata :func:`content_hash` leaves out.
UNHASHED_METADATA = frozenset({'content_hash', 'built_at', 'build_seconds'})


def content_hash(arrays: dict[str, np.ndarray], metadata: dict) -> str:
    """
    SHA-256 (hex) of a map: each array's name then bytes, in name order, then the metadata.

    The metadata counts as its JSON text with sorted keys, without the keys of
    :data:`UNHASHED_METADATA` (the hash itself, and when and how long the build ran: two
    builds of one map hash alike). The text a file holds reads back to the same (JSON
    floats round-trip).
    """
    digest = hashlib.sha256()
    for name in sorted(arrays):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(arrays[name]).tobytes())
    described = {key: value for key, value in metadata.items()
                 if key not in UNHASHED_METADATA}
    digest.update(json.dumps(described, sort_keys=True).encode())
    return digest.hexdigest()


def direction_bin_count(per_face: int) -> int:
    """Return how many approach bins a cube map of ``per_face`` bins per face edge has."""
    return 6 * int(per_face) ** 2


def key_table_size(radial_cells: int, height_cells: int, per_face: int) -> int:
    """Return the entries of a map's dense key table: its cells times its approach bins."""
    return int(radial_cells) * int(height_cells) * direction_bin_count(per_face)


def write_map_file(path: str | Path, arrays: dict, metadata: dict) -> Path:
    """Write a map to ``path`` (.npz) atomically: a temporary file, then a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name,
                                             suffix='.partial')
    try:
        with os.fdopen(descriptor, 'wb') as stream:
            np.savez(stream, metadata=np.frombuffer(json.dumps(metadata).encode(),
                                                    dtype=np.uint8), **arrays)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def read_map_file(path: str | Path, robot_hash: str | None = None,
                  robot_path: Path | None = None) -> tuple[dict, dict]:
    """
    Read the arrays and metadata of a map written by :func:`write_map_file`, checked.

    :param robot_hash: if given, the map must have been built for the robot description
        of this hash (``robot_path`` names it in the message).
    :raises ReachabilityMapError: missing, truncated or corrupt file, another format
        version, another robot, or arrays that disagree with the metadata.
    """
    path = Path(path)
    rebuild = f'rebuild it with: build_reachability_map --output {path}'
    if path.is_dir():
        raise ReachabilityMapError(f'reachability map {path} is a directory, not a map file; '
                                   f'{rebuild}')
    if not path.is_file():
        raise ReachabilityMapError(f'reachability map {path} does not exist; {rebuild}')
    try:
        with np.load(path, allow_pickle=False) as archive:
            metadata = json.loads(archive['metadata'].tobytes().decode())
            if not isinstance(metadata, dict):
                raise ReachabilityMapError(
                    f'reachability map {path} has metadata that is a '
                    f'{type(metadata).__name__}, not a mapping; {rebuild}')
            version = metadata.get('format_version')
            if version != FORMAT_VERSION:
                raise ReachabilityMapError(
                    f'reachability map {path} has format version {version}; this '
                    f'bpo_ros reads version {FORMAT_VERSION}; {rebuild}')
            arrays = {name: archive[name] for name in archive.files if name != 'metadata'}
    except ReachabilityMapError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile,
            UnicodeDecodeError) as error:
        raise ReachabilityMapError(
            f'reachability map {path} is truncated or corrupt ({error}); {rebuild}') from None
    if set(arrays) != ARRAY_NAMES:
        raise ReachabilityMapError(
            f'reachability map {path} holds arrays {sorted(arrays)}; expected '
            f'{sorted(ARRAY_NAMES)}; {rebuild}')
    if robot_hash is not None and metadata.get('robot_hash') != robot_hash:
        raise ReachabilityMapError(
            f'reachability map {path} was built for robot {metadata.get("robot_name")!r} '
            f'with description hash {metadata.get("robot_hash")}, not for '
            f'{robot_path} (hash {robot_hash}); rebuild it with: '
            f'build_reachability_map --robot {robot_path} --output {path}')
    problem = integrity_problem(arrays, metadata)
    if problem:
        raise ReachabilityMapError(f'reachability map {path} is damaged or was altered: '
                                   f'{problem}; {rebuild}')
    return arrays, metadata


#: Metadata the map reads, with its type (stationary_top_m and carried_top_m may be None).
_METADATA_KEYS = {
    'robot_name': str, 'robot_hash': str, 'arm_joints': list, 'options': dict,
    'sampled_joints': list, 'joint_grid': list, 'held_joints': dict, 'joint_limits': list,
    'lift_limits_m': list, 'radial_cells': int, 'height_cells': int, 'lowest_height_cell': int,
    'stored_configurations': int, 'keys': int, 'content_hash': str}
_OPTION_KEYS = ('resolution_m', 'direction_bins_per_face', 'approach_cone_deg',
                'configurations_per_bin', 'collision_margin_m')


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _metadata_problem(metadata: dict) -> str | None:
    """Say which metadata key the map reads is missing or of the wrong type, or None."""
    for key, kind in _METADATA_KEYS.items():
        if key not in metadata:
            return f'its metadata has no key {key!r}'
        if not isinstance(metadata[key], kind) or isinstance(metadata[key], bool):
            return (f'its metadata key {key!r} is {metadata[key]!r}; expected a '
                    f'{kind.__name__}')
    for key in ('stationary_top_m', 'carried_top_m'):
        if key not in metadata:
            return f'its metadata has no key {key!r}'
        if metadata[key] is not None and not _is_number(metadata[key]):
            return f'its metadata key {key!r} is {metadata[key]!r}; expected a number or null'
    options = metadata['options']
    for key in _OPTION_KEYS:
        if not _is_number(options.get(key)):
            return f'its metadata options.{key} is {options.get(key)!r}; expected a number'
    joints, held = metadata['arm_joints'], metadata['held_joints']
    if not joints or joints[0] not in held:
        return (f'its metadata held_joints {sorted(held)} lacks the first arm joint '
                f'(arm joints {joints})')
    if not all(_is_number(value) for value in held.values()):
        return f'its metadata held_joints {held!r} holds a value that is not a number'
    try:
        limits = np.asarray(metadata['joint_limits'], dtype=float)
    except (TypeError, ValueError):
        limits = np.empty(0)
    if limits.shape != (len(joints), 2) or not np.all(np.isfinite(limits)):
        return (f'its metadata joint_limits {metadata["joint_limits"]!r}; expected a finite '
                f'[low, high] for each of the {len(joints)} arm joints')
    return None


def integrity_problem(arrays: dict, metadata: dict) -> str | None:
    """
    Check a loaded map's arrays against its metadata; say what is wrong, or None.

    The metadata's content hash (:func:`content_hash`) must match, every key the map
    reads must be there with its type, and the arrays' shapes and value ranges must agree
    with the metadata. (Longer than most functions on purpose: one list of independent
    checks, a few lines each, in the order the map is read.)
    """
    if not isinstance(metadata, dict):
        return f'its metadata is a {type(metadata).__name__}, not a mapping'
    problem = _metadata_problem(metadata)
    if problem:
        return problem
    options = metadata['options']
    digest = content_hash(arrays, metadata)
    if digest != metadata['content_hash']:
        return (f'its arrays and metadata hash to {digest}, but its metadata records '
                f'content_hash {metadata["content_hash"]}')
    # The checks below hold for a map built elsewhere, or altered and hashed anew.
    try:
        MapOptions.from_mapping(options, source='')
    except ConfigurationError as error:
        return f'its metadata options: {error}'
    radial_cells, height_cells = metadata['radial_cells'], metadata['height_cells']
    if radial_cells < 1 or height_cells < 1:
        return (f'its metadata has radial_cells {radial_cells} and height_cells '
                f'{height_cells}; expected 1 or more of each')
    per_face = int(options['direction_bins_per_face'])
    table = key_table_size(radial_cells, height_cells, per_face)
    if table > MAX_KEY_TABLE:
        return (f'its key table would hold {table} entries ({radial_cells} radial x '
                f'{height_cells} height cells x {direction_bin_count(per_face)} approach '
                f'bins); at most {MAX_KEY_TABLE}')
    joints = metadata['arm_joints']
    sampled, held, grid = metadata['sampled_joints'], metadata['held_joints'], \
        metadata['joint_grid']
    if not set(sampled) | set(held) <= set(joints) or len(grid) != len(sampled):
        return (f'its joints disagree: arm {joints}, sampled {sampled}, held {sorted(held)}, '
                f'{len(grid)} joint grids')
    if not all(isinstance(values, list) and len(values) and
               all(_is_number(v) for v in values) and
               np.all(np.isfinite(np.asarray(values, dtype=float))) for values in grid):
        return 'a joint grid is empty or not finite'
    keys, candidates = arrays['keys'], arrays['candidates']
    stored, per_bin = metadata['stored_configurations'], int(options['configurations_per_bin'])
    expected_shapes = {
        'keys': (metadata['keys'],), 'candidates': (metadata['keys'], per_bin),
        'config_grid_index': (stored, len(sampled)), 'config_azimuth': (stored,),
        'config_approach': (stored, 3), 'config_manipulability': (stored,),
        'config_lowest_m': (stored,)}
    for name, shape in expected_shapes.items():
        if arrays[name].shape != shape:
            return f'array {name} has shape {arrays[name].shape}; its metadata says {shape}'
    for name in ('keys', 'candidates', 'config_grid_index'):
        if arrays[name].dtype.kind not in 'iu':
            return f'array {name} holds {arrays[name].dtype}; expected integers'
    if len(keys) and (keys[0] < 0 or keys[-1] >= table or np.any(np.diff(keys) <= 0)):
        return (f'array keys is not increasing within [0, {table}) (from {keys.min()} to '
                f'{keys.max()})')
    if len(candidates) and (candidates.min() < -1 or candidates.max() >= stored or
                            np.any(candidates[:, 0] < 0)):
        return (f'array candidates has indices from {candidates.min()} to {candidates.max()}; '
                f'expected -1 (none) or 0 .. {stored - 1}, and a first one in every row')
    sizes = np.array([len(values) for values in grid])
    index = arrays['config_grid_index']
    # Signed integers pass the dtype check, and a negative index would read its joint's
    # grid from the end: a configuration the map never stored.
    if len(index) and (np.any(index.min(axis=0) < 0) or np.any(index.max(axis=0) >= sizes)):
        return (f'array config_grid_index reaches {index.min(axis=0).tolist()} .. '
                f'{index.max(axis=0).tolist()}; the joint grids hold {sizes.tolist()} values '
                '(indices from 0)')
    for name in ('config_azimuth', 'config_approach', 'config_manipulability',
                 'config_lowest_m'):
        values = arrays[name].astype(np.float64)
        if not np.all(np.isfinite(values)):
            return f'array {name} has {int(np.sum(~np.isfinite(values)))} non-finite values'
    if np.any(arrays['config_manipulability'] < 0):
        return 'array config_manipulability has negative values'
    return None


# --- the default map --------------------------------------------------------------------


def default_map_options_file() -> Path | None:
    """Return ``config/reachability_map.yaml`` (:func:`shipped_config_file`), None if none."""
    return shipped_config_file('reachability_map.yaml')


def default_map_options() -> MapOptions:
    """Build parameters of the default map: :func:`default_map_options_file`, else defaults."""
    path = default_map_options_file()
    return load_map_options(path) if path is not None else MapOptions()


def reachability_map_path(text: str, robot) -> Path:
    """Return the map file a ``reachability_map`` value names; empty: the robot's default map."""
    return resolve_path(text) if text else default_map_path(robot)


def default_map_path(robot: Robot, options: MapOptions | None = None) -> Path:
    """
    Where the map of ``robot`` built with ``options`` is cached.

    ``$BPO_ROS_CACHE`` (default ``$XDG_CACHE_HOME/bpo_ros``, ``~/.cache/bpo_ros``) /
    ``maps/<robot name>-<hash of robot, options and format>.npz``: another robot or other
    build parameters get another file. Without ``options``, those of the default map
    (:func:`default_map_options`, what ``build_reachability_map`` builds): the nodes, the
    ``plan`` command and setup all find the default map through here.
    """
    options = default_map_options() if options is None else options
    key = hashlib.sha256(json.dumps([FORMAT_VERSION, robot.description_hash, asdict(options)],
                                    sort_keys=True).encode()).hexdigest()[:16]
    return cache_root() / 'maps' / f'{robot.name}-{key}.npz'


def load_map_options(path: str | Path) -> MapOptions:
    """Read the ``reachability_map`` section of a YAML file into :class:`MapOptions`."""
    path = Path(path)
    try:
        content = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ConfigurationError(f'cannot read reachability map options {path}: {error}') from None
    if not isinstance(content, dict) or not isinstance(content.get('reachability_map'), dict):
        raise ConfigurationError(f'{path}: expected a mapping under key reachability_map')
    return MapOptions.from_mapping(content['reachability_map'], str(path))

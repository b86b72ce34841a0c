"""
The offline reachability map (RM) of the paper's section III-C: build, save, load, query.

Build: the arm's joint space is sampled, forward kinematics gives every configuration's
tool point, approach vector and manipulability, self-colliding configurations are removed
with coal, and configurations are stored under a key: a cell of the arm mount frame and a
bin of approach directions.

Two choices differ from the paper, both for accuracy per byte:

- The map is symmetric about the first arm joint's axis (turning joint 1 turns the whole
  map), so joint 1 is not sampled: cells are (radial distance, height) rings about that
  axis, and a query recovers joint 1 exactly from the disc's azimuth. Sampling it (the
  paper's 20 values, 18 degrees apart) would leave gaps of up to 0.25 m at full reach.
- Instead of K-means clusters of a voxel's configurations by approach angle, each
  (cell, approach bin) keeps its best few configurations whose approach lies within the
  cone of that bin (the cone widened by the bin's own radius, so no configuration that
  can serve a query in the bin is missed). A query checks the exact angle between the
  kept configurations and the disc's inward normal, then collisions, best manipulability
  first: the cone acceptance is exact, and a lookup costs one binary search.

Collisions: pairs of arm links, and arm links against lift-carried geometry that is round
about joint 1's axis, are checked at build time (they do not depend on joint 1 or the
lift). The rest of the robot (the base) and the environment are checked at query time.
"""

from dataclasses import asdict, dataclass
import hashlib
import json
import math
import multiprocessing
import os
from pathlib import Path
import sys
import tempfile
import time
import zipfile

from bpo_ros.core.errors import check_number, ConfigurationError, InputError
from bpo_ros.core.errors import ReachabilityMapError
from bpo_ros.core.errors import RobotDescriptionError
from bpo_ros.core.kinematics import arm_chain, ArmChain, forward_kinematics, manipulability
from bpo_ros.core.robot import load_robot, Robot
import numpy as np
import pinocchio as pin
from scipy.ndimage import distance_transform_edt
import yaml

FORMAT_VERSION = 2
_CHUNK = 32768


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
        """Make options from a mapping, refusing unknown keys."""
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigurationError(
                f'{source}: unknown reachability map option(s) {unknown}; known: {sorted(known)}')
        return cls(**values)


# --- approach direction bins: a cube map over the unit sphere ---------------------------

def direction_bin(directions: np.ndarray, per_face: int) -> np.ndarray:
    """Index of the cube-map bin of each unit direction, (...,) int64."""
    d = np.asarray(directions, dtype=float)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
    on_x = (ax >= ay) & (ax >= az)
    on_y = ~on_x & (ay >= az)
    # Face axis k, then the two other coordinates in cyclic order (k+1, k+2).
    major = np.where(on_x, x, np.where(on_y, y, z))
    u = np.where(on_x, y, np.where(on_y, z, x))
    v = np.where(on_x, z, np.where(on_y, x, y))
    axis = np.where(on_x, 0, np.where(on_y, 1, 2))
    face = 2 * axis + (major < 0)
    scale = 0.5 * per_face / np.abs(major)
    iu = np.clip(np.floor((u + np.abs(major)) * scale), 0, per_face - 1).astype(np.int64)
    iv = np.clip(np.floor((v + np.abs(major)) * scale), 0, per_face - 1).astype(np.int64)
    return (face * per_face + iu) * per_face + iv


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


# --- the parts of the robot the build checks, and those left to queries ------------------

def _round_about_axis(geometry: pin.GeometryObject, mount_T_geometry: np.ndarray) -> bool:
    """Tell whether turning the geometry about the mount's z axis leaves it unchanged."""
    shape = type(geometry.geometry).__name__
    centre = mount_T_geometry[:3, 3]
    on_axis = np.hypot(centre[0], centre[1]) < 1e-9
    if shape == 'Sphere':
        return on_axis
    if shape in ('Cylinder', 'Capsule', 'Cone'):
        return on_axis and abs(abs(mount_T_geometry[2, 2]) - 1.0) < 1e-9
    return False


def _lowest_point(geometry, mount_T_geometry: np.ndarray) -> np.ndarray:
    """Lowest z of a collision primitive for a batch of poses (N, 4, 4) -> (N,) [m]."""
    shape = type(geometry).__name__
    rows = mount_T_geometry[:, 2, :3]   # z component of each local axis
    centre = mount_T_geometry[:, 2, 3]
    if shape == 'Sphere':
        return centre - geometry.radius
    if shape in ('Cylinder', 'Cone'):
        axial = np.abs(rows[:, 2])
        return centre - geometry.halfLength * axial - \
            geometry.radius * np.sqrt(np.clip(1.0 - axial ** 2, 0.0, None))
    if shape == 'Capsule':
        return centre - geometry.halfLength * np.abs(rows[:, 2]) - geometry.radius
    if shape == 'Box':
        return centre - np.abs(rows) @ np.asarray(geometry.halfSide)
    geometry.computeLocalAABB()
    return centre - float(geometry.aabb_radius)


def _highest_point(geometry, mount_T_geometry: np.ndarray) -> np.ndarray:
    mirrored = mount_T_geometry.copy()
    mirrored[:, 2, :] *= -1.0
    return -_lowest_point(geometry, mirrored)


@dataclass
class _CollisionSplit:
    """Which robot collision pairs the build checks, and which are left to queries."""

    #: Arm vs. arm and arm vs. lift-carried geometry round about joint 1's axis.
    build_model: pin.GeometryModel
    #: Arm vs. everything else (the base, non-round carried parts).
    query_model: pin.GeometryModel
    #: (geometry index, arm joint index) of each arm geometry.
    arm_geometries: list[tuple[int, int]]
    #: Highest point in the mount frame of the query-time geometries that stay on the base
    #: (with the lift at its lower limit) and of those the lift carries [m]; -inf: none.
    stationary_top_m: float
    carried_top_m: float


def _split_collisions(robot: Robot) -> _CollisionSplit:
    model = robot.model
    arm_ids = [model.getJointId(j) for j in robot.arm_joints]
    mount = model.frames[model.getFrameId(robot.arm_mount_link)]
    data = model.createData()
    pin.framesForwardKinematics(
        model, data, robot.configuration(np.zeros(len(arm_ids)), robot.lift_limits_m[0]))
    mount_T_base = data.oMf[model.getFrameId(robot.arm_mount_link)].inverse()

    objects = robot.collision_model.geometryObjects
    kinds, arm_geometries = {}, []
    tops = {'stationary': -np.inf, 'carried': -np.inf}
    for index, geometry in enumerate(objects):
        if geometry.parentJoint in arm_ids:
            kinds[index] = 'arm'
            arm_geometries.append((index, arm_ids.index(geometry.parentJoint)))
            continue
        mount_T_geometry = (mount_T_base * data.oMi[geometry.parentJoint] *
                            geometry.placement).homogeneous
        if geometry.parentJoint == mount.parentJoint and \
                _round_about_axis(geometry, mount_T_geometry):
            kinds[index] = 'round'
            continue
        kinds[index] = 'other'
        group = 'carried' if geometry.parentJoint == mount.parentJoint else 'stationary'
        tops[group] = max(tops[group],
                          float(_highest_point(geometry.geometry, mount_T_geometry[None])[0]))
    build_model = robot.collision_model.copy()
    query_model = robot.collision_model.copy()
    build_model.removeAllCollisionPairs()
    query_model.removeAllCollisionPairs()
    for pair in robot.collision_model.collisionPairs:
        first, second = kinds[pair.first], kinds[pair.second]
        if 'arm' not in (first, second):
            continue
        target = build_model if 'other' not in (first, second) else query_model
        target.addCollisionPair(pin.CollisionPair(pair.first, pair.second))
    return _CollisionSplit(build_model, query_model, arm_geometries, tops['stationary'],
                           tops['carried'])


# --- building ------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Sampling:
    """Which arm joints the build samples, at which values."""

    values: list[np.ndarray]        # per sampled joint
    sampled: np.ndarray             # indices of sampled arm joints
    fixed: dict[int, float]         # arm joint index -> held value [rad or m]

    @property
    def count(self) -> int:
        return int(np.prod([len(v) for v in self.values]))

    def grid_indices(self, start: int, stop: int) -> np.ndarray:
        """Grid index of each sampled joint for flat indices start..stop, (N, s)."""
        return np.stack(np.unravel_index(np.arange(start, stop),
                                         [len(v) for v in self.values]), axis=1)

    def configurations(self, grid_index: np.ndarray, dof: int) -> np.ndarray:
        """Arm joint values [rad or m] of grid indices (N, s), (N, dof)."""
        q = np.zeros((len(grid_index), dof))
        for joint, value in self.fixed.items():
            q[:, joint] = value
        for column, joint in enumerate(self.sampled):
            q[:, joint] = self.values[column][grid_index[:, column]]
        return q


def _check_symmetric_first_joint(robot: Robot, chain: ArmChain):
    placement = chain.placements[0]
    if not (chain.revolute[0] and np.allclose(chain.axes[0], [0, 0, 1]) and
            np.allclose(placement[:2, 3], 0.0) and np.allclose(placement[:3, 2], [0, 0, 1])):
        raise RobotDescriptionError(
            f'{robot.description_path}: the reachability map needs the first arm joint '
            f'{robot.arm_joints[0]!r} to turn about the z axis of arm_mount_link '
            f'{robot.arm_mount_link!r} (choose the mount frame so that it does)')


def _last_joint_is_idle(chain: ArmChain) -> bool:
    """Tell whether the last joint moves neither the tool point nor the approach axis."""
    if not chain.revolute[-1]:
        return False
    axis = chain.axes[-1]
    tool_point = chain.last_T_tool[:3, 3]
    approach = chain.last_T_tool[:3, :3] @ chain.approach_axis
    return bool(np.linalg.norm(np.cross(axis, tool_point)) < 1e-9 and
                np.linalg.norm(np.cross(axis, approach)) < 1e-9)


def _sampling(robot: Robot, chain: ArmChain, samples: int) -> _Sampling:
    limits = robot.arm_joint_limits

    def held(joint: int) -> float:
        return float(np.clip(0.0, limits[joint, 0], limits[joint, 1]))

    fixed = {0: held(0)}
    if _last_joint_is_idle(chain):
        fixed[chain.dof - 1] = held(chain.dof - 1)
    sampled = np.array([j for j in range(chain.dof) if j not in fixed])
    values = []
    for joint in sampled:
        low, high = limits[joint]
        if chain.revolute[joint] and high - low >= 2.0 * math.pi - 1e-9:
            # A full turn: one period centred in the range, half a step in from its ends,
            # so that no sample sits on a joint limit (IK seeded there cannot move past it).
            centre = 0.5 * (low + high)
            values.append(centre - math.pi + 2.0 * math.pi * (np.arange(samples) + 0.5) / samples)
        else:
            values.append(np.linspace(low, high, samples))
    return _Sampling(values=values, sampled=sampled, fixed=fixed)


@dataclass
class _Samples:
    """Collision-free configurations of one chunk of the joint grid."""

    grid_index: np.ndarray     # index of each sampled joint's value in the grid
    q: np.ndarray
    radius: np.ndarray
    height: np.ndarray
    azimuth: np.ndarray
    approach: np.ndarray       # in the frame turned by -azimuth about z
    manipulability: np.ndarray
    lowest: np.ndarray


_worker_state: dict = {}


def _geometry_data(geometry_model: pin.GeometryModel, margin_m: float) -> pin.GeometryData:
    data = pin.GeometryData(geometry_model)
    for request in data.collisionRequests:
        request.security_margin = margin_m
    return data


def _worker_init(description_path: str, samples: int, margin_m: float):
    robot = load_robot(description_path)
    chain = arm_chain(robot)
    split = _split_collisions(robot)
    _worker_state.update(
        robot=robot, chain=chain, split=split, sampling=_sampling(robot, chain, samples),
        data=robot.model.createData(),
        geometry_data=_geometry_data(split.build_model, margin_m))


def _evaluate_chunk(bounds: tuple[int, int]) -> _Samples:
    robot, chain, split = _worker_state['robot'], _worker_state['chain'], _worker_state['split']
    sampling = _worker_state['sampling']
    grid_index = sampling.grid_indices(bounds[0], bounds[1])
    q = sampling.configurations(grid_index, chain.dof)
    model, data, geometry_data = robot.model, _worker_state['data'], _worker_state['geometry_data']
    full = np.tile(robot.configuration(np.zeros(chain.dof), robot.lift_limits_m[0]),
                   (len(q), 1))
    full[:, robot.arm_q_indices] = q
    free = np.ones(len(q), dtype=bool)
    if len(split.build_model.collisionPairs):
        for i in range(len(q)):
            free[i] = not pin.computeCollisions(model, data, split.build_model, geometry_data,
                                                full[i], True)
    q, grid_index = q[free], grid_index[free]
    fk = forward_kinematics(chain, q, with_joint_poses=True)
    position = fk.tool_positions
    azimuth = np.arctan2(position[:, 1], position[:, 0])
    cos_a, sin_a = np.cos(azimuth), np.sin(azimuth)
    approach = np.stack([cos_a * fk.approach[:, 0] + sin_a * fk.approach[:, 1],
                         -sin_a * fk.approach[:, 0] + cos_a * fk.approach[:, 1],
                         fk.approach[:, 2]], axis=1)
    lowest = np.full(len(q), np.inf)
    for geometry_index, joint in split.arm_geometries:
        geometry = split.build_model.geometryObjects[geometry_index]
        poses = fk.joint_poses[:, joint] @ geometry.placement.homogeneous
        lowest = np.minimum(lowest, _lowest_point(geometry.geometry, poses))
    return _Samples(grid_index=grid_index, q=q, radius=np.hypot(position[:, 0], position[:, 1]),
                    height=position[:, 2], azimuth=azimuth, approach=approach,
                    manipulability=manipulability(fk.jacobian), lowest=lowest)


def _progress(done: int, total: int, started: float, stream):
    if stream is None:
        return
    width = 30
    filled = int(width * done / max(total, 1))
    stream.write(f'\r[{"#" * filled}{"." * (width - filled)}] {100 * done / max(total, 1):5.1f} % '
                 f'{done}/{total} configurations, {time.monotonic() - started:6.1f} s')
    if done >= total:
        stream.write('\n')
    stream.flush()


def _top_k(keys: np.ndarray, scores: np.ndarray, k: int) -> np.ndarray:
    """Return the indices of the k best scores of each key, grouped by ascending key."""
    order = np.lexsort((-scores, keys))
    sorted_keys = keys[order]
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    rank = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
    return order[rank < k]


class ReachabilityMap:
    """
    Where the arm's tool can be, in which approach directions, with which manipulability.

    Build with :meth:`build` (or the ``build_reachability_map`` command), keep with
    :meth:`save`, get back with :meth:`load`, ask with :meth:`query`.
    """

    def __init__(self, arrays: dict[str, np.ndarray], metadata: dict):
        self._arrays = arrays
        self.metadata = metadata
        arm_joints = metadata['arm_joints']
        self._sampled_columns = [arm_joints.index(j) for j in metadata['sampled_joints']]
        self._held = {arm_joints.index(j): v for j, v in metadata['held_joints'].items()}
        self._grid = [np.asarray(v) for v in metadata['joint_grid']]
        self.resolution_m = float(metadata['options']['resolution_m'])
        self.per_face = int(metadata['options']['direction_bins_per_face'])
        self.cone_deg = float(metadata['options']['approach_cone_deg'])
        self.bins = 6 * self.per_face ** 2
        self.radial_cells = int(metadata['radial_cells'])
        self.lowest_height_cell = int(metadata['lowest_height_cell'])
        self.keys = arrays['keys']
        self.candidates = arrays['candidates']
        # Dense (cell, bin) -> row table: one index per pair instead of a binary search.
        cells = self.radial_cells * (int(metadata.get('height_cells', 0)) or
                                     (int(self.keys.max(initial=0)) // self.bins //
                                      self.radial_cells + 1))
        self._row_of_key = np.full(cells * self.bins, -1, dtype=np.int32)
        self._row_of_key[self.keys] = np.arange(len(self.keys), dtype=np.int32)

    # -- building --------------------------------------------------------------------------

    @classmethod
    def build(cls, robot: Robot, options: MapOptions = MapOptions(), jobs: int = 1,
              progress=None) -> 'ReachabilityMap':
        """
        Build the map of ``robot``'s arm.

        :param jobs: worker processes evaluating the joint grid (1 = this process).
        :param progress: a text stream for a progress bar (e.g. ``sys.stderr``), or None.
        """
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise ConfigurationError(f'jobs = {jobs!r}; expected a whole number >= 1')
        started = time.monotonic()
        chain = arm_chain(robot)
        _check_symmetric_first_joint(robot, chain)
        sampling = _sampling(robot, chain, options.samples_per_joint)
        split = _split_collisions(robot)
        total = sampling.count
        bounds = [(start, min(start + _CHUNK, total)) for start in range(0, total, _CHUNK)]
        chunks, done = [], 0
        _progress(0, total, started, progress)
        if jobs == 1:
            _worker_init(str(robot.description_path), options.samples_per_joint,
                         options.collision_margin_m)
            results = map(_evaluate_chunk, bounds)
            pool = None
        else:
            context = multiprocessing.get_context('spawn')
            pool = context.Pool(jobs, initializer=_worker_init,
                                initargs=(str(robot.description_path),
                                          options.samples_per_joint,
                                          options.collision_margin_m))
            results = pool.imap(_evaluate_chunk, bounds)
        try:
            for (start, stop), chunk in zip(bounds, results):
                chunks.append(chunk)
                done += stop - start
                _progress(done, total, started, progress)
        finally:
            if pool is not None:
                pool.close()
                pool.join()
            _worker_state.clear()
        samples = _Samples(**{name: np.concatenate([getattr(c, name) for c in chunks])
                              for name in _Samples.__dataclass_fields__})
        if progress is not None:
            progress.write(f'binning {len(samples.q)} collision-free configurations\n')
        built = cls._from_samples(robot, options, chain, sampling, split, samples, total)
        built.metadata['build_seconds'] = round(time.monotonic() - started, 3)
        return built

    @classmethod
    def _from_samples(cls, robot, options, chain, sampling, split, samples: _Samples,
                      sampled_count: int) -> 'ReachabilityMap':
        resolution = options.resolution_m
        per_face = options.direction_bins_per_face
        bins = 6 * per_face ** 2
        radial_cell = np.floor(samples.radius / resolution).astype(np.int64)
        height_cell = np.floor(samples.height / resolution).astype(np.int64)
        radial_cells = int(radial_cell.max()) + 1 if len(radial_cell) else 1
        lowest_height = int(height_cell.min()) if len(height_cell) else 0
        cell = (height_cell - lowest_height) * radial_cells + radial_cell
        own_bin = direction_bin(samples.approach, per_face)
        k = options.configurations_per_bin
        # Keep the best k of each (cell, own bin) before spreading over the cone: a
        # configuration beaten k times in its own bin is beaten in every bin it reaches.
        kept = _top_k(cell * bins + own_bin, samples.manipulability, k)
        centres, radii = direction_bin_geometry(per_face)
        cone = math.radians(options.approach_cone_deg)
        reaches = np.cos(np.minimum(cone + radii, math.pi))
        serves_all = np.cos(np.maximum(cone - radii, 0.0))
        pair_config, pair_bin, pair_sure, pair_cosine = [], [], [], []
        for start in range(0, len(kept), _CHUNK):
            block = kept[start:start + _CHUNK]
            cosine = samples.approach[block] @ centres.T
            rows, columns = np.nonzero(cosine >= reaches)
            pair_config.append(block[rows])
            pair_bin.append(columns)
            pair_sure.append(cosine[rows, columns] >= serves_all[columns])
            pair_cosine.append(cosine[rows, columns])
        pair_config = np.concatenate(pair_config) if pair_config else np.empty(0, np.int64)
        pair_bin = np.concatenate(pair_bin) if pair_bin else np.empty(0, np.int64)
        pair_sure = np.concatenate(pair_sure) if pair_sure else np.empty(0, bool)
        pair_cosine = np.concatenate(pair_cosine) if pair_cosine else np.empty(0)
        pair_key = cell[pair_config] * bins + pair_bin
        # Configurations inside the cone of every direction of the bin come first, best
        # manipulability first: one of them answers any query in the bin. Those inside for
        # only part of the bin follow, closest to the bin's centre first: they are the
        # likeliest to pass a query's exact cone test.
        score = np.where(pair_sure, 10.0 + samples.manipulability[pair_config], pair_cosine)
        best = _top_k(pair_key, score, k)
        best_key, best_config = pair_key[best], pair_config[best]
        keys, first = np.unique(best_key, return_index=True)
        slot = np.arange(len(best_key)) - np.repeat(first, np.diff(np.r_[first, len(best_key)]))
        row = np.repeat(np.arange(len(keys)), np.diff(np.r_[first, len(best_key)]))
        used, compact = np.unique(best_config, return_inverse=True)
        candidates = np.full((len(keys), k), -1, dtype=np.int32)
        candidates[row, slot] = compact
        grid_sizes = [len(v) for v in sampling.values]
        arrays = {
            'keys': keys.astype(np.int32 if bins * (cell.max(initial=0) + 1) < 2 ** 31
                                else np.int64),
            'candidates': candidates,
            # Joint values are stored as indices into the sampled grid (exact, 1 byte each).
            'config_grid_index': samples.grid_index[used].astype(
                np.uint8 if max(grid_sizes) <= 256 else np.uint16),
            'config_azimuth': samples.azimuth[used].astype(np.float32),
            'config_approach': samples.approach[used].astype(np.float16),
            'config_manipulability': samples.manipulability[used].astype(np.float32),
            'config_lowest_m': samples.lowest[used].astype(np.float16),
        }
        digest = hashlib.sha256()
        for name in sorted(arrays):
            digest.update(name.encode())
            digest.update(np.ascontiguousarray(arrays[name]).tobytes())
        metadata = {
            'format_version': FORMAT_VERSION,
            'robot_name': robot.name,
            'robot_hash': robot.description_hash,
            'arm_mount_link': robot.arm_mount_link,
            'tool_link': robot.tool_link,
            'arm_joints': list(robot.arm_joints),
            'options': asdict(options),
            'sampled_joints': [robot.arm_joints[j] for j in sampling.sampled],
            'joint_grid': [v.tolist() for v in sampling.values],
            'held_joints': {robot.arm_joints[j]: v for j, v in sampling.fixed.items()},
            'symmetry': f'about the axis of {robot.arm_joints[0]} (not sampled; recovered '
                        'from the disc azimuth at query time)',
            'manipulability': 'sqrt(det(J J^T)), J: 6 x n geometric Jacobian of the tool '
                              'point in the mount frame (3 linear + 3 angular rows)',
            'joint_limits': robot.arm_joint_limits.tolist(),
            # None: no such geometry (JSON has no infinity).
            'stationary_top_m': _finite_or_none(split.stationary_top_m),
            'carried_top_m': _finite_or_none(split.carried_top_m),
            'lift_limits_m': list(robot.lift_limits_m),
            'radial_cells': radial_cells,
            'lowest_height_cell': lowest_height,
            'sampled_configurations': sampled_count,
            'collision_free_configurations': int(len(samples.q)),
            'stored_configurations': int(len(used)),
            'keys': int(len(keys)),
            'build_seconds': None,
            'built_at': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
            'content_hash': digest.hexdigest(),
        }
        return cls(arrays, metadata)

    # -- file ------------------------------------------------------------------------------

    @property
    def content_hash(self) -> str:
        """SHA-256 of the map's arrays."""
        return self.metadata['content_hash']

    def save(self, path: str | Path) -> Path:
        """Write the map to ``path`` (.npz) atomically: a temporary file, then a rename."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name,
                                                 suffix='.partial')
        try:
            with os.fdopen(descriptor, 'wb') as stream:
                np.savez(stream, metadata=np.frombuffer(
                    json.dumps(self.metadata).encode(), dtype=np.uint8), **self._arrays)
            os.replace(temporary, path)
        except BaseException:
            Path(temporary).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: str | Path, robot: Robot | None = None) -> 'ReachabilityMap':
        """
        Read a map written by :meth:`save`.

        :param robot: if given, the map must have been built for exactly this robot
            description (URDF and robot.yaml).
        :raises ReachabilityMapError: missing, truncated or corrupt file, another format
            version, or another robot.
        """
        path = Path(path)
        rebuild = f'rebuild it with: build_reachability_map --output {path}'
        if not path.is_file():
            raise ReachabilityMapError(f'reachability map {path} does not exist; {rebuild}')
        try:
            with np.load(path, allow_pickle=False) as archive:
                metadata = json.loads(archive['metadata'].tobytes().decode())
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
        expected = {'keys', 'candidates', 'config_grid_index', 'config_azimuth',
                    'config_approach', 'config_manipulability', 'config_lowest_m'}
        if set(arrays) != expected:
            raise ReachabilityMapError(
                f'reachability map {path} holds arrays {sorted(arrays)}; expected '
                f'{sorted(expected)}; {rebuild}')
        if robot is not None and metadata.get('robot_hash') != robot.description_hash:
            raise ReachabilityMapError(
                f'reachability map {path} was built for robot {metadata.get("robot_name")!r} '
                f'with description hash {metadata.get("robot_hash")}, not for '
                f'{robot.description_path} (hash {robot.description_hash}); rebuild it with: '
                f'build_reachability_map --robot {robot.description_path} --output {path}')
        problem = _integrity_problem(arrays, metadata)
        if problem:
            raise ReachabilityMapError(f'reachability map {path} is damaged or was altered: '
                                       f'{problem}; {rebuild}')
        try:
            return cls(arrays, metadata)
        except (KeyError, IndexError, TypeError, ValueError) as error:
            raise ReachabilityMapError(f'reachability map {path} has unusable metadata '
                                       f'({type(error).__name__}: {error}); {rebuild}') from None

    # -- query -----------------------------------------------------------------------------

    def joint_configurations(self, config_index: np.ndarray,
                             first_joint_rad: np.ndarray) -> np.ndarray:
        """Arm joint values (P, n) of stored configurations with the first joint set."""
        config_index = np.asarray(config_index, dtype=np.int64)
        grid_index = self._arrays['config_grid_index'][config_index]
        q = np.zeros((len(config_index), len(self.metadata['arm_joints'])))
        for joint, value in self._held.items():
            q[:, joint] = value
        for column, joint in enumerate(self._sampled_columns):
            q[:, joint] = self._grid[column][grid_index[:, column]]
        q[:, 0] = first_joint_rad
        return q

    def joint_configuration(self, config_index: int, first_joint_rad: float) -> np.ndarray:
        """Arm joint values [rad] of a stored configuration with the first joint set."""
        return self.joint_configurations([config_index], [first_joint_rad])[0]

    def query(self, robot: Robot, base_poses: np.ndarray, disc_centres: np.ndarray,
              disc_normals: np.ndarray, lift_heights_m: np.ndarray | float | None = None,
              occupancy: 'Occupancy | None' = None,
              approach_cone_deg: float | None = None) -> 'QueryResult':
        """
        Answer, for every (base pose, disc) pair, whether and how the tool reaches the disc.

        :param robot: the robot the map was built for (the lift, base geometry and joint
            limits are taken from it).
        :param base_poses: (N, 3) rows of x [m], y [m], yaw [rad] of base_link in the world.
        :param disc_centres: (M, 3) disc centres in the world [m].
        :param disc_normals: (M, 3) disc normals in the world, pointing out of the surface
            (the tool approaches along -normal); normalised here.
        :param lift_heights_m: lift position per base pose (N,), one for all, or None for
            the lift's lower limit [m].
        :param occupancy: world voxels the arm must keep out of (environment collision).
        :param approach_cone_deg: acceptance cone about -normal [deg]; default and
            maximum: the cone the map was built for.
        """
        if robot.description_hash != self.metadata['robot_hash']:
            raise ReachabilityMapError(
                f'this map was built for robot hash {self.metadata["robot_hash"]}; '
                f'{robot.description_path} has hash {robot.description_hash}')
        bases = _finite_array('base_poses', base_poses, (None, 3))
        centres = _finite_array('disc_centres', disc_centres, (None, 3))
        normals = _finite_array('disc_normals', disc_normals, (len(centres), 3))
        length = np.linalg.norm(normals, axis=1)
        if np.any(length < 1e-9):
            raise InputError(f'disc_normals row {int(np.argmax(length < 1e-9))} has zero length')
        normals = normals / length[:, None]
        lifts = self._lift_heights(robot, lift_heights_m, len(bases))
        cone = self.cone_deg if approach_cone_deg is None else float(approach_cone_deg)
        if not 0.0 < cone <= self.cone_deg + 1e-9:
            raise InputError(
                f'approach_cone_deg = {approach_cone_deg}; expected in (0, {self.cone_deg}] '
                '(the cone the map was built for)')

        world_T_mount = world_T_base(bases) @ robot.base_T_mount(lifts)
        # float32 from here: the pair arrays are the query's whole cost, and their error
        # (~1e-7 m) is far below a cell.
        rotation = world_T_mount[:, :3, :3].astype(np.float32)             # world_R_mount
        offset = (centres[None, :, :] - world_T_mount[:, None, :3, 3]).astype(np.float32)
        point = offset @ rotation                          # (N, M, 3): mount_R_world @ offset
        inward = -(normals.astype(np.float32) @ rotation)
        px, py = point[..., 0], point[..., 1]
        radius = np.hypot(px, py)
        # Turn each pair by minus the disc's azimuth (cos, sin without trigonometry).
        on_axis = radius < 1e-9
        cos_a = np.where(on_axis, 1.0, px / np.where(on_axis, 1.0, radius)).astype(np.float32)
        sin_a = np.where(on_axis, 0.0, py / np.where(on_axis, 1.0, radius)).astype(np.float32)
        desired = np.stack([cos_a * inward[..., 0] + sin_a * inward[..., 1],
                            -sin_a * inward[..., 0] + cos_a * inward[..., 1],
                            inward[..., 2]], axis=-1)
        radial_cell = np.floor(radius / self.resolution_m)
        height_cell = np.floor(point[..., 2] / self.resolution_m) - self.lowest_height_cell
        inside = (radial_cell < self.radial_cells) & (height_cell >= 0)
        cell = height_cell * self.radial_cells + radial_cell
        flat_key = np.where(inside, cell, 0).astype(np.int64) * self.bins + \
            direction_bin(desired, self.per_face)
        row = np.where(inside, self._row_of_key[np.minimum(flat_key, len(self._row_of_key) - 1)],
                       -1)
        found = row >= 0

        shape = found.shape
        reachable = np.zeros(shape, dtype=bool)
        chosen = np.full(shape, -1, dtype=np.int64)
        first_joint = np.zeros(shape)
        angle = np.full(shape, np.nan)
        pairs = np.flatnonzero(found)
        # Every kept candidate of each pair: exact cone and joint 1's limits first (cheap),
        # then collisions, best manipulability first.
        config = self.candidates[row.ravel()[pairs]].astype(np.int64)           # (P, K)
        present = config >= 0
        config_safe = np.where(present, config, 0)
        cosine = np.einsum('pkj,pj->pk', self._arrays['config_approach'][config_safe].astype(
            float), desired.reshape(-1, 3)[pairs])
        limits = np.asarray(self.metadata['joint_limits'])[0]
        held_first = float(self.metadata['held_joints'][robot.arm_joints[0]])
        azimuth = np.arctan2(py.ravel()[pairs], px.ravel()[pairs]).astype(float)
        q1 = held_first + azimuth[:, None] - self._arrays['config_azimuth'][config_safe]
        q1 = limits[0] + np.mod(q1 - limits[0], 2.0 * math.pi)
        valid = present & (cosine >= math.cos(math.radians(cone))) & (q1 <= limits[1] + 1e-9)
        score = np.where(valid, self._arrays['config_manipulability'][config_safe], -np.inf)
        order = np.argsort(-score, axis=1, kind='stable')
        accepted_slot = np.full(len(pairs), -1)
        for rank in range(config.shape[1]):
            slot = order[:, rank]
            trying = np.flatnonzero((accepted_slot < 0) & valid[np.arange(len(pairs)), slot])
            if not len(trying):
                break
            slot = slot[trying]
            base_index = pairs[trying] // shape[1]
            ok = self._collision_free(robot, config[trying, slot], q1[trying, slot], base_index,
                                      world_T_mount, lifts, occupancy)
            accepted_slot[trying[ok]] = slot[ok]
        done = np.flatnonzero(accepted_slot >= 0)
        slot = accepted_slot[done]
        flat = pairs[done]
        reachable.ravel()[flat] = True
        chosen.ravel()[flat] = config[done, slot]
        first_joint.ravel()[flat] = q1[done, slot]
        angle.ravel()[flat] = np.degrees(np.arccos(np.clip(cosine[done, slot], -1.0, 1.0)))
        manip = np.zeros(shape)
        manip[reachable] = self._arrays['config_manipulability'][chosen[reachable]]
        return QueryResult(self, reachable, manip, chosen, first_joint, angle)

    def _lift_heights(self, robot: Robot, lift, count: int) -> np.ndarray:
        low, high = robot.lift_limits_m
        if lift is None:
            return np.full(count, low)
        lifts = np.broadcast_to(np.asarray(lift, dtype=float), (count,)).copy() \
            if np.ndim(lift) == 0 else _finite_array('lift_heights_m', lift, (count,))
        if not np.all(np.isfinite(lifts)) or np.any(lifts < low - 1e-9) or \
                np.any(lifts > high + 1e-9):
            raise InputError(f'lift_heights_m {lift!r} outside the lift range [{low}, {high}] m')
        return lifts

    def _collision_free(self, robot: Robot, config: np.ndarray, q1: np.ndarray,
                        base_index: np.ndarray, world_T_mount: np.ndarray, lifts: np.ndarray,
                        occupancy: 'Occupancy | None') -> np.ndarray:
        """Check candidate configurations against the robot's base and the environment."""
        free = np.ones(len(config), dtype=bool)
        if not len(config):
            return free
        # The base: only configurations reaching below its top can touch it. Raising the
        # lift lowers the base in the mount frame; lift-carried parts stay put.
        lift_rise = (lifts[base_index] - robot.lift_limits_m[0]) * \
            float(robot.lift_axis_in_base @ robot.base_T_mount_at_zero_lift[:3, 2])
        stationary = self.metadata['stationary_top_m']
        carried = self.metadata['carried_top_m']
        top = np.maximum(-np.inf if stationary is None else stationary - lift_rise,
                         -np.inf if carried is None else carried)
        margin = self.metadata['options']['collision_margin_m']
        low = self._arrays['config_lowest_m'][config].astype(float) <= top + margin + 0.002
        if np.any(low):
            free[low] = self._free_of_robot(robot, config[low], q1[low], lifts[base_index[low]])
        if occupancy is not None and np.any(free):
            check = np.flatnonzero(free)
            chain = self._chain(robot)
            skeleton = self._world_skeletons(robot, config[check], q1[check],
                                             world_T_mount[base_index[check]])
            free[check] = ~occupancy.collides(skeleton, chain.segment_radii)
        return free

    def _world_skeletons(self, robot: Robot, config: np.ndarray, q1: np.ndarray,
                         world_T_mount: np.ndarray) -> np.ndarray:
        """
        Arm skeletons (P, n + 1, 3) in the world of stored configurations at joint 1.

        Forward kinematics runs once per distinct stored configuration (pairs share few), at
        the held joint 1; turning joint 1 about its axis (the map's symmetry) and placing
        the mount then make one rigid motion per pair, exact and far cheaper than a chain
        per pair. float32: its error (~1e-7 m) is far below a voxel.
        """
        chain = self._chain(robot)
        unique, inverse = np.unique(config, return_inverse=True)
        held = float(self.metadata['held_joints'][robot.arm_joints[0]])
        reference = forward_kinematics(
            chain, self.joint_configurations(unique, np.full(len(unique), held))).skeleton
        axis = chain.placements[0][:3, :3] @ chain.axes[0]
        axis = axis / np.linalg.norm(axis)
        origin = chain.placements[0][:3, 3]
        # Rodrigues: mount_R(turn) = I + sin K + (1 - cos) K^2 about joint 1's axis.
        cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                          [-axis[1], axis[0], 0.0]])
        turn = np.asarray(q1, dtype=float) - held
        turned = np.eye(3) + np.sin(turn)[:, None, None] * cross + \
            (1.0 - np.cos(turn))[:, None, None] * (cross @ cross)
        # Sums of broadcast products: numpy's batched matmul of 3 x 3 blocks costs more.
        world_R = world_T_mount[:, :3, :3]
        rotation = (world_R[:, :, :, None] * turned[:, None, :, :]).sum(axis=2)   # (P, 3, 3)
        offset = world_T_mount[:, :3, 3] + world_R @ origin - rotation @ origin
        rotation, offset = rotation.astype(np.float32), offset.astype(np.float32)
        points = reference.astype(np.float32)[inverse]                         # (P, n + 1, 3)
        world = np.empty_like(points)
        for i in range(3):
            world[..., i] = points[..., 0] * rotation[:, None, i, 0] + \
                points[..., 1] * rotation[:, None, i, 1] + \
                points[..., 2] * rotation[:, None, i, 2] + offset[:, None, i]
        return world

    def _chain(self, robot: Robot) -> ArmChain:
        cached = self.__dict__.get('_cached_chain')
        if cached is None or cached[0] != robot.description_hash:
            cached = (robot.description_hash, arm_chain(robot))
            self.__dict__['_cached_chain'] = cached
        return cached[1]

    def _free_of_robot(self, robot: Robot, config, q1, lifts) -> np.ndarray:
        state = self.__dict__.setdefault('_query_collision', {})
        if state.get('robot_hash') != robot.description_hash:
            split = _split_collisions(robot)
            state.update(robot_hash=robot.description_hash, model=split.query_model,
                         data=robot.model.createData(),
                         geometry_data=_geometry_data(
                             split.query_model, self.metadata['options']['collision_margin_m']))
        free = np.ones(len(config), dtype=bool)
        if not len(state['model'].collisionPairs):
            return free
        for i in range(len(config)):
            q = robot.configuration(self.joint_configuration(int(config[i]), float(q1[i])),
                                    float(lifts[i]))
            free[i] = not pin.computeCollisions(robot.model, state['data'], state['model'],
                                                state['geometry_data'], q, True)
        return free


@dataclass(frozen=True)
class QueryResult:
    """The answer of :meth:`ReachabilityMap.query` for N base poses x M discs."""

    reachability_map: ReachabilityMap
    #: (N, M) bool: the tool reaches the disc within the cone, collision-free.
    reachable: np.ndarray
    #: (N, M) manipulability of the chosen configuration (0 where unreachable).
    manipulability: np.ndarray
    #: (N, M) index of the chosen stored configuration (-1 where unreachable).
    config_index: np.ndarray
    #: (N, M) value of the first arm joint for the chosen configuration [rad].
    first_joint_rad: np.ndarray
    #: (N, M) angle between the tool's approach and the disc's inward normal [deg].
    approach_angle_deg: np.ndarray

    def joint_configuration(self, base: int, disc: int) -> np.ndarray:
        """Arm joint values [rad] that reach disc ``disc`` from base pose ``base``."""
        if not self.reachable[base, disc]:
            raise InputError(f'disc {disc} is not reachable from base pose {base}')
        return self.reachability_map.joint_configuration(
            int(self.config_index[base, disc]), float(self.first_joint_rad[base, disc]))


#: Cells of an :class:`Occupancy` voxel grid at most (its box, padded by the link radius):
#: the distance field costs about 20 bytes a cell while it is built, so 2 x 10^7 cells
#: (an 8 m x 5 m x 2 m fixture at 2 cm) stay under half a gigabyte.
MAX_OCCUPANCY_CELLS = 20_000_000
#: Segment samples looked up at once (memory: about 40 bytes each).
_SAMPLES_PER_BLOCK = 1 << 20


class Occupancy:
    """
    World voxels the arm must stay out of, e.g. from the fixture's point cloud.

    A link collides when a sample of its skeleton segment (taken at the voxel size) lies in
    a voxel whose centre is within the widest link radius plus a voxel diagonal of an
    occupied voxel's centre. That distance is read off a Euclidean distance transform of
    the voxels, built once per radius; a segment whose midpoint is farther from every
    occupied voxel than half its length plus that bound cannot collide and is not sampled.
    """

    def __init__(self, points: np.ndarray, resolution_m: float = 0.02):
        """
        Voxelise ``points`` (N, 3) [m] at ``resolution_m``.

        :raises InputError: a resolution that is not positive, or a voxel box of more than
            :data:`MAX_OCCUPANCY_CELLS` cells (counted before anything is allocated).
        """
        points = _finite_array('occupancy points', points, (None, 3))
        if not resolution_m > 0:
            raise InputError(f'occupancy resolution_m = {resolution_m}; expected > 0')
        self.resolution_m = float(resolution_m)
        self.points = points
        self._cells = np.unique(np.floor(points / self.resolution_m).astype(np.int64), axis=0)
        if len(self._cells):
            self._check_size(self._cells.max(axis=0) - self._cells.min(axis=0) + 1)
        self._fields: dict[float, tuple] = {}

    def _check_size(self, shape: np.ndarray) -> None:
        cells = float(np.prod(shape.astype(float)))
        if cells > MAX_OCCUPANCY_CELLS:
            extent = ' x '.join(f'{n * self.resolution_m:.2f}' for n in shape)
            raise InputError(
                f'the occupancy voxels span {extent} m: {cells:.3g} cells of '
                f'{self.resolution_m} m; expected at most {MAX_OCCUPANCY_CELLS:.3g}: cut the '
                'cloud (surface.region_of_interest) or raise planning.occupancy_resolution_m')

    def _field(self, radius_m: float) -> tuple:
        """Return the grid origin and shape [cells] and which voxels a skeleton may not enter."""
        key = round(radius_m, 4)
        if key not in self._fields:
            bound = radius_m / self.resolution_m + math.sqrt(3.0)
            # Voxels beyond the padding are farther than the bound in one axis alone, and a
            # point outside the grid is no nearer the fixture than the border voxel it is
            # clamped to (the projection onto a box holding the fixture).
            pad = int(math.ceil(bound)) + 1
            origin = self._cells.min(axis=0) - pad
            shape = self._cells.max(axis=0) - origin + 1 + pad
            self._check_size(shape)
            occupied = np.zeros(shape, dtype=bool)
            index = self._cells - origin
            occupied[index[:, 0], index[:, 1], index[:, 2]] = True
            blocked = distance_transform_edt(~occupied) <= bound
            self._fields[key] = (origin, shape, blocked.ravel())
        return self._fields[key]

    def collides(self, skeletons: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(P,) bool: which skeletons (P, n + 1, 3) have a checked segment in the grid."""
        collides = np.zeros(len(skeletons), dtype=bool)
        checked = np.flatnonzero(radii > 0)
        if not len(checked) or not len(self._cells) or not len(skeletons):
            return collides
        origin, shape, blocked = self._field(float(radii.max()))
        strides = (int(shape[1] * shape[2]), int(shape[2]), 1)
        # Voxel coordinates relative to the grid, in float32 (a 20 m fixture at 5 mm is
        # 4000 voxels across, where float32 still resolves 1e-3 of a voxel).
        voxels = (skeletons / np.float32(self.resolution_m) - origin.astype(np.float32)).astype(
            np.float32)
        for k in checked:
            rows = np.flatnonzero(~collides)
            if not len(rows):
                break
            start, end = voxels[rows, k], voxels[rows, k + 1]
            # Samples one voxel apart at most along the longest segment, as many for all.
            count = max(2, int(math.ceil(float(np.max(np.linalg.norm(end - start, axis=-1))))) + 1)
            fractions = np.linspace(0.0, 1.0, count, dtype=np.float32)[None]
            block = max(1, _SAMPLES_PER_BLOCK // count)
            for first in range(0, len(rows), block):
                part = slice(first, first + block)
                index = 0
                # One axis at a time: three (block, count) passes are cheaper than one
                # (block, count, 3); clamped to the grid, truncation is the floor.
                for axis in range(3):
                    value = fractions * (end[part, axis] - start[part, axis])[:, None]
                    value += start[part, axis, None]
                    np.clip(value, 0.0, float(shape[axis] - 1), out=value)
                    index = index + value.astype(np.int32) * np.int32(strides[axis])
                collides[rows[part]] |= blocked.take(index).any(axis=1)
        return collides


_METADATA_KEYS = {
    'robot_name': str, 'robot_hash': str, 'arm_joints': list, 'options': dict,
    'sampled_joints': list, 'joint_grid': list, 'held_joints': dict, 'joint_limits': list,
    'lift_limits_m': list, 'radial_cells': int, 'lowest_height_cell': int,
    'stored_configurations': int, 'keys': int, 'content_hash': str}
_OPTION_KEYS = ('resolution_m', 'direction_bins_per_face', 'approach_cone_deg',
                'configurations_per_bin', 'collision_margin_m')


def _integrity_problem(arrays: dict, metadata: dict) -> str | None:
    """
    Check a loaded map's arrays against its metadata; say what is wrong, or None.

    The metadata's content hash (SHA-256 of the arrays, as :meth:`ReachabilityMap.build`
    computes it) must match, every key the query reads must be there with its type, and
    the arrays' shapes and value ranges must agree with the metadata.
    """
    if not isinstance(metadata, dict):
        return f'its metadata is a {type(metadata).__name__}, not a mapping'
    for key, kind in _METADATA_KEYS.items():
        if key not in metadata:
            return f'its metadata has no key {key!r}'
        if not isinstance(metadata[key], kind) or isinstance(metadata[key], bool):
            return (f'its metadata key {key!r} is {metadata[key]!r}; expected a '
                    f'{kind.__name__}')
    for key in ('stationary_top_m', 'carried_top_m'):
        if key not in metadata:
            return f'its metadata has no key {key!r}'
    options = metadata['options']
    for key in _OPTION_KEYS:
        if not isinstance(options.get(key), (int, float)) or isinstance(options.get(key), bool):
            return f'its metadata options.{key} is {options.get(key)!r}; expected a number'
    digest = hashlib.sha256()
    for name in sorted(arrays):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(arrays[name]).tobytes())
    if digest.hexdigest() != metadata['content_hash']:
        return (f'its arrays hash to {digest.hexdigest()}, but its metadata records '
                f'content_hash {metadata["content_hash"]}')
    joints = metadata['arm_joints']
    sampled, held, grid = metadata['sampled_joints'], metadata['held_joints'], \
        metadata['joint_grid']
    if not set(sampled) | set(held) <= set(joints) or len(grid) != len(sampled):
        return (f'its joints disagree: arm {joints}, sampled {sampled}, held {sorted(held)}, '
                f'{len(grid)} joint grids')
    if not all(len(values) and np.all(np.isfinite(np.asarray(values, dtype=float)))
               for values in grid):
        return 'a joint grid is empty or not finite'
    keys, candidates = arrays['keys'], arrays['candidates']
    stored, per_bin = metadata['stored_configurations'], int(options['configurations_per_bin'])
    bins = 6 * int(options['direction_bins_per_face']) ** 2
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
    height_cells = int(metadata.get('height_cells', 0) or 0)
    key_bound = metadata['radial_cells'] * height_cells * bins if height_cells else 2 ** 31
    if len(keys) and (keys[0] < 0 or keys[-1] >= key_bound or np.any(np.diff(keys) <= 0)):
        return (f'array keys is not increasing within [0, {key_bound}) (from {keys.min()} to '
                f'{keys.max()})')
    if len(candidates) and (candidates.min() < -1 or candidates.max() >= stored or
                            np.any(candidates[:, 0] < 0)):
        return (f'array candidates has indices from {candidates.min()} to {candidates.max()}; '
                f'expected -1 (none) or 0 .. {stored - 1}, and a first one in every row')
    sizes = np.array([len(values) for values in grid])
    index = arrays['config_grid_index']
    if len(index) and np.any(index.max(axis=0) >= sizes):
        return (f'array config_grid_index reaches {index.max(axis=0).tolist()}; the joint '
                f'grids hold {sizes.tolist()} values')
    for name in ('config_azimuth', 'config_approach', 'config_manipulability',
                 'config_lowest_m'):
        values = arrays[name].astype(np.float64)
        if not np.all(np.isfinite(values)):
            return f'array {name} has {int(np.sum(~np.isfinite(values)))} non-finite values'
    if np.any(arrays['config_manipulability'] < 0):
        return 'array config_manipulability has negative values'
    return None


def _finite_array(name: str, value, shape: tuple) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f'{name} must be numbers; got {type(value).__name__}') from None
    if array.ndim != len(shape) or any(s is not None and a != s
                                       for a, s in zip(array.shape, shape)):
        expected = ' x '.join('N' if s is None else str(s) for s in shape)
        raise InputError(f'{name} has shape {array.shape}; expected {expected}')
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        raise InputError(f'{name} has a non-finite value {array[tuple(bad)]} at index '
                         f'{tuple(int(i) for i in bad)}')
    return array


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def world_T_base(bases: np.ndarray) -> np.ndarray:
    """Floor poses (N, 3) of x [m], y [m], yaw [rad] as 4x4 transforms (N, 4, 4)."""
    bases = np.atleast_2d(np.asarray(bases, dtype=float))
    poses = np.zeros((len(bases), 4, 4))
    cos_y, sin_y = np.cos(bases[:, 2]), np.sin(bases[:, 2])
    poses[:, 0, 0], poses[:, 0, 1] = cos_y, -sin_y
    poses[:, 1, 0], poses[:, 1, 1] = sin_y, cos_y
    poses[:, 2, 2] = poses[:, 3, 3] = 1.0
    poses[:, 0, 3], poses[:, 1, 3] = bases[:, 0], bases[:, 1]
    return poses


#: The default map's build parameters in the source tree (installed: the share directory).
DEFAULT_MAP_OPTIONS_FILE = Path(__file__).resolve().parents[2] / 'config' / \
    'reachability_map.yaml'


def default_map_options_file() -> Path | None:
    """
    Return ``config/reachability_map.yaml``: of the source tree, else of the installed package.

    The installed one is ``<prefix>/share/bpo_ros/config/`` of the first prefix in
    ``$AMENT_PREFIX_PATH`` that has it (where ament_index finds the package), or of
    ``sys.prefix``; None if there is none.
    """
    if DEFAULT_MAP_OPTIONS_FILE.is_file():
        return DEFAULT_MAP_OPTIONS_FILE
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        installed = Path(prefix) / 'share' / 'bpo_ros' / 'config' / 'reachability_map.yaml'
        if installed.is_file():
            return installed
    return None


def default_map_options() -> MapOptions:
    """Build parameters of the default map: :func:`default_map_options_file`, else defaults."""
    path = default_map_options_file()
    return load_map_options(path) if path is not None else MapOptions()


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
    root = os.environ.get('BPO_ROS_CACHE') or os.path.join(
        os.environ.get('XDG_CACHE_HOME') or os.path.expanduser('~/.cache'), 'bpo_ros')
    key = hashlib.sha256(json.dumps([FORMAT_VERSION, robot.description_hash, asdict(options)],
                                    sort_keys=True).encode()).hexdigest()[:16]
    return Path(root) / 'maps' / f'{robot.name}-{key}.npz'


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


__all__ = ['MapOptions', 'ReachabilityMap', 'QueryResult', 'Occupancy', 'default_map_path',
           'default_map_options', 'default_map_options_file', 'load_map_options',
           'direction_bin', 'direction_bin_geometry', 'world_T_base',
           'FORMAT_VERSION']

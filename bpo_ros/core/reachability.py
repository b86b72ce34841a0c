"""
The offline reachability map (RM) of the paper's section III-C, and its query.

The map stores, under each key (a (radial distance, height) cell about the first arm
joint's axis in the arm mount frame, and a bin of approach directions), the best few arm
configurations whose tool point lies in the cell and whose approach lies within the map's
cone of the bin. It is built by :mod:`~bpo_ros.core.reachability_build` and kept in the
file format of :mod:`~bpo_ros.core.reachability_format`.

A query turns every (base pose, disc) pair into its key: one index into a dense
(cell, bin) -> row table, no search. It then checks the exact angle between each kept
configuration's approach and the disc's inward normal, recovers joint 1 from the disc's
azimuth (the map's symmetry) against its limits, and checks collisions, best
manipulability first: the pairs of arm links with the robot's base (those the build could
not check, see :mod:`~bpo_ros.core.collision_split`) and, if given, the arm's skeleton
against the environment (:class:`~bpo_ros.core.environment.Occupancy`).

A map may be queried from several threads at once: its collision scratch data
(pinocchio ``Data`` and ``GeometryData``) is per thread
(:class:`~bpo_ros.core.collision_split.QueryCollisions`).
"""

from dataclasses import dataclass
import math
import threading
import types

from bpo_ros.core.collision_split import QueryCollisions
from bpo_ros.core.environment import Occupancy
from bpo_ros.core.errors import finite_array, InputError, ReachabilityMapError
from bpo_ros.core.kinematics import arm_chain, ArmChain, forward_kinematics
from bpo_ros.core.reachability_build import build_map
from bpo_ros.core.reachability_format import direction_bin, MapOptions, read_map_file
from bpo_ros.core.reachability_format import write_map_file
from bpo_ros.core.robot import Robot
import numpy as np


#: Collision checks left in a query below which all remaining ranks are checked at once.
_CHECKS_AT_ONCE = 4096
#: Pairs below which :meth:`ReachabilityMap.world_skeleton_points` sorts to find the
#: distinct configurations (faster than its table over all stored ones there).
_SORT_BELOW = 20_000


class ReachabilityMap:
    """
    Where the arm's tool can be, in which approach directions, with which manipulability.

    Build with :meth:`build` (or the ``build_reachability_map`` command), keep with
    :meth:`save`, get back with :meth:`load`, ask with :meth:`query`.
    """

    def __init__(self, arrays: dict[str, np.ndarray], metadata: dict):
        """
        Wrap a map's arrays and metadata (as :meth:`build` makes them or a file holds them).

        :raises ReachabilityMapError: the metadata lacks a key the map reads, or holds one
            it cannot use.
        """
        try:
            self._unpack(arrays, metadata)
        except (KeyError, IndexError, TypeError, ValueError, AttributeError) as error:
            raise ReachabilityMapError(
                f'reachability map metadata is unusable ({type(error).__name__}: {error}); '
                'rebuild it with: build_reachability_map') from None
        self._lock = threading.Lock()

    def _unpack(self, arrays: dict, metadata: dict) -> None:
        self._arrays = arrays
        self.metadata = metadata
        arm_joints = metadata['arm_joints']
        self._sampled_columns = [arm_joints.index(j) for j in metadata['sampled_joints']]
        self._held = {arm_joints.index(j): float(v) for j, v in metadata['held_joints'].items()}
        self._held_first = float(metadata['held_joints'][arm_joints[0]])
        self._grid = [np.asarray(v, dtype=float) for v in metadata['joint_grid']]
        self._first_limits = np.asarray(metadata['joint_limits'], dtype=float)[0, :2]
        self._tops = (metadata['stationary_top_m'], metadata['carried_top_m'])
        self._margin_m = float(metadata['options']['collision_margin_m'])
        self.resolution_m = float(metadata['options']['resolution_m'])
        self.per_face = int(metadata['options']['direction_bins_per_face'])
        self.cone_deg = float(metadata['options']['approach_cone_deg'])
        self.bins = 6 * self.per_face ** 2
        self.radial_cells = int(metadata['radial_cells'])
        self.lowest_height_cell = int(metadata['lowest_height_cell'])
        self.keys = arrays['keys']
        self.candidates = arrays['candidates']
        # Dense (cell, bin) -> row table: a key's row is one index, no search.
        cells = self.radial_cells * (int(metadata.get('height_cells', 0)) or
                                     (int(self.keys.max(initial=0)) // self.bins //
                                      self.radial_cells + 1))
        self._row_of_key = np.full(cells * self.bins, -1, dtype=np.int32)
        self._row_of_key[self.keys] = np.arange(len(self.keys), dtype=np.int32)

    # -- build and file --------------------------------------------------------------------

    @classmethod
    def build(cls, robot: Robot, options: MapOptions = MapOptions(), jobs: int = 1,
              progress=None) -> 'ReachabilityMap':
        """
        Build the map of ``robot``'s arm (:func:`~bpo_ros.core.reachability_build.build_map`).

        :param jobs: worker processes evaluating the joint grid (1 = this process).
        :param progress: a text stream for a progress bar (e.g. ``sys.stderr``), or None.
        """
        return cls(*build_map(robot, options, jobs, progress))

    def save(self, path):
        """Write the map to ``path`` (.npz) atomically: a temporary file, then a rename."""
        return write_map_file(path, self._arrays, self.metadata)

    @classmethod
    def load(cls, path, robot: Robot | None = None) -> 'ReachabilityMap':
        """
        Read a map written by :meth:`save`.

        :param robot: if given, the map must have been built for exactly this robot
            description (URDF and robot.yaml).
        :raises ReachabilityMapError: missing, truncated or corrupt file, another format
            version, another robot, arrays that disagree with the metadata, or metadata
            the map cannot use.
        """
        arrays, metadata = read_map_file(
            path, None if robot is None else robot.description_hash,
            None if robot is None else robot.description_path)
        try:
            return cls(arrays, metadata)
        except ReachabilityMapError as error:
            raise ReachabilityMapError(f'reachability map {path}: {error}') from None

    # -- what stages may read --------------------------------------------------------------

    @property
    def content_hash(self) -> str:
        """SHA-256 of the map's arrays."""
        return self.metadata['content_hash']

    @property
    def arrays(self) -> types.MappingProxyType:
        """Return the map's arrays by name (read-only views; the file format names them)."""
        views = {}
        for name, array in self._arrays.items():
            view = array.view()
            view.flags.writeable = False
            views[name] = view
        return types.MappingProxyType(views)

    @property
    def stored_configurations(self) -> int:
        """How many arm configurations the map stores."""
        return int(len(self._arrays['config_azimuth']))

    @property
    def reach_m(self) -> float:
        """Farthest radial distance of a stored tool point from joint 1's axis [m] (a bound)."""
        return self.radial_cells * self.resolution_m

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

    # -- query -----------------------------------------------------------------------------

    def query(self, robot: Robot, base_poses: np.ndarray, disc_centres: np.ndarray,
              disc_normals: np.ndarray, lift_heights_m: np.ndarray | float | None = None,
              occupancy: Occupancy | None = None, approach_cone_deg: float | None = None,
              asked: np.ndarray | None = None) -> 'QueryResult':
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
        :param asked: (N, M) bool, or None for all: the pairs to answer; the others are
            answered unreachable without being checked (each pair's answer is its own, so
            an asked pair's is the same as in a query of all).
        """
        if robot.description_hash != self.metadata['robot_hash']:
            raise ReachabilityMapError(
                f'this map was built for robot hash {self.metadata["robot_hash"]}; '
                f'{robot.description_path} has hash {robot.description_hash}')
        bases = finite_array('base_poses', base_poses, (None, 3))
        centres = finite_array('disc_centres', disc_centres, (None, 3))
        normals = finite_array('disc_normals', disc_normals, (len(centres), 3))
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
        row, point, inside, desired = self._rows(world_T_mount, centres, normals)
        if asked is None:
            pairs = np.flatnonzero(row >= 0)
        else:
            asked = np.asarray(asked)
            if asked.shape != row.shape or asked.dtype != bool:
                raise InputError(f'asked has shape {asked.shape} and dtype {asked.dtype}; '
                                 f'expected bool {row.shape} (base poses x discs)')
            pairs = np.flatnonzero((row >= 0) & asked)
        # Every kept candidate of each pair: exact cone and joint 1's limits first (cheap),
        # then collisions, best manipulability first.
        config = self.candidates[row.ravel()[pairs]].astype(np.int64)           # (P, K)
        present = config >= 0
        config_safe = np.where(present, config, 0)
        cosine = np.einsum('pkj,pj->pk', self._arrays['config_approach'][config_safe].astype(
            float), desired[np.searchsorted(inside, pairs)])
        point = point.reshape(-1, 3)
        azimuth = np.arctan2(point[pairs, 1], point[pairs, 0]).astype(float)
        low, high = self._first_limits
        q1 = self._held_first + azimuth[:, None] - self._arrays['config_azimuth'][config_safe]
        q1 = low + np.mod(q1 - low, 2.0 * math.pi)
        valid = present & (cosine >= math.cos(math.radians(cone))) & (q1 <= high + 1e-9)
        slot = self._accept(robot, config, q1, valid, pairs // row.shape[1], world_T_mount,
                            lifts, occupancy)
        done = np.flatnonzero(slot >= 0)
        slot, flat = slot[done], pairs[done]
        reachable = np.zeros(row.shape, dtype=bool)
        chosen = np.full(row.shape, -1, dtype=np.int64)
        first_joint = np.zeros(row.shape)
        angle = np.full(row.shape, np.nan)
        reachable.ravel()[flat] = True
        chosen.ravel()[flat] = config[done, slot]
        first_joint.ravel()[flat] = q1[done, slot]
        angle.ravel()[flat] = np.degrees(np.arccos(np.clip(cosine[done, slot], -1.0, 1.0)))
        manip = np.zeros(row.shape)
        manip[reachable] = self._arrays['config_manipulability'][chosen[reachable]]
        return QueryResult(self, reachable, manip, chosen, first_joint, angle)

    def _rows(self, world_T_mount: np.ndarray, centres: np.ndarray,
              normals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        Return each pair's map row (N, M) (-1: no key), disc in the mount frame and approach.

        The approach, of the pairs inside the map's cells only (flat indices ``inside``,
        ascending; (I, 3)), is the disc's inward normal in the mount frame turned by minus
        the disc's azimuth (the frame the map's approaches are stored in).
        """
        # float32 from here: the pair arrays are the query's whole cost, and their error
        # (~1e-7 m) is far below a cell.
        rotation = world_T_mount[:, :3, :3].astype(np.float32)             # world_R_mount
        offset = (centres[None, :, :] - world_T_mount[:, None, :3, 3]).astype(np.float32)
        point = offset @ rotation                          # (N, M, 3): mount_R_world @ offset
        inward = -(normals.astype(np.float32) @ rotation)
        px, py = point[..., 0], point[..., 1]
        radius = np.hypot(px, py)
        radial_cell = np.floor(radius / self.resolution_m)
        height_cell = np.floor(point[..., 2] / self.resolution_m) - self.lowest_height_cell
        # The approach and its bin only for the pairs inside the map's cells (of the
        # collision-free candidates x discs: 20 % on the washbasin, 13 % on the L-counter).
        inside = np.flatnonzero((radial_cell < self.radial_cells) & (height_cell >= 0))
        px, py, radius = px.ravel()[inside], py.ravel()[inside], radius.ravel()[inside]
        inward = inward.reshape(-1, 3)[inside]
        # Turn each pair by minus the disc's azimuth (cos, sin without trigonometry).
        on_axis = radius < 1e-9
        cos_a = np.where(on_axis, 1.0, px / np.where(on_axis, 1.0, radius)).astype(np.float32)
        sin_a = np.where(on_axis, 0.0, py / np.where(on_axis, 1.0, radius)).astype(np.float32)
        desired = np.stack([cos_a * inward[:, 0] + sin_a * inward[:, 1],
                            -sin_a * inward[:, 0] + cos_a * inward[:, 1],
                            inward[:, 2]], axis=-1)
        cell = (height_cell * self.radial_cells + radial_cell).ravel()[inside]
        flat_key = cell.astype(np.int64) * self.bins + direction_bin(desired, self.per_face)
        row = np.full(point.shape[:2], -1, dtype=np.int32)
        row.ravel()[inside] = self._row_of_key[np.minimum(flat_key, len(self._row_of_key) - 1)]
        return row, point, inside, desired

    def _accept(self, robot: Robot, config: np.ndarray, q1: np.ndarray, valid: np.ndarray,
                base_index: np.ndarray, world_T_mount: np.ndarray, lifts: np.ndarray,
                occupancy: Occupancy | None) -> np.ndarray:
        """Return each pair's first valid, collision-free slot (P,), best first; -1: none."""
        score = np.where(valid, self._arrays['config_manipulability'][np.maximum(config, 0)],
                         -np.inf)
        order = np.argsort(-score, axis=1, kind='stable')
        accepted_slot = np.full(len(config), -1)
        for rank in range(config.shape[1]):
            open_pairs = np.flatnonzero(accepted_slot < 0)
            ranked = order[open_pairs, rank:]
            ranked_valid = valid[open_pairs[:, None], ranked]
            if ranked_valid.sum() <= _CHECKS_AT_ONCE:
                # Few checks left: all remaining ranks in one call (each check's answer
                # is its own; the per-call cost of the checks is most of a small query's).
                pair, column = np.nonzero(ranked_valid)
                trying, slot = open_pairs[pair], ranked[pair, column]
                ok = np.zeros(ranked_valid.shape, dtype=bool)
                ok[pair, column] = self._collision_free(
                    robot, config[trying, slot], q1[trying, slot], base_index[trying],
                    world_T_mount, lifts, occupancy)
                found = ok.any(axis=1)
                accepted_slot[open_pairs[found]] = ranked[found, np.argmax(ok[found], axis=1)]
                break
            slot = ranked[:, 0]
            keep = ranked_valid[:, 0]
            trying, slot = open_pairs[keep], slot[keep]
            ok = self._collision_free(robot, config[trying, slot], q1[trying, slot],
                                      base_index[trying], world_T_mount, lifts, occupancy)
            accepted_slot[trying[ok]] = slot[ok]
        return accepted_slot

    def _lift_heights(self, robot: Robot, lift, count: int) -> np.ndarray:
        low, high = robot.lift_limits_m
        if lift is None:
            return np.full(count, low)
        lifts = np.broadcast_to(np.asarray(lift, dtype=float), (count,)).copy() \
            if np.ndim(lift) == 0 else finite_array('lift_heights_m', lift, (count,))
        if not np.all(np.isfinite(lifts)) or np.any(lifts < low - 1e-9) or \
                np.any(lifts > high + 1e-9):
            raise InputError(f'lift_heights_m {lift!r} outside the lift range [{low}, {high}] m')
        return lifts

    def _collision_free(self, robot: Robot, config: np.ndarray, q1: np.ndarray,
                        base_index: np.ndarray, world_T_mount: np.ndarray, lifts: np.ndarray,
                        occupancy: Occupancy | None) -> np.ndarray:
        """Check candidate configurations against the robot's base and the environment."""
        free = np.ones(len(config), dtype=bool)
        if not len(config):
            return free
        # The base: only configurations reaching below its top can touch it. Raising the
        # lift lowers the base in the mount frame; lift-carried parts stay put.
        lift_rise = (lifts[base_index] - robot.lift_limits_m[0]) * \
            float(robot.lift_axis_in_base @ robot.base_T_mount_at_zero_lift[:3, 2])
        stationary, carried = self._tops
        top = np.maximum(-np.inf if stationary is None else stationary - lift_rise,
                         -np.inf if carried is None else carried)
        low = self._arrays['config_lowest_m'][config].astype(float) <= \
            top + self._margin_m + 0.002
        if np.any(low):
            free[low] = self._free_of_robot(robot, config[low], q1[low], lifts[base_index[low]])
        if occupancy is not None and np.any(free):
            check = np.flatnonzero(free)
            points = self.world_skeleton_points(robot, config[check], q1[check], world_T_mount,
                                                base_index[check])
            free[check] = ~occupancy.collides_points(points, self._chain(robot).segment_radii)
        return free

    def world_skeletons(self, robot: Robot, config: np.ndarray, q1: np.ndarray,
                        world_T_mount: np.ndarray) -> np.ndarray:
        """Arm skeletons (P, n + 1, 3) in the world of stored configurations at joint 1."""
        return np.moveaxis(self.world_skeleton_points(robot, config, q1, world_T_mount), -1, 0)

    def world_skeleton_points(self, robot: Robot, config: np.ndarray, q1: np.ndarray,
                              world_T_mount: np.ndarray,
                              base_index: np.ndarray | None = None) -> np.ndarray:
        """
        Arm skeletons, point by point (n + 1, 3, P) in the world, float32.

        :param config: stored configuration of each pair (P,); ``q1`` its joint 1 [rad].
        :param world_T_mount: the arm mount's pose per pair (P, 4, 4), or per base pose
            (N, 4, 4) with ``base_index`` (P,) naming each pair's.

        Forward kinematics runs once per distinct stored configuration (pairs share few), at
        the held joint 1; turning joint 1 about its axis (the map's symmetry) and placing
        the mount then make one rigid motion per pair, exact and far cheaper than a chain
        per pair. Point by point, each coordinate is one contiguous (P,) array. float32:
        its error (~1e-7 m) is far below a voxel.
        """
        chain = self._chain(robot)
        config = np.asarray(config, dtype=np.int64)
        # The distinct configurations in order, and each pair's among them: np.unique's
        # sort for a few pairs, else a table over the stored configurations (a bool table
        # and an uninitialised slot table, read only where written: 0.2-1.5 ms a call
        # against 7-9 ms for a cumulative sum over all 883 150 configurations).
        if len(config) < _SORT_BELOW:
            unique, inverse = np.unique(config, return_inverse=True)
            inverse = inverse.reshape(-1)
        else:
            present = np.zeros(self.stored_configurations + 1, dtype=bool)
            present[config] = True
            unique = np.flatnonzero(present)
            slot = np.empty(len(present), dtype=np.int64)
            slot[unique] = np.arange(len(unique))
            inverse = slot[config]
        held = self._held_first
        reference = forward_kinematics(
            chain, self.joint_configurations(unique, np.full(len(unique), held))).skeleton
        axis = chain.placements[0][:3, :3] @ chain.axes[0]
        axis = axis / np.linalg.norm(axis)
        origin = chain.placements[0][:3, 3]
        # Rodrigues: mount_R(turn) = I + sin K + (1 - cos) K^2 about joint 1's axis.
        cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                          [-axis[1], axis[0], 0.0]])
        turn = np.asarray(q1, dtype=float) - held
        sine, versine = np.sin(turn), 1.0 - np.cos(turn)
        square = cross @ cross
        turned = [[(float(i == j) + sine * cross[i, j]) + versine * square[i, j]
                   for j in range(3)] for i in range(3)]
        mount = world_T_mount if base_index is None else world_T_mount[:, :3, :4]
        pick = slice(None) if base_index is None else base_index
        world_R = [[mount[:, i, j][pick] for j in range(3)] for i in range(3)]
        # world_R @ turned, entry by entry over (P,) arrays (sums of a broadcast
        # (P, 3, 3, 3) product cost three times as much, to the same bits).
        rotation = [[world_R[i][0] * turned[0][j] + world_R[i][1] * turned[1][j] +
                     world_R[i][2] * turned[2][j] for j in range(3)] for i in range(3)]
        offset = [mount[:, i, 3][pick] for i in range(3)]
        if np.any(origin):      # joint 1 off the mount's origin: turning it moves the mount
            offset = [offset[i] + sum(world_R[i][j] * origin[j] for j in range(3)) -
                      sum(rotation[i][j] * origin[j] for j in range(3)) for i in range(3)]
        rotation = [[entry.astype(np.float32) for entry in line] for line in rotation]
        offset = [entry.astype(np.float32) for entry in offset]
        reference = reference.astype(np.float32)
        world = np.empty((chain.dof + 1, 3, len(config)), dtype=np.float32)
        for k in range(chain.dof + 1):
            p = [reference[:, k, j][inverse] for j in range(3)]
            for i in range(3):
                world[k, i] = p[0] * rotation[i][0] + p[1] * rotation[i][1] + \
                    p[2] * rotation[i][2] + offset[i]
        return world

    def _chain(self, robot: Robot) -> ArmChain:
        cached = self.__dict__.get('_cached_chain')
        if cached is None or cached[0] != robot.description_hash:
            cached = (robot.description_hash, arm_chain(robot))
            self.__dict__['_cached_chain'] = cached
        return cached[1]

    def _query_collisions(self, robot: Robot) -> QueryCollisions:
        """Return the robot's query-time collision pairs, made once (a thread-safe object)."""
        with self._lock:
            cached = self.__dict__.get('_cached_collisions')
            if cached is None or cached.description_hash != robot.description_hash:
                cached = QueryCollisions(robot, self._margin_m)
                self.__dict__['_cached_collisions'] = cached
        return cached

    def _free_of_robot(self, robot: Robot, config, q1, lifts) -> np.ndarray:
        return self._query_collisions(robot).free(
            robot, self.joint_configurations(config, q1), lifts)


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


__all__ = ['ReachabilityMap', 'QueryResult', 'world_T_base']

"""
The reachability map asked for one robot: the query of the paper's section III-C.

:class:`ArmReach` is what the planning stages receive: the robot and its map
(:class:`~bpo_ros.core.reachability.ReachabilityMap`), with what the robot's queries
need made once (the arm chain, the robot's query-time collision pairs).

A query turns every (base pose, disc) pair into its key: one index into the map's dense
(cell, bin) -> row table, no search. It then checks the exact angle between each kept
configuration's approach and the disc's inward normal, recovers joint 1 from the disc's
azimuth (the map's symmetry) against its limits, and checks collisions, best
manipulability first: the pairs of arm links with the robot's base (those the build could
not check, see :mod:`~bpo_ros.core.collision_split`) and, if given, the arm's skeleton
against the environment (:class:`~bpo_ros.core.environment.Occupancy`).

Queries may run from several threads at once: nothing here is written after
construction, and the collision scratch data (pinocchio ``Data`` and ``GeometryData``)
is per thread (:class:`~bpo_ros.core.collision_split.QueryCollisions`).
"""

from dataclasses import dataclass
import math

from bpo_ros.core.collision_split import QueryCollisions
from bpo_ros.core.environment import Occupancy, place_skeletons, placed_skeletons_collide
from bpo_ros.core.errors import finite_array, InputError, ReachabilityMapError
from bpo_ros.core.kinematics import arm_chain, forward_kinematics
from bpo_ros.core.reachability_format import direction_bin
from bpo_ros.core.robot import Robot
import numpy as np


#: Collision checks left in a query below which all remaining ranks are checked at once.
_CHECKS_AT_ONCE = 4096
#: Pairs below which :meth:`ArmReach._placing` sorts to find the distinct
#: configurations (faster than its table over all stored ones there).
_SORT_BELOW = 20_000


class ArmReach:
    """
    Where ``robot``'s tool reaches from given base poses, by its reachability map.

    Made once per (robot, map) pair; the stages ask it with :meth:`query` and read the
    map's stored configurations through :meth:`joint_configurations`.
    """

    def __init__(self, robot: Robot, reachability_map):
        """
        Pair ``robot`` with the map built for it.

        :raises ReachabilityMapError: the map was built for another robot description.
        """
        if robot.description_hash != reachability_map.robot_hash:
            raise ReachabilityMapError(
                f'this map was built for robot hash {reachability_map.robot_hash}; '
                f'{robot.description_path} has hash {robot.description_hash}')
        self.robot = robot
        self.reachability_map = reachability_map
        self.chain = arm_chain(robot)
        self.collisions = QueryCollisions(robot, reachability_map.collision_margin_m)
        arrays = reachability_map.arrays
        self._approach = arrays['config_approach']
        self._azimuth = arrays['config_azimuth']
        self._manipulability = arrays['config_manipulability']
        self._lowest_m = arrays['config_lowest_m']

    @property
    def content_hash(self) -> str:
        """SHA-256 of the map's arrays."""
        return self.reachability_map.content_hash

    @property
    def cone_deg(self) -> float:
        """Return the approach cone the map was built for [deg]."""
        return self.reachability_map.cone_deg

    @property
    def reach_m(self) -> float:
        """Farthest radial distance of a stored tool point from joint 1's axis [m] (a bound)."""
        return self.reachability_map.reach_m

    def joint_configurations(self, config_index: np.ndarray,
                             first_joint_rad: np.ndarray) -> np.ndarray:
        """Arm joint values (P, n) of stored configurations with the first joint set."""
        return self.reachability_map.joint_configurations(config_index, first_joint_rad)

    def query(self, base_poses: np.ndarray, disc_centres: np.ndarray,
              disc_normals: np.ndarray, lift_heights_m: np.ndarray | float | None = None,
              occupancy: Occupancy | None = None, approach_cone_deg: float | None = None,
              asked: np.ndarray | None = None) -> 'QueryResult':
        """
        Answer, for every (base pose, disc) pair, whether and how the tool reaches the disc.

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
        robot = self.robot
        bases = finite_array('base_poses', base_poses, (None, 3))
        centres = finite_array('disc_centres', disc_centres, (None, 3))
        normals = finite_array('disc_normals', disc_normals, (len(centres), 3))
        length = np.linalg.norm(normals, axis=1)
        if np.any(length < 1e-9):
            raise InputError(f'disc_normals row {int(np.argmax(length < 1e-9))} has zero length')
        normals = normals / length[:, None]
        lifts = self._lift_heights(lift_heights_m, len(bases))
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
        config = self.reachability_map.candidates[row.ravel()[pairs]].astype(np.int64)  # (P, K)
        present = config >= 0
        config_safe = np.where(present, config, 0)
        cosine = np.einsum('pkj,pj->pk', self._approach[config_safe].astype(
            float), desired[np.searchsorted(inside, pairs)])
        point = point.reshape(-1, 3)
        azimuth = np.arctan2(point[pairs, 1], point[pairs, 0]).astype(float)
        low, high = self.reachability_map.first_joint_limits_rad
        q1 = self.reachability_map.first_joint_held_rad + azimuth[:, None] - \
            self._azimuth[config_safe]
        q1 = low + np.mod(q1 - low, 2.0 * math.pi)
        valid = present & (cosine >= math.cos(math.radians(cone))) & (q1 <= high + 1e-9)
        slot = self._accept(config, q1, valid, pairs // row.shape[1], world_T_mount, lifts,
                            occupancy)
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
        manip[reachable] = self._manipulability[chosen[reachable]]
        return QueryResult(self.reachability_map, reachable, manip, chosen, first_joint, angle)

    def _rows(self, world_T_mount: np.ndarray, centres: np.ndarray,
              normals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        Return each pair's map row (N, M) (-1: no key), disc in the mount frame and approach.

        The approach, of the pairs inside the map's cells only (flat indices ``inside``,
        ascending; (I, 3)), is the disc's inward normal in the mount frame turned by minus
        the disc's azimuth (the frame the map's approaches are stored in).
        """
        store = self.reachability_map
        # float32 from here: the pair arrays are the query's whole cost, and their error
        # (~1e-7 m) is far below a cell.
        rotation = world_T_mount[:, :3, :3].astype(np.float32)             # world_R_mount
        offset = (centres[None, :, :] - world_T_mount[:, None, :3, 3]).astype(np.float32)
        point = offset @ rotation                          # (N, M, 3): mount_R_world @ offset
        inward = -(normals.astype(np.float32) @ rotation)
        px, py = point[..., 0], point[..., 1]
        radius = np.hypot(px, py)
        radial_cell = np.floor(radius / store.resolution_m)
        height_cell = np.floor(point[..., 2] / store.resolution_m) - store.lowest_height_cell
        # The approach and its bin only for the pairs inside the map's cells (of the
        # collision-free candidates x discs: 20 % on the washbasin, 13 % on the L-counter).
        inside = np.flatnonzero((radial_cell < store.radial_cells) & (height_cell >= 0))
        px, py, radius = px.ravel()[inside], py.ravel()[inside], radius.ravel()[inside]
        inward = inward.reshape(-1, 3)[inside]
        # Turn each pair by minus the disc's azimuth (cos, sin without trigonometry).
        on_axis = radius < 1e-9
        cos_a = np.where(on_axis, 1.0, px / np.where(on_axis, 1.0, radius)).astype(np.float32)
        sin_a = np.where(on_axis, 0.0, py / np.where(on_axis, 1.0, radius)).astype(np.float32)
        desired = np.stack([cos_a * inward[:, 0] + sin_a * inward[:, 1],
                            -sin_a * inward[:, 0] + cos_a * inward[:, 1],
                            inward[:, 2]], axis=-1)
        cell = (height_cell * store.radial_cells + radial_cell).ravel()[inside]
        flat_key = cell.astype(np.int64) * store.bins + direction_bin(desired, store.per_face)
        row = np.full(point.shape[:2], -1, dtype=np.int32)
        row.ravel()[inside] = store.row_of_key[np.minimum(flat_key, len(store.row_of_key) - 1)]
        return row, point, inside, desired

    def _accept(self, config: np.ndarray, q1: np.ndarray, valid: np.ndarray,
                base_index: np.ndarray, world_T_mount: np.ndarray, lifts: np.ndarray,
                occupancy: Occupancy | None) -> np.ndarray:
        """Return each pair's first valid, collision-free slot (P,), best first; -1: none."""
        score = np.where(valid, self._manipulability[np.maximum(config, 0)],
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
                    config[trying, slot], q1[trying, slot], base_index[trying],
                    world_T_mount, lifts, occupancy)
                found = ok.any(axis=1)
                accepted_slot[open_pairs[found]] = ranked[found, np.argmax(ok[found], axis=1)]
                break
            slot = ranked[:, 0]
            keep = ranked_valid[:, 0]
            trying, slot = open_pairs[keep], slot[keep]
            ok = self._collision_free(config[trying, slot], q1[trying, slot],
                                      base_index[trying], world_T_mount, lifts, occupancy)
            accepted_slot[trying[ok]] = slot[ok]
        return accepted_slot

    def _lift_heights(self, lift, count: int) -> np.ndarray:
        low, high = self.robot.lift_limits_m
        if lift is None:
            return np.full(count, low)
        lifts = np.broadcast_to(np.asarray(lift, dtype=float), (count,)).copy() \
            if np.ndim(lift) == 0 else finite_array('lift_heights_m', lift, (count,))
        if not np.all(np.isfinite(lifts)) or np.any(lifts < low - 1e-9) or \
                np.any(lifts > high + 1e-9):
            raise InputError(f'lift_heights_m {lift!r} outside the lift range [{low}, {high}] m')
        return lifts

    def _collision_free(self, config: np.ndarray, q1: np.ndarray,
                        base_index: np.ndarray, world_T_mount: np.ndarray, lifts: np.ndarray,
                        occupancy: Occupancy | None) -> np.ndarray:
        """Check candidate configurations against the robot's base and the environment."""
        robot = self.robot
        free = np.ones(len(config), dtype=bool)
        if not len(config):
            return free
        # The base: only configurations reaching below its top can touch it. Raising the
        # lift lowers the base in the mount frame; lift-carried parts stay put.
        lift_rise = (lifts[base_index] - robot.lift_limits_m[0]) * \
            float(robot.lift_axis_in_base @ robot.base_T_mount_at_zero_lift[:3, 2])
        stationary, carried = self.reachability_map.base_tops_m
        top = np.maximum(-np.inf if stationary is None else stationary - lift_rise,
                         -np.inf if carried is None else carried)
        low = self._lowest_m[config].astype(float) <= \
            top + self.reachability_map.collision_margin_m + 0.002
        if np.any(low):
            free[low] = self.collisions.free(
                robot, self.joint_configurations(config[low], q1[low]), lifts[base_index[low]])
        if occupancy is not None and np.any(free):
            check = np.flatnonzero(free)
            free[check] = ~self.environment_collides(config[check], q1[check], world_T_mount,
                                                     base_index[check], occupancy)
        return free

    def environment_collides(self, config: np.ndarray, q1: np.ndarray,
                             world_T_mount: np.ndarray, base_index: np.ndarray,
                             occupancy: Occupancy) -> np.ndarray:
        """
        (P,) bool: which stored configurations at joint 1 collide with ``occupancy``.

        :param config: stored configuration of each pair (P,); ``q1`` its joint 1 [rad].
        :param world_T_mount: the arm mount's pose per base pose (N, 4, 4), ``base_index``
            (P,) naming each pair's.
        """
        collides = np.zeros(len(config), dtype=bool)
        grid = occupancy.grid(self.chain.segment_radii)
        if grid is not None and len(config):
            placed_skeletons_collide(*self._placing(config, q1, world_T_mount, base_index),
                                     *grid, collides)
        return collides

    def world_skeletons(self, config: np.ndarray, q1: np.ndarray, world_T_mount: np.ndarray,
                        base_index: np.ndarray | None = None) -> np.ndarray:
        """
        Arm skeletons (P, n + 1, 3) in the world of stored configurations at joint 1.

        :param world_T_mount: the arm mount's pose per pair (P, 4, 4), or per base pose
            (N, 4, 4) with ``base_index`` (P,) naming each pair's.
        """
        placing = self._placing(config, q1, world_T_mount,
                                np.arange(len(config)) if base_index is None else base_index)
        skeletons = np.empty((len(config), self.chain.dof + 1, 3))
        place_skeletons(*placing, skeletons)
        return skeletons

    def _placing(self, config: np.ndarray, q1: np.ndarray, world_T_mount: np.ndarray,
                 base_index: np.ndarray) -> tuple:
        """
        Return what the compiled placing of skeletons takes, for pairs (P,).

        Forward kinematics runs once per distinct stored configuration (pairs share few),
        at the held joint 1; turning joint 1 about its axis (the map's symmetry) and placing
        the mount then make one rigid motion per pair, exact and far cheaper than a chain
        per pair.
        """
        config = np.asarray(config, dtype=np.int64)
        # The distinct configurations in order, and each pair's among them: np.unique's
        # sort for a few pairs, else a table over the stored configurations (a bool table
        # and an uninitialised slot table, read only where written: 0.2-1.5 ms a call
        # against 7-9 ms for a cumulative sum over all 883 150 configurations).
        if len(config) < _SORT_BELOW:
            unique, inverse = np.unique(config, return_inverse=True)
            inverse = inverse.reshape(-1)
        else:
            present = np.zeros(self.reachability_map.stored_configurations + 1, dtype=bool)
            present[config] = True
            unique = np.flatnonzero(present)
            slot = np.empty(len(present), dtype=np.int64)
            slot[unique] = np.arange(len(unique))
            inverse = slot[config]
        held = self.reachability_map.first_joint_held_rad
        reference = forward_kinematics(
            self.chain, self.joint_configurations(unique, np.full(len(unique), held))).skeleton
        turn = np.asarray(q1, dtype=float) - held
        joint1 = self.chain.placements[0]
        axis = joint1[:3, :3] @ self.chain.axes[0]
        return (np.ascontiguousarray(reference), inverse.astype(np.int64), turn,
                np.asarray(base_index, dtype=np.int64),
                np.ascontiguousarray(world_T_mount[:, :3, :4], dtype=float),
                axis / np.linalg.norm(axis), np.array(joint1[:3, 3], dtype=float))


@dataclass(frozen=True)
class QueryResult:
    """The answer of :meth:`ArmReach.query` for N base poses x M discs."""

    #: The map the configurations are stored in (for :meth:`joint_configuration`).
    reachability_map: object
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
    """
    Floor poses (N, 3) of x [m], y [m], yaw [rad] as 4x4 transforms (N, 4, 4).

    The core's one pose -> matrix; points placed on the floor at poses go through
    :func:`~bpo_ros.core.floor_polygons.transform_polygon` instead (no (N, 4, 4) array,
    and the bits the plans were measured with).
    """
    bases = np.atleast_2d(np.asarray(bases, dtype=float))
    poses = np.zeros((len(bases), 4, 4))
    cos_y, sin_y = np.cos(bases[:, 2]), np.sin(bases[:, 2])
    poses[:, 0, 0], poses[:, 0, 1] = cos_y, -sin_y
    poses[:, 1, 0], poses[:, 1, 1] = sin_y, cos_y
    poses[:, 2, 2] = poses[:, 3, 3] = 1.0
    poses[:, 0, 3], poses[:, 1, 3] = bases[:, 0], bases[:, 1]
    return poses


__all__ = ['ArmReach', 'QueryResult', 'world_T_base']

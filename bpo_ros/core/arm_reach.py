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

Queries may run from several threads at once: the one thing written after construction,
the cache of configurations' skeletons, is written under a lock into rows no query reads
yet, and the collision scratch data (pinocchio ``Data`` and ``GeometryData``) is per
thread (:class:`~bpo_ros.core.collision_split.QueryCollisions`). The loops are compiled
(:mod:`~bpo_ros.core.query_kernels`).
"""

import concurrent.futures
from dataclasses import dataclass
import functools
import math
import os
import threading

from bpo_ros.core.collision_split import QueryCollisions
from bpo_ros.core.environment import Occupancy
from bpo_ros.core.errors import finite_array, InputError, ReachabilityMapError
from bpo_ros.core.kinematics import arm_chain, forward_kinematics
from bpo_ros.core.query_kernels import BASE_COLLIDES, BASE_FREE, BASE_UNCHECKED
from bpo_ros.core.query_kernels import first_free_candidates, map_rows, place_skeletons
from bpo_ros.core.query_kernels import PAIR_REACHED, PAIR_UNDECIDED, reached_pairs
from bpo_ros.core.query_kernels import placed_skeletons_collide, ranked_candidates
from bpo_ros.core.robot import Robot
import numpy as np


#: Skeletons of stored configurations an :class:`ArmReach` keeps at most (168 bytes each
#: for a 6-joint arm: 17 MB); a plan asks a few thousand distinct ones.
MAX_CACHED_SKELETONS = 100_000
#: Most threads a query's compiled loops share (:attr:`ArmReach.threads`).
MAX_QUERY_THREADS = 64
#: Fewest (pose, disc) pairs per thread: below, a split costs more than it saves (a thread's
#: hand-over is some 50 us; a pair 100-500 ns).
PAIRS_PER_THREAD = 20_000
#: What :meth:`~bpo_ros.core.environment.Occupancy.grid` gives, of the same types, for a
#: query without the environment check (the compiled loop then reads none of it).
_NO_GRID = (np.zeros(0, dtype=np.int64), 1.0, np.zeros(3), np.ones(3, dtype=np.int64), 0.0,
            np.zeros(1, dtype=bool), np.zeros(1, dtype=np.uint8))


class ArmReach:
    """
    Where ``robot``'s tool reaches from given base poses, by its reachability map.

    Made once per (robot, map) pair; the stages ask it with :meth:`query` and read the
    map's stored configurations through :meth:`joint_configurations`.
    """

    def __init__(self, robot: Robot, reachability_map, threads: int = 1):
        """
        Pair ``robot`` with the map built for it.

        :param threads: threads each query's compiled loops share (:attr:`threads`).
        :raises ReachabilityMapError: the map was built for another robot description.
        """
        if robot.description_hash != reachability_map.robot_hash:
            raise ReachabilityMapError(
                f'this map was built for robot hash {reachability_map.robot_hash}; '
                f'{robot.description_path} has hash {robot.description_hash}')
        self.threads = threads
        self.robot = robot
        self.reachability_map = reachability_map
        self.chain = arm_chain(robot)
        self.collisions = QueryCollisions(robot, reachability_map.collision_margin_m)
        arrays = reachability_map.arrays
        # What the compiled query loops read (float16 arrays widened once: 14 MB).
        self._approach = arrays['config_approach'].astype(np.float32)
        self._azimuth = arrays['config_azimuth']
        # The cosine and sine of each configuration's azimuth (the kernels turn joint 1 by
        # products of these and the disc's, no trigonometry per pair: 14 MB).
        azimuth = self._azimuth.astype(float)
        self._azimuth_cos_sin = np.ascontiguousarray(np.column_stack([np.cos(azimuth),
                                                                      np.sin(azimuth)]))
        self._manipulability = arrays['config_manipulability']
        self._lowest_m = arrays['config_lowest_m'].astype(np.float32)
        store = reachability_map
        self._layout = (float(store.resolution_m), int(store.lowest_height_cell),
                        int(store.radial_cells),
                        len(store.row_of_key) // (store.bins * store.radial_cells),
                        int(store.bins), int(store.per_face))
        low, high = store.first_joint_limits_rad
        self._first_joint = (float(store.first_joint_held_rad), float(low), float(high))
        # The skeleton cache (_distinct_skeletons): each stored configuration's row in
        # _skeletons, -1 if none.
        self._skeleton_lock = threading.Lock()
        self._skeleton_slot = np.full(store.stored_configurations + 1, -1, dtype=np.int32)
        self._skeletons = np.empty((0, self.chain.dof + 1, 3))
        self._skeleton_count = 0

    @property
    def _joint1_turning(self) -> tuple:
        """Joint 1's unit axis and origin in the mount frame: what turns the skeletons."""
        joint1 = self.chain.placements[0]
        axis = joint1[:3, :3] @ self.chain.axes[0]
        return axis / np.linalg.norm(axis), np.array(joint1[:3, 3], dtype=float)

    @property
    def threads(self) -> int:
        """
        Threads a query's compiled loops share: the pairs split between them.

        Each pair's answer is its own, so the answers are the same whatever the number;
        queries of fewer than :data:`PAIRS_PER_THREAD` pairs per thread use fewer.
        """
        return self._threads

    @threads.setter
    def threads(self, threads: int) -> None:
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or \
                not 1 <= threads <= MAX_QUERY_THREADS:
            raise InputError(f'threads = {threads!r}; expected a whole number in '
                             f'[1, {MAX_QUERY_THREADS}]')
        self._threads = int(threads)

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
              asked: np.ndarray | None = None, threads: int | None = None) -> 'QueryResult':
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
        :param threads: threads this query's loops share; None: :attr:`threads` (a caller
            running queries on several threads itself asks each on one).
        """
        bases, centres, normals, lifts, cone, mounts, asked = self._prepared(
            base_poses, disc_centres, disc_normals, lift_heights_m, approach_cone_deg, asked)
        shape = (len(bases), len(centres))
        store = self.reachability_map
        rows = np.empty(shape, dtype=np.int32)
        asked_pairs = np.zeros((1, 1), dtype=bool) if asked is None \
            else np.ascontiguousarray(asked)

        def key_rows(low, high):
            map_rows(mounts[low:high], centres, normals,
                     asked_pairs if asked is None else asked_pairs[low:high], asked is None,
                     self._layout, store.row_of_key, rows[low:high])
        threads = self._threads if threads is None else threads
        self._split(threads, len(bases), key_rows, per_item=len(centres))
        pairs = np.flatnonzero(rows >= 0)
        # Each pair's candidates within the exact cone and joint 1's limits, best
        # manipulability first; then the first collision-free one.
        width = store.candidates.shape[1]
        config = np.empty((len(pairs), width), dtype=np.int64)
        q1, cosine = np.empty((len(pairs), width)), np.empty((len(pairs), width))
        turned = np.empty((len(pairs), width, 2))
        count = np.empty(len(pairs), dtype=np.int64)
        cos_cone = math.cos(math.radians(cone))

        def rank(low, high):
            ranked_candidates(pairs[low:high], len(centres), rows, mounts, centres, normals,
                              self._layout, store.candidates, self._approach, self._azimuth,
                              self._azimuth_cos_sin, self._manipulability, self._first_joint,
                              cos_cone, config[low:high], q1[low:high], turned[low:high],
                              cosine[low:high], count[low:high])
        self._split(threads, len(pairs), rank)
        rank = self._first_free(config, q1, turned, count, pairs // len(centres), mounts,
                                lifts, occupancy, threads)
        done = np.flatnonzero(rank >= 0)
        rank, flat = rank[done], pairs[done]
        reachable = np.zeros(shape, dtype=bool)
        chosen = np.full(shape, -1, dtype=np.int64)
        first_joint = np.zeros(shape)
        angle = np.full(shape, np.nan)
        reachable.ravel()[flat] = True
        chosen.ravel()[flat] = config[done, rank]
        first_joint.ravel()[flat] = q1[done, rank]
        angle.ravel()[flat] = np.degrees(np.arccos(np.clip(cosine[done, rank], -1.0, 1.0)))
        manip = np.zeros(shape)
        manip[reachable] = self._manipulability[chosen[reachable]]
        return QueryResult(self.reachability_map, reachable, manip, chosen, first_joint, angle)

    def reaches(self, base_poses: np.ndarray, disc_centres: np.ndarray,
                disc_normals: np.ndarray, lift_heights_m: np.ndarray | float | None = None,
                occupancy: Occupancy | None = None, approach_cone_deg: float | None = None,
                asked: np.ndarray | None = None, threads: int | None = None) -> np.ndarray:
        """
        Return :meth:`query`'s ``reachable`` (N, M), without the rest of its answer.

        Where only whether a pair is reached matters (the robust check asks this of every
        perturbed pose), one compiled pass tries each pair's candidates in the map's order
        and stops at the first free one: no ranking by manipulability, no configuration
        kept, no key computed twice. The pairs it leaves undecided (a candidate only
        coal's check against the robot's base decides, or whose skeleton is not cached
        yet) go to :meth:`query`, which caches those skeletons for the next call. The
        arguments are :meth:`query`'s.
        """
        bases, centres, normals, lifts, cone, mounts, asked = self._prepared(
            base_poses, disc_centres, disc_normals, lift_heights_m, approach_cone_deg, asked)
        shape = (len(bases), len(centres))
        asked_pairs = np.ones(shape, dtype=bool) if asked is None else \
            np.ascontiguousarray(asked)
        grid = None if occupancy is None else occupancy.grid(self.chain.segment_radii)
        with self._skeleton_lock:
            # A slot past this table's end is a skeleton cached after it (the kernel leaves
            # it); a table started over comes with a slot array of its own.
            slot, reference = self._skeleton_slot, self._skeletons[:self._skeleton_count]
        base_top = self._base_tops(lifts)
        answer = np.empty(shape, dtype=np.int8)
        store = self.reachability_map
        cos_cone = math.cos(math.radians(cone))

        def reached(low, high):
            reached_pairs(mounts[low:high], centres, normals, asked_pairs[low:high],
                          self._layout, store.row_of_key, store.candidates, self._approach,
                          self._azimuth, self._azimuth_cos_sin, self._first_joint, cos_cone,
                          self._lowest_m, base_top[low:high], grid is not None, slot, reference,
                          *self._joint1_turning, *(_NO_GRID if grid is None else grid),
                          answer[low:high])
        self._split(self._threads if threads is None else threads, len(bases), reached,
                    per_item=len(centres))
        reachable = answer == PAIR_REACHED
        undecided = answer == PAIR_UNDECIDED
        if undecided.any():
            rows = np.flatnonzero(undecided.any(axis=1))
            columns = np.flatnonzero(undecided.any(axis=0))
            # The caller's normals, not the normalised ones: the same bits as a query.
            reachable[np.ix_(rows, columns)] |= self.query(
                bases[rows], centres[columns], np.asarray(disc_normals, dtype=float)[columns],
                lifts[rows], occupancy, cone, undecided[np.ix_(rows, columns)],
                threads).reachable
        return reachable

    def _prepared(self, base_poses, disc_centres, disc_normals, lift_heights_m,
                  approach_cone_deg, asked) -> tuple:
        """
        Check a query's arguments; return them as its loops read them.

        ``(bases, centres, normals, lifts, cone, mounts, asked)``: normals normalised, a
        lift per base pose, the cone [deg] and each base pose's arm mount (N, 3, 4).
        """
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
        mounts = np.ascontiguousarray(
            (world_T_base(bases) @ self.robot.base_T_mount(lifts))[:, :3, :4])
        shape = (len(bases), len(centres))
        if asked is not None:
            asked = np.asarray(asked)
            if asked.shape != shape or asked.dtype != bool:
                raise InputError(f'asked has shape {asked.shape} and dtype {asked.dtype}; '
                                 f'expected bool {shape} (base poses x discs)')
        return bases, centres, normals, lifts, cone, mounts, asked

    def _base_tops(self, lifts: np.ndarray) -> np.ndarray:
        """
        Return the height in the mount frame per base pose below which coal checks the base.

        Only configurations reaching below the robot base's top can touch it. Raising the
        lift lowers the base in the mount frame; lift-carried parts stay put.
        """
        robot = self.robot
        lift_rise = (lifts - robot.lift_limits_m[0]) * \
            float(robot.lift_axis_in_base @ robot.base_T_mount_at_zero_lift[:3, 2])
        stationary, carried = self.reachability_map.base_tops_m
        base_top = np.maximum(-np.inf if stationary is None else stationary - lift_rise,
                              -np.inf if carried is None else carried) + \
            self.reachability_map.collision_margin_m + 0.002
        return np.broadcast_to(base_top, lifts.shape).astype(float)

    def _first_free(self, config: np.ndarray, q1: np.ndarray, turned: np.ndarray,
                    count: np.ndarray, base_of: np.ndarray, mounts: np.ndarray,
                    lifts: np.ndarray, occupancy: Occupancy | None, threads: int) -> np.ndarray:
        """
        Return each pair's first collision-free ranked candidate (P,); -1: none.

        ``turned``: each candidate's joint 1 turn (cosine, sine), which places its skeleton;
        ``q1`` its joint 1 [rad], which the check against the robot's base uses. The
        compiled loop checks the arm against the fixture and stops a pair at a
        candidate that must be checked against the robot's base (coal, here, all such
        pairs at once), then goes on from there.
        """
        robot = self.robot
        base_top = self._base_tops(lifts)
        grid = None if occupancy is None else occupancy.grid(self.chain.segment_radii)
        check_environment = grid is not None
        if not check_environment:
            # Placeholders of the compiled loop's types: it reads none of them.
            reference, inverse = np.zeros((1, self.chain.dof + 1, 3)), np.zeros(
                config.shape, dtype=np.int64)
            turning, grid = (np.zeros(3), np.zeros(3)), _NO_GRID
        else:
            ranked = np.arange(config.shape[1]) < count[:, None]
            inverse = np.zeros(config.shape, dtype=np.int64)
            reference, inverse[ranked], *turning = self._distinct_skeletons(config[ranked])
        accepted = np.full(len(config), -1, dtype=np.int64)
        pending = np.full(len(config), -1, dtype=np.int64)
        start = np.zeros(len(config), dtype=np.int64)
        base_state = np.full(config.shape, BASE_UNCHECKED, dtype=np.int8)
        todo = np.arange(len(config))

        def first_free(low, high):
            first_free_candidates(todo[low:high], start, config, turned, count, base_of,
                                  base_state, base_top, self._lowest_m, check_environment,
                                  reference, inverse, mounts, *turning, *grid, accepted,
                                  pending)
        while True:     # called once at least, even for no pair (see warm_up)
            self._split(threads, len(todo), first_free)
            todo = todo[pending[todo] >= 0]
            if not len(todo):
                return accepted
            rank = pending[todo]
            free = self.collisions.free(
                robot, self.joint_configurations(config[todo, rank], q1[todo, rank]),
                lifts[base_of[todo]])
            base_state[todo, rank] = np.where(free, BASE_FREE, BASE_COLLIDES)
            start[todo] = rank

    @staticmethod
    def _split(threads: int, count: int, run, per_item: int = 1) -> None:
        """
        Call ``run(low, high)`` over [0, ``count``) in slices, on up to ``threads`` at once.

        The calling thread runs the first slice. ``per_item``: pairs per item (a base pose
        is a row of discs). ``run`` must write only its own slice's items (the kernels write
        pair p's outputs alone, and release the interpreter lock).
        """
        slices = int(min(threads, count * per_item // PAIRS_PER_THREAD, count))
        if slices <= 1:
            run(0, count)
            return
        bounds = np.linspace(0, count, slices + 1).astype(int)
        _run_together([functools.partial(run, low, high)
                       for low, high in zip(bounds[:-1], bounds[1:])])

    def warm_up(self) -> None:
        """
        Load the compiled kernels of a plan: query, screening, NSGA-II, tours, IK, timing.

        Compiling them, on a first run, costs 10-25 s of CPU; loading them 0.2-0.3 s. Done
        where a node starts, so that its first request (or a goal's first replanning,
        where a cancel waits) does not pay it. Each call is the smallest that runs its
        kernels with a plan's argument types: a query of one pair beside one voxel of
        fixture runs every kernel a query runs, one IK solve the iteration's, a
        nearest-neighbour path and a 2-opt reversal along a line the tours', a
        three-knot segment the timing's.
        """
        # Imported here: these modules import this one, or are not a query's.
        from bpo_ros.core.inverse_kinematics import DiscIk
        from bpo_ros.core.objectives import evaluate, PlacementProblem
        from bpo_ros.core.optimization_encoding import creator
        from bpo_ros.core.optimization_selection import assign_ranks
        from bpo_ros.core.placements import FloorFootprint, mounts_within_reach
        from bpo_ros.core.tour import distance_matrix, nearest_neighbour, two_opt
        from bpo_ros.core.trajectory_ik import PlacementIk
        from bpo_ros.core.trajectory_timing import toppra_segment
        from bpo_ros.core.trajectory_types import TrajectoryOptions
        FloorFootprint(np.array([[0.0, 0.0, 0.8]]), 0.02, 0.0).footprints_hit(
            np.zeros((1, 2)), np.zeros((1, 3)))
        mounts_within_reach(np.zeros((1, 2)), np.ones((1, 2)), 1.0)
        line = distance_matrix(np.arange(4.0)[:, None])
        two_opt(line, nearest_neighbour(line)[:1] + [2, 1, 3])
        for ask in (self.query, self.reaches):
            ask(np.zeros((1, 3)), np.array([[0.5, 0.0, 0.8]]), np.array([[0.0, 0.0, 1.0]]),
                occupancy=Occupancy(np.array([[0.6, 0.0, 0.8]])),
                asked=np.ones((1, 1), dtype=bool))
        arm = len(self.robot.arm_joints)
        DiscIk(self.robot).solve(np.array([0.5, 0.0, 0.8]), np.array([0.0, 0.0, -1.0]),
                                 np.zeros((1, arm)))
        PlacementIk(self.robot, np.zeros(3), float(self.robot.lift_limits_m[0]),
                    TrajectoryOptions()).nearest_turn(np.zeros(arm), np.zeros(arm))
        toppra_segment(np.array([[0.0], [0.1], [0.3]]), np.arange(3.0),
                       np.array([0.0, 0.05, 0.15]), np.ones(1), np.ones(1), 0.1, 0.5)
        evaluate(PlacementProblem(
            poses=np.zeros((2, 3)), reachable=np.ones((2, 1), dtype=bool),
            manipulability=np.ones((2, 1)), centres=np.array([[0.5, 0.0, 0.8]]),
            areas=np.ones(1), pitch_m=0.01, arm_speed_mps=0.1, base_speed_mps=0.1),
            np.array([[0, 1]]))
        individuals = [creator.BpoIndividual([gene]) for gene in (1, 2)]
        for individual, coverage in zip(individuals, (0.5, 0.6)):
            individual.fitness.values = (coverage, 1.0, 0.1)
        assign_ranks(individuals)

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
        """Return what the compiled placing of skeletons takes, for pairs (P,)."""
        reference, inverse, axis, origin = self._distinct_skeletons(config)
        return (reference, inverse,
                np.asarray(q1, dtype=float) - self.reachability_map.first_joint_held_rad,
                np.asarray(base_index, dtype=np.int64),
                np.ascontiguousarray(world_T_mount[:, :3, :4], dtype=float), axis, origin)

    def _distinct_skeletons(self, config: np.ndarray) -> tuple:
        """
        Return the skeletons of the stored configurations ``config`` (P,), cached.

        ``(reference, inverse, axis, origin)``: skeletons (U, n + 1, 3) in the mount frame
        at joint 1's held value, each pair's among them (P,), and joint 1's unit axis and
        origin in the mount frame (what turns them). Forward kinematics runs once per stored
        configuration while it stays cached (a plan's queries ask the same few thousand
        again and again: 5836 distinct of 76 613 asked on the washbasin); turning joint 1
        about its axis (the map's symmetry) and placing the mount then make one rigid
        motion per pair, exact and far cheaper than a chain per pair.
        """
        config = np.asarray(config, dtype=np.int64)
        with self._skeleton_lock:
            slot = self._skeleton_slot[config]
            missing = slot < 0
            if missing.any():
                new = np.unique(config[missing])
                if self._skeleton_count + len(new) > len(self._skeletons):
                    if self._skeleton_count + len(new) > MAX_CACHED_SKELETONS:
                        # Start over, in new tables: a query running on another thread
                        # still reads the old ones.
                        self._skeleton_slot = np.full_like(self._skeleton_slot, -1)
                        self._skeleton_count = 0
                        new = np.unique(config)
                        grown = np.empty((max(len(new), 1024), self.chain.dof + 1, 3))
                    else:
                        grown = np.empty((min(MAX_CACHED_SKELETONS, max(
                            2 * len(self._skeletons), self._skeleton_count + len(new))),
                            self.chain.dof + 1, 3))
                        grown[:self._skeleton_count] = self._skeletons[:self._skeleton_count]
                    self._skeletons = grown
                held = self.reachability_map.first_joint_held_rad
                start = self._skeleton_count
                self._skeletons[start:start + len(new)] = forward_kinematics(
                    self.chain, self.joint_configurations(new, np.full(len(new), held))).skeleton
                self._skeleton_slot[new] = np.arange(start, start + len(new))
                self._skeleton_count = start + len(new)
                slot = self._skeleton_slot[config]
            reference = self._skeletons[:self._skeleton_count]
        return (reference, slot.astype(np.int64), *self._joint1_turning)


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


_THREAD_POOL: list = []
_THREAD_POOL_LOCK = threading.Lock()


def _forget_thread_pool() -> None:
    """
    Drop the pool a forked child inherits: its threads stayed in the parent.

    The inherited executor counts the parent's idle threads as its own and starts none,
    so the child's first split query waited for ever (multiprocessing's default start on
    Linux forks; so does the mutation tester). The child makes a pool of its own on need.
    """
    global _THREAD_POOL_LOCK
    _THREAD_POOL_LOCK = threading.Lock()    # another thread may have held it at the fork
    _THREAD_POOL.clear()


os.register_at_fork(after_in_child=_forget_thread_pool)


def thread_pool() -> concurrent.futures.ThreadPoolExecutor:
    """Return the threads queries split their loops over (each started on first need)."""
    with _THREAD_POOL_LOCK:
        if not _THREAD_POOL:
            _THREAD_POOL.append(concurrent.futures.ThreadPoolExecutor(
                max_workers=MAX_QUERY_THREADS - 1, thread_name_prefix='map_query'))
        return _THREAD_POOL[0]


def _run_together(tasks) -> None:
    """
    Call each of ``tasks`` (no arguments) at once: the first here, the others on the pool.

    Returns once all have ended; raises what one raised (the others' first, if several).
    """
    others = [thread_pool().submit(task) for task in tasks[1:]]
    try:
        tasks[0]()
    finally:
        for other in others:
            other.result()


def for_each_on_threads(items, function, threads: int) -> None:
    """
    Call ``function(item)`` for each of ``items``, on up to ``threads`` threads at once.

    Each thread takes the next item not yet taken (blocks of unequal work even out). The
    first exception raised stops the others taking more and is raised here, once every
    thread has stopped. ``function`` must write only its own item's outputs.
    """
    items = list(items)
    workers = max(1, min(int(threads), len(items)))
    if workers == 1:
        for item in items:
            function(item)
        return
    taken, lock, failures, done = iter(items), threading.Lock(), [], object()

    def work():
        while True:
            with lock:
                item = next(taken, done) if not failures else done
            if item is done:
                return
            try:
                function(item)
            except BaseException as error:      # re-raised below, in the caller's thread
                with lock:
                    failures.append(error)
                return
    _run_together([work] * workers)
    if failures:
        raise failures[0]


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


__all__ = ['ArmReach', 'for_each_on_threads', 'QueryResult', 'world_T_base']

"""
The whole plan: cloud -> discs -> favoured placements -> NSGA-II -> choice -> fine-tuning.

:func:`plan` runs the paper's steps in order and returns a :class:`Plan`: placements in
visiting order with their lift heights, the discs each one cleans (every covered disc
exactly once) in tour order, the three objectives, the Pareto front, IK verification,
per-stage timings and provenance (seed, map and robot hashes, options).

The objective (``objective``): 'robust' (default) searches and fine-tunes on the discs each
placement reaches from its pose and from poses off it by the placement error
(:func:`~bpo_ros.core.placements.robust_reachable`); 'nominal' on the map's answer at the
pose alone (the paper's). Either way the plan reports both: ``coverage`` (at the exact
poses, what the plan assigns and IK verifies) and ``robust_coverage``.
"""

from dataclasses import asdict, dataclass, field, replace
import math
import time

from bpo_ros.core.coverage_path import cleaning_time_s, plan_coverage_path
from bpo_ros.core.environment import Occupancy
from bpo_ros.core.errors import check_cancelled, InfeasibleRequestError, PlanningCancelled
from bpo_ros.core.objectives import evaluate, PlacementProblem, TourCache
from bpo_ros.core.optimization import nsga2_runs
from bpo_ros.core.placements import FloorFootprint, search_problem, validate_keep_out
# The options were this module's: importers of them from here keep working.
from bpo_ros.core.planner_options import OBJECTIVES, PlannerOptions  # noqa: F401
from bpo_ros.core.planner_options import SELECTION_POLICIES  # noqa: F401
from bpo_ros.core.refinement import refine_chosen
from bpo_ros.core.surface import fit_slds, fixture_points as obstacle_points, SurfaceDiscs
from bpo_ros.core.trajectory import plan_sweep, TrajectoryOptions
from bpo_ros.core.verification import verify_assignment
import numpy as np
import yaml


@dataclass
class PlannedPlacement:
    """One base placement of a plan."""

    #: x [m], y [m], yaw [rad] of base_link in the planning frame.
    pose: np.ndarray
    lift_m: float
    #: Discs cleaned from here, in tour order.
    disc_indices: np.ndarray
    manipulability: float
    tour_length_m: float
    #: In the chosen plan: the coverage path's sweep time (coverage_path.cleaning_time_s);
    #: in front members: the tour over the arm's speed.
    cleaning_time_s: float
    #: (n, 6) arm joints per disc from IK (NaN rows: not verified); None if not verified.
    joint_solutions: np.ndarray | None = None
    #: Contact length of the coverage path over the discs [m]; None in front members.
    path_length_m: float | None = None


@dataclass
class Plan:
    """A set of placements covering a surface, with its objectives."""

    placements: list[PlannedPlacement]
    coverage: float
    #: Share confirmed by IK; None when not verified (front members).
    verified_coverage: float | None
    time_s: float
    driving_time_s: float
    manipulability: float
    uncovered: np.ndarray
    unverified: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    #: Share of the area some placement reaches from its pose and each perturbed pose
    #: (:func:`~bpo_ros.core.placements.robust_reachable`); None when not computed (front
    #: members of the nominal objective).
    robust_coverage: float | None = None


@dataclass
class PlanningResult:
    """The chosen plan, the front it came from, and how it was made."""

    plan: Plan
    front: list[Plan]
    discs: SurfaceDiscs
    favoured_poses: np.ndarray
    timings: dict
    stats: dict
    provenance: dict
    history: dict
    #: The problem NSGA-II searched: favoured poses (at ``stats['search_lift_m']``) x discs,
    #: reachability with every check the plan is judged by, robust with the robust
    #: objective (``--export-problem`` writes it).
    problem: PlacementProblem | None = None

    def summary(self) -> dict:
        """Return a readable summary: what the plan command prints and ~/summary carries."""
        plan = self.plan
        return {
            'coverage': round(plan.coverage, 4),
            'verified_coverage': None if plan.verified_coverage is None
            else round(plan.verified_coverage, 4),
            'robust_coverage': None if plan.robust_coverage is None
            else round(plan.robust_coverage, 4),
            'time_s': round(plan.time_s, 1), 'driving_time_s': round(plan.driving_time_s, 1),
            'manipulability': round(plan.manipulability, 3),
            'discs': len(self.discs), 'uncovered': [int(i) for i in plan.uncovered],
            'unverified': [int(i) for i in plan.unverified],
            'placements': [{
                'x_m': round(float(p.pose[0]), 3), 'y_m': round(float(p.pose[1]), 3),
                'yaw_deg': round(math.degrees(float(p.pose[2])), 1),
                'lift_m': round(p.lift_m, 3), 'discs': int(len(p.disc_indices)),
                'tour_length_m': round(p.tour_length_m, 2),
                'path_length_m': None if p.path_length_m is None else round(p.path_length_m, 2),
                'cleaning_time_s': round(p.cleaning_time_s, 1)} for p in plan.placements],
            'front_size': len(self.front),
            'counts': self.stats,
            'timings_s': {k: round(v, 3) for k, v in self.timings.items()},
            'seed': self.provenance['seed'],
        }


def _non_dominated(values: np.ndarray) -> np.ndarray:
    """Rows of (coverage max, time min, manipulability max) no other row dominates."""
    better_or_equal = (values[None, :, 0] >= values[:, None, 0]) & \
        (values[None, :, 1] <= values[:, None, 1]) & (values[None, :, 2] >= values[:, None, 2])
    strictly = (values[None, :, 0] > values[:, None, 0]) | \
        (values[None, :, 1] < values[:, None, 1]) | (values[None, :, 2] > values[:, None, 2])
    dominated = (better_or_equal & strictly).any(axis=1)
    return ~dominated


def searched_coverage(plan: Plan, objective: str = 'nominal') -> float:
    """Return the coverage the objective maximises: robust or nominal."""
    return plan.robust_coverage if objective == 'robust' else plan.coverage


def select(front: list[Plan], policy: str, target_coverage: float,
           objective: str = 'nominal') -> int:
    """Index of the front member a policy chooses (by the objective's coverage)."""
    coverage = np.array([searched_coverage(p, objective) for p in front])
    time_s = np.array([p.time_s for p in front])
    if policy == 'min_time':
        eligible = np.flatnonzero(coverage >= target_coverage - 1e-9)
        if len(eligible):
            return int(eligible[np.argmin(time_s[eligible])])
        policy = 'max_coverage'
    if policy == 'knee':
        span_c = max(coverage.max() - coverage.min(), 1e-9)
        span_t = max(time_s.max() - time_s.min(), 1e-9)
        distance = np.hypot((coverage.max() - coverage) / span_c, (time_s - time_s.min()) / span_t)
        return int(np.argmin(distance))
    best = coverage.max()
    ties = np.flatnonzero(coverage >= best - 1e-6)
    return int(ties[np.argmin(time_s[ties])])


def _plan_of_set(problem: PlacementProblem, tours: TourCache, genes: np.ndarray,
                 lifts: np.ndarray, nominal: np.ndarray | None = None) -> tuple[Plan, list[int]]:
    """
    Objectives with real tours for one set (genes index ``problem``'s rows).

    :param nominal: with the robust objective, the map's answer at the exact poses
        (``problem.reachable`` is then the robust one): each disc goes to the nearest
        placement that reaches it robustly, a disc none does to the nearest that reaches
        it at its exact pose; ``coverage`` counts both, ``robust_coverage`` the first.
    :returns: the plan, and the problem row of each of its placements (placements that
        clean no disc are left out).
    """
    ordered = evaluate(problem, genes[None]).visiting_order[0]
    evaluation = evaluate(problem, ordered[None])
    owner = evaluation.owner[0]
    if nominal is not None:
        active = ordered >= 0
        reach = nominal[np.where(active, ordered, 0)] & active[:, None]
        nearest = np.argmin(np.where(reach, problem.mount_gaps[np.where(active, ordered, 0)],
                                     np.inf), axis=0)
        owner = np.where((owner < 0) & reach.any(axis=0), nearest, owner)
    placements, rows = [], []
    for placement in tours.placement_tours(ordered, owner):
        if not len(placement.disc_indices):
            continue
        row = placement.favoured_index
        rows.append(row)
        placements.append(PlannedPlacement(
            pose=problem.poses[row].copy(), lift_m=float(lifts[row]),
            disc_indices=placement.disc_indices, manipulability=placement.manipulability,
            tour_length_m=placement.tour_length_m, cleaning_time_s=placement.cleaning_time_s))
    positions = np.array([p.pose[:2] for p in placements])
    driving = float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum()) / \
        problem.base_speed_mps if len(positions) > 1 else 0.0
    cleaning = sum(p.cleaning_time_s for p in placements)
    if nominal is None:
        coverage, robust = float(evaluation.coverage[0]), None
        manipulability = float(evaluation.manipulability[0])
    else:
        coverage = float(problem.areas[owner >= 0].sum() / problem.total_area)
        robust = float(evaluation.coverage[0])
        manipulability = float(sum(p.manipulability for p in placements))
    return Plan(placements=placements, coverage=coverage, verified_coverage=None,
                time_s=cleaning + driving, driving_time_s=driving,
                manipulability=manipulability, uncovered=np.flatnonzero(owner < 0),
                robust_coverage=robust), rows


def _front(problem: PlacementProblem, sets: np.ndarray, lifts: np.ndarray, nominal,
           objective: str) -> list[Plan]:
    """Make the sets' plans with real tours; keep the non-dominated, fastest first."""
    tours = TourCache(problem)
    front = [_plan_of_set(problem, tours, genes, lifts, nominal)[0] for genes in sets]
    values = np.array([[searched_coverage(p, objective), p.time_s, p.manipulability]
                       for p in front])
    front = [p for p, k in zip(front, _non_dominated(values)) if k]
    front.sort(key=lambda p: p.time_s)
    return front


def _final_plan(problem: PlacementProblem, refined, objective: str) -> tuple[Plan, list[int]]:
    """Make the fine-tuned set's plan: partition, polished tours, both coverages."""
    robust = objective == 'robust'
    final_problem = replace(problem, poses=refined.poses,
                            reachable=refined.robust_reachable if robust else refined.reachable,
                            manipulability=refined.manipulability)
    final, rows = _plan_of_set(final_problem, TourCache(final_problem, polish=True),
                               np.arange(len(refined.poses)), refined.lifts_m,
                               refined.reachable if robust else None)
    reached = refined.robust_reachable[rows].any(axis=0)
    final.robust_coverage = float(problem.areas[reached].sum() / problem.total_area)
    return final, rows


def _time_sweeps(final: Plan, rows, refined, arm_reach, discs,
                 options: PlannerOptions, trajectories: bool, cancelled=None) -> None:
    """
    Time each placement by the path the execution will sweep, not the search's tour.

    Raster passes with lifted transfers (the coverage path's model); with
    ``trajectories``, by the IK trajectory of that path (TOPP-RA within joint limits).
    """
    robot = arm_reach.robot
    radius = float(discs.radii.max())
    for placement in final.placements:
        path = plan_coverage_path(discs.centres, discs.normals, radius,
                                  placement.disc_indices, options.coverage_path)
        placement.path_length_m = path.contact_length_m
        placement.cleaning_time_s = cleaning_time_s(path, robot.arm_cartesian_speed_mps,
                                                    options.coverage_path)
    if trajectories:
        trajectory_options = TrajectoryOptions(
            cartesian_speed_mps=robot.arm_cartesian_speed_mps)
        for placement, row in zip(final.placements, rows):
            check_cancelled(cancelled, 'the sweep timing')
            sweep = plan_sweep(arm_reach, discs.centres, discs.normals, radius,
                               refined.poses[row], float(refined.lifts_m[row]),
                               placement.disc_indices, options.coverage_path,
                               trajectory_options)
            if sweep is not None:
                trajectory = sweep.trajectory
                placement.cleaning_time_s = trajectory.cleaning_end_s - \
                    trajectory.cleaning_start_s
    final.time_s = sum(p.cleaning_time_s for p in final.placements) + final.driving_time_s


def _verify(final: Plan, rows, refined, arm_reach, discs) -> None:
    """Confirm each placement's discs with IK: verified coverage, unverified discs."""
    verified, solutions = verify_assignment(
        arm_reach, discs, refined.poses[rows], refined.lifts_m[rows],
        [p.disc_indices for p in final.placements], refined.config_index[rows],
        refined.first_joint_rad[rows], arm_reach.cone_deg)
    for placement, joints in zip(final.placements, solutions):
        placement.joint_solutions = joints
    covered = np.setdiff1d(np.arange(len(discs)), final.uncovered)
    final.verified_coverage = float(discs.areas[verified].sum() / discs.areas.sum())
    final.unverified = covered[~verified[covered]]


class _Stages:
    """Each stage's wall time, the cancel between stages, the progress callback."""

    def __init__(self, progress, cancelled):
        self.timings, self._progress, self._cancelled = {}, progress, cancelled
        self._started = self._since = time.perf_counter()
        self._name = None

    def enter(self, name: str | None) -> None:
        """Close the running stage (its time), honour a cancel, announce the next."""
        now = time.perf_counter()
        if self._name is not None:
            self.timings[self._name] = now - self._since
        if self._cancelled is not None and self._cancelled():
            raise PlanningCancelled(f'cancelled before stage {name or "the end"}')
        self._name, self._since = name, now
        if self._progress and name is not None:
            self._progress(name, {})

    def finish(self) -> dict:
        """Close the last stage; return the timings with the total."""
        self.enter(None)
        self.timings['total'] = time.perf_counter() - self._started
        return self.timings


@dataclass
class _Search:
    """What the favoured-placements stage leaves for the later ones."""

    problem: PlacementProblem
    favoured: object
    #: The map's answer at the favoured poses themselves (the nominal rows).
    answer: object
    fixture: FloorFootprint
    occupancy: Occupancy | None


def _search(arm_reach, discs, fixture_points, options: PlannerOptions, keep_out,
            cancelled) -> _Search:
    """Favoured placements and the matrix the search runs on (the paper's III-C)."""
    fixture = FloorFootprint(fixture_points, options.placements.footprint_resolution_m,
                             options.placements.clearance_m)
    # The search works on the matrix the plan is judged by, so fine-tuning refines rather
    # than repairs and the exported problem's optimum bounds the answer.
    occupancy = Occupancy(fixture_points, options.occupancy_resolution_m) \
        if options.environment_collision else None
    problem, favoured, answer = search_problem(
        arm_reach, discs, fixture_points, options.placements, keep_out,
        options.search_lift_m, occupancy, fixture,
        options.robust if options.objective == 'robust' else None, cancelled,
        tuple(range(options.min_placements, options.max_placements + 1)))
    if options.min_placements > len(favoured):
        raise InfeasibleRequestError(
            f'min_placements = {options.min_placements} but only {len(favoured)} favoured '
            'placements exist')
    return _Search(problem, favoured, answer, fixture, occupancy)


def _optimise(problem: PlacementProblem, favoured: int, options: PlannerOptions, seed: int,
              progress, cancelled) -> tuple[np.ndarray, dict]:
    """
    Run NSGA-II once per placement count m (the paper's III-D); pool the fronts' sets.

    :returns: the distinct sets (rows of problem indices, -1 padded, sorted) and each
        run's per-generation history by m.
    """
    runs = list(range(options.min_placements, min(options.max_placements, favoured) + 1))

    def generation_done(m, statistics):
        if progress:
            progress('optimization', {
                'placements': m, 'generation': statistics.generation,
                'generations': options.optimization.generations,
                'best_coverage': statistics.coverage[2],
                'front_size': statistics.front_size})
    # One run per m (on optimization.workers processes; the same fronts whatever the count).
    results = nsga2_runs(problem, runs, options.optimization, [seed * 1009 + m for m in runs],
                         progress=generation_done, cancelled=cancelled)
    all_sets, history = [], {}
    for m, result in zip(runs, results):
        history[m] = [asdict(h) for h in result.history]
        padded = np.full((len(result.front), options.max_placements), -1, dtype=np.int64)
        padded[:, :m] = result.front
        all_sets.append(padded)
    return np.unique(np.sort(np.vstack(all_sets), axis=1), axis=0), history


def _provenance(seed: int, arm_reach, options: PlannerOptions) -> dict:
    """Return what made the plan: seed, map and robot hashes, the options as YAML."""
    return {
        'seed': int(seed), 'reachability_map_hash': arm_reach.content_hash,
        'robot_hash': arm_reach.robot.description_hash, 'robot': arm_reach.robot.name,
        'options_yaml': yaml.safe_dump(options.to_mapping(), sort_keys=False),
    }


def plan(points: np.ndarray, arm_reach, options: PlannerOptions = PlannerOptions(),
         seed: int = 0, keep_out=(), progress=None, cancelled=None) -> PlanningResult:
    """
    Plan base placements that cover the surface sampled by ``points``.

    :param points: (N, 3) cloud of the fixture in the planning frame [m].
    :param arm_reach: the robot and its reachability map
        (:class:`~bpo_ros.core.arm_reach.ArmReach`).
    :param keep_out: floor polygons (K, 2) [m] the base must stay out of.
    :param progress: ``progress(stage, info)`` as each stage starts and after each NSGA-II
        generation (info: placements, generation, generations, best_coverage, front_size).
    :param cancelled: returns True to stop; the planning then raises PlanningCancelled.
    :raises BpoError: subclasses name what is wrong (cloud, placements, request).
    """
    stages = _Stages(progress, cancelled)
    keep_out = validate_keep_out(keep_out)
    robust = options.objective == 'robust'
    stages.enter('surface_discs')
    discs = fit_slds(points, options.surface, cancelled)
    fixture_points = obstacle_points(points, options.surface, cancelled)
    stats = {'discs': len(discs), 'objective': options.objective}
    stages.enter('favoured_placements')
    search = _search(arm_reach, discs, fixture_points, options, keep_out, cancelled)
    problem, favoured = search.problem, search.favoured
    stats.update(favoured.stats)
    stages.enter('optimization')
    sets, history = _optimise(problem, len(favoured), options, seed, progress, cancelled)
    stages.enter('tours')
    lifts = np.full(len(favoured), favoured.stats['search_lift_m'])
    front = _front(problem, sets, lifts, search.answer.reachable if robust else None,
                   options.objective)
    chosen = front[select(front, options.selection_policy, options.target_coverage,
                          options.objective)]
    stats['front_size'] = len(front)
    stages.enter('fine_tuning' if options.fine_tune else 'final_check')
    refined = refine_chosen(arm_reach, discs, np.array([p.pose for p in chosen.placements]),
                            np.array([p.lift_m for p in chosen.placements]), search.fixture,
                            keep_out, problem, options.refinement, options.robust, robust,
                            occupancy=search.occupancy, fine_tune=options.fine_tune,
                            cancelled=cancelled)
    if refined.environment_lost_coverage is not None:
        stats['environment_collision_lost_coverage'] = refined.environment_lost_coverage
    stats['fine_tuning_moves'] = refined.moves
    final, rows = _final_plan(problem, refined, options.objective)
    if options.time_with_trajectories:
        stages.enter('sweep_timing')
    _time_sweeps(final, rows, refined, arm_reach, discs, options,
                 options.time_with_trajectories, cancelled)
    if options.verify_with_ik:
        stages.enter('ik_verification')
        _verify(final, rows, refined, arm_reach, discs)
    return PlanningResult(plan=final, front=front, discs=discs, favoured_poses=favoured.poses,
                          timings=stages.finish(), stats=stats,
                          provenance=_provenance(seed, arm_reach, options), history=history,
                          problem=problem)

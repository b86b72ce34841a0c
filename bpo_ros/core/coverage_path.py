"""
The coverage path of a placement: raster (boustrophedon) passes over its patch of discs.

The paper cleans each placement's share of the surface with parallel passes (six a side
on its washbasin) and measures execution as path coverage: the contact length swept over
the contact length planned. :func:`plan_coverage_path` makes that path from the discs
alone, as ROS-Industrial noether's plane-slicer raster planner does: a plane fitted to the
patch's disc centres (principal axes), pass lines along its long axis spaced by the tool
width less the overlap, each line cut to where it runs over the patch, passes in snake
order, and every waypoint put back on the surface along its disc's normal.

The same path gives the planner its cleaning time (:func:`cleaning_time_s`) and the
execution its tool waypoints (:mod:`~bpo_ros.core.trajectory`), so the plan's time and
the executed time come from one model. The path's types live in
:mod:`~bpo_ros.core.coverage_path_types` and the time model in
:mod:`~bpo_ros.core.cleaning_time`; their names are importable from here as well.
"""

import math

from bpo_ros.core.cleaning_time import cleaning_time_s, motion_time_s
from bpo_ros.core.coverage_path_types import CoveragePath, CoveragePathOptions, MAX_WAYPOINTS
from bpo_ros.core.errors import InputError
from bpo_ros.core.tour import distances
import numpy as np

__all__ = ['cleaning_time_s', 'CoveragePath', 'CoveragePathOptions', 'MAX_WAYPOINTS',
           'motion_time_s', 'plan_coverage_path']


def _finite(name: str, value, columns: int) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f'{name}: expected an (N, {columns}) array of numbers') from None
    if array.ndim != 2 or array.shape[1] != columns:
        raise InputError(f'{name} has shape {array.shape}; expected (N, {columns})')
    bad = ~np.isfinite(array).all(axis=1)
    if bad.any():
        raise InputError(f'{name} row {int(np.argmax(bad))} is not finite: '
                         f'{array[np.argmax(bad)].tolist()}')
    return array


def plan_coverage_path(centres, normals, radius_m: float, disc_indices,
                       options: CoveragePathOptions = CoveragePathOptions()) -> CoveragePath:
    """
    Raster passes over the patch formed by discs ``disc_indices``.

    Pass lines are parallel, ``options.pass_spacing_m`` apart, in the plane fitted to the
    patch's disc centres, placed so that every disc centre of the patch is within half a
    spacing of one. Each line is kept where it is within ``max(radius_m,
    pass_spacing_m / 2)`` of a patch disc centre, so it crosses the disc of every centre
    near it; each such run is a strip, sampled at most ``waypoint_spacing_m`` apart with
    its ends exact. Passes alternate in direction (snake order), the strips of a pass
    follow its direction, and each waypoint is put on the surface with a normal blended
    from the discs around it.

    The passes run along the patch's long axis (principal axes, as noether's plane slicer
    does) or, where that sweeps the patch faster by the time model, along another
    direction of a fan or along the rows of the disc grid: lines at a slant to the rows
    zigzag in and out of the patch's edge and cut it into short strips.

    :param centres: (M, 3) disc centres of the whole surface, planning frame [m].
    :param normals: (M, 3) their normals (out of the surface).
    :param radius_m: disc radius [m].
    :param disc_indices: the patch: indices into ``centres``; empty gives an empty path.
    :raises InputError: non-finite input, a radius <= 0, indices out of range, or a patch
        whose path could exceed :data:`MAX_WAYPOINTS` waypoints (named with its size).
    """
    centres, normals, indices = _checked_inputs(centres, normals, radius_m, disc_indices)
    if not len(indices):
        return CoveragePath.empty(options)
    patch_normals = normals[indices]
    length = np.linalg.norm(patch_normals, axis=1)
    if np.any(length < 1e-9):
        raise InputError(f'normal of disc {int(indices[np.argmax(length < 1e-9)])} has '
                         'zero length')
    patch_normals = patch_normals / length[:, None]
    patch = centres[indices]
    reach = max(float(radius_m), 0.5 * options.pass_spacing_m)

    origin, u, v, w = _patch_frame(patch, patch_normals)
    plane = np.column_stack([(patch - origin) @ u, (patch - origin) @ v])
    _check_size(plane, reach, options)
    runs, along = _fastest_runs(plane, reach, options)
    u, v = along[0] * u + along[1] * v, -along[1] * u + along[0] * v
    positions, sample_normals, sample_discs = _onto_surface(runs, origin, u, v, w, patch,
                                                            patch_normals)
    sample_discs = _claim(runs, sample_discs)
    return CoveragePath(positions, sample_normals, runs.sample_strip(), indices[sample_discs],
                        options)


def _checked_inputs(centres, normals, radius_m, disc_indices):
    """Return centres and normals as arrays and the patch's sorted distinct indices."""
    centres = _finite('centres', centres, 3)
    normals = _finite('normals', normals, 3)
    if len(normals) != len(centres):
        raise InputError(f'{len(normals)} normals for {len(centres)} centres')
    if isinstance(radius_m, bool) or not isinstance(radius_m, (int, float, np.floating)) or \
            not math.isfinite(radius_m) or radius_m <= 0:
        raise InputError(f'radius_m = {radius_m!r}; expected a finite number > 0')
    indices = np.asarray(disc_indices).reshape(-1)
    if len(indices) and not np.issubdtype(indices.dtype, np.integer):
        raise InputError(f'disc_indices has dtype {indices.dtype}; expected whole numbers')
    indices = np.unique(indices.astype(np.int64))
    if len(indices) and (indices[0] < 0 or indices[-1] >= len(centres)):
        raise InputError(f'disc_indices span [{indices[0]}, {indices[-1]}]; expected '
                         f'indices into {len(centres)} discs')
    return centres, normals, indices


def _fastest_runs(plane: np.ndarray, reach: float, options: CoveragePathOptions):
    """Return the runs of the raster direction the time model sweeps fastest, and it."""
    best, best_time = None, math.inf
    for angle in _directions(plane):
        along = np.array([math.cos(angle), math.sin(angle)])
        runs = _Runs(plane @ along, plane @ [-along[1], along[0]], reach, options)
        time_s = runs.time_s(options)
        # Ties (symmetric patches) go to the earlier candidate: the long axis first.
        if time_s < best_time - 1e-9:
            best, best_time = (runs, along), time_s
    return best


def _claim(runs: '_Runs', nearest: np.ndarray) -> np.ndarray:
    """
    Attribute waypoints to discs so that every disc has one: the one nearest its centre.

    A waypoint belongs to the disc nearest to it; but a disc between two passes may be
    nobody's nearest, and the execution counts a disc clean once the sweep has passed its
    waypoints. So each disc, closest to its line first, claims the free waypoint nearest
    its centre on its nearest line (within half a spacing across, on its own interval);
    the other waypoints keep their nearest disc.
    """
    sample_s, _, sample_line = runs.samples()
    owner = nearest.copy()
    taken = np.zeros(len(owner), dtype=bool)
    line = np.clip(np.round((runs.t - runs.first_t) / runs.spacing), 0,
                   runs.line_count - 1).astype(np.int64)
    across = np.abs(runs.t - runs.line_t(line))
    bounds = np.searchsorted(sample_line, np.arange(runs.line_count + 1))
    for disc in np.argsort(across, kind='stable'):
        rows = np.arange(bounds[line[disc]], bounds[line[disc] + 1])
        free = rows[~taken[rows]]
        if not len(free):
            continue
        gap = np.abs(sample_s[free] - runs.s[disc])
        best = free[np.argmin(gap)]
        owner[best], taken[best] = disc, True
    return owner


#: Tool speed at which candidate raster directions are compared [m/s] (the paper's arm
#: speed). Fixed, so that the planner and the execution pick the same direction for a
#: patch whatever the robot's own speed.
_DIRECTION_SPEED_MPS = 0.1
#: Candidate raster directions: a fan this many degrees apart, from the long axis.
_DIRECTION_STEP_DEG = 5.0


def _check_size(plane: np.ndarray, reach: float, options: CoveragePathOptions):
    """Refuse a patch whose path could exceed :data:`MAX_WAYPOINTS` in some direction."""
    # The patch's diameter bounds its extent along and across every direction.
    size = float(np.linalg.norm(plane.max(axis=0) - plane.min(axis=0)))
    spacing, step = options.pass_spacing_m, options.waypoint_spacing_m
    bound = (math.floor(size / spacing) + 1.0) * (math.floor((size + 2.0 * reach) / step) + 2.0)
    if bound > MAX_WAYPOINTS:
        raise InputError(
            f'patch of {len(plane)} discs spans {size:.3f} m: passes {spacing:.4f} m apart '
            f'with waypoints every {step} m could give {bound:.0f} waypoints; at most '
            f'{MAX_WAYPOINTS} (split the patch or space the waypoints further)')


def _patch_frame(centres: np.ndarray, normals: np.ndarray):
    """
    Origin and axes (u: passes, v: across, w: out of the surface) of the patch's plane.

    The plane comes from the centres' principal axes; where they do not fix it (one disc,
    one row of discs, or a fit across the mean normal) the mean normal does.
    """
    origin = centres.mean(axis=0)
    mean_normal = normals.sum(axis=0)
    if np.linalg.norm(mean_normal) < 1e-9:
        mean_normal = normals[0]
    mean_normal = mean_normal / np.linalg.norm(mean_normal)
    _, spread, axes = np.linalg.svd(centres - origin, full_matrices=True)
    spread = np.concatenate([spread, np.zeros(3 - len(spread))])
    w = mean_normal
    if len(centres) >= 3 and spread[1] > 1e-6 and abs(axes[2] @ mean_normal) >= 0.5:
        w = axes[2] * np.sign(axes[2] @ mean_normal)
    u = axes[0] - (axes[0] @ w) * w
    if spread[0] < 1e-9 or np.linalg.norm(u) < 1e-6:
        # One disc: any direction in the plane will do; take the one closest to x.
        u = np.eye(3)[int(np.argmin(np.abs(w)))]
        u = u - (u @ w) * w
    u = u / np.linalg.norm(u)
    # A deterministic sign, so that equal patches give equal paths.
    if u[int(np.argmax(np.abs(u)))] < 0:
        u = -u
    return origin, u, np.cross(w, u), w


def _directions(plane: np.ndarray) -> list[float]:
    """
    Candidate pass directions [rad from the long axis, in the patch plane].

    A fan over half a turn, and the rows of the disc grid: the median direction of the
    vectors to each centre's nearest neighbour, folded to a quarter turn (a grid has two
    row directions at right angles; its centres, voxel centroids, are jittered).
    """
    candidates = list(np.radians(np.arange(0.0, 180.0, _DIRECTION_STEP_DEG)))
    if len(plane) >= 3:
        # The nearest neighbours of a few hundred centres suffice for a direction.
        probes = plane[::max(1, len(plane) // 500)]
        gaps = distances(probes, plane)
        gaps[gaps < 1e-12] = np.inf
        nearest = plane[np.argmin(gaps, axis=1)] - probes
        folded = np.mod(np.arctan2(nearest[:, 1], nearest[:, 0]) + 0.25 * math.pi,
                        0.5 * math.pi) - 0.25 * math.pi
        row = float(np.median(folded))
        candidates += [row % math.pi, (row + 0.5 * math.pi) % math.pi]
    return candidates


class _Runs:
    """
    Where the pass lines of one raster direction run over the patch (plane coordinates).

    ``s``, ``t``: the patch's disc centres along and across the passes [m]. Each disc near
    a line covers an interval of it; their union on each line is the line's part over the
    patch: one strip per connected run. Gaps shorter than the waypoint spacing (where a
    line grazes the scalloped edge of the discs' union) are bridged: below the path's
    resolution, they would only cost a lift each.
    """

    def __init__(self, s: np.ndarray, t: np.ndarray, reach: float,
                 options: CoveragePathOptions):
        self.s, self.t, self.reach = s, t, reach
        self.spacing, self.step = options.pass_spacing_m, options.waypoint_spacing_m
        t_low, t_high = float(t.min()), float(t.max())
        self.line_count = max(1, math.ceil((t_high - t_low) / self.spacing - 1e-9))
        self.first_t = 0.5 * (t_low + t_high) - 0.5 * (self.line_count - 1) * self.spacing
        line, disc = self.lines_near(reach)
        half = np.sqrt(np.maximum(reach ** 2 - (t[disc] - self.line_t(line)) ** 2, 0.0))
        low, high = s[disc] - half, s[disc] + half
        # Shift each line's intervals past the previous line's, so that one sort and one
        # running maximum merge the intervals of all lines at once.
        shift = line * (float(s.max() - s.min()) + 2.0 * reach + 1.0)
        order = np.argsort(low + shift, kind='stable')
        reach_so_far = np.maximum.accumulate((high + shift)[order])
        opens = np.ones(len(order), dtype=bool)
        opens[1:] = (low + shift)[order][1:] > reach_so_far[:-1] + self.step
        run_line = line[order][opens]
        run_low = low[order][opens]
        run_high = np.maximum.reduceat(high[order], np.flatnonzero(opens))
        # Snake order: passes alternate direction; the strips of a pass follow it.
        self.forward = np.zeros(self.line_count, dtype=bool)
        self.forward[np.unique(run_line)[::2]] = True
        order = np.lexsort((np.where(self.forward[run_line], run_low, -run_high), run_line))
        self.run_line, self.run_low, self.run_high = \
            run_line[order], run_low[order], run_high[order]

    def line_t(self, line: np.ndarray) -> np.ndarray:
        return self.first_t + line * self.spacing

    def lines_near(self, reach: float):
        """(line, disc) pairs, the disc centre within ``reach`` of the line, by line."""
        t, count = self.t, self.line_count
        low = np.clip(np.ceil((t - reach - self.first_t) / self.spacing - 1e-9), 0, count)
        high = np.clip(np.floor((t + reach - self.first_t) / self.spacing + 1e-9),
                       -1, count - 1)
        per_disc = np.maximum(high - low + 1, 0).astype(np.int64)
        disc = np.repeat(np.arange(len(t)), per_disc)
        offsets = np.arange(len(disc)) - np.repeat(np.cumsum(per_disc) - per_disc, per_disc)
        line = np.repeat(low.astype(np.int64), per_disc) + offsets
        order = np.argsort(line, kind='stable')
        return line[order], disc[order]

    def time_s(self, options: CoveragePathOptions) -> float:
        """:func:`cleaning_time_s` of these runs as if flat (to compare directions)."""
        speed, acceleration = _DIRECTION_SPEED_MPS, options.acceleration_mps2
        forward = self.forward[self.run_line]
        t = self.line_t(self.run_line)
        start = np.column_stack([np.where(forward, self.run_low, self.run_high), t])
        end = np.column_stack([np.where(forward, self.run_high, self.run_low), t])
        moves = np.linalg.norm(start[1:] - end[:-1], axis=1)
        return float(motion_time_s(self.run_high - self.run_low, speed, acceleration).sum() +
                     motion_time_s(moves, speed, acceleration).sum() + 2.0 * len(moves) *
                     motion_time_s(options.transfer_clearance_m, speed, acceleration))

    def _pieces(self) -> np.ndarray:
        length = self.run_high - self.run_low
        return np.where(length > 1e-9, np.ceil(length / self.step - 1e-9), 0).astype(np.int64)

    def sample_strip(self) -> np.ndarray:
        """(W,) run (strip) of each waypoint."""
        return np.repeat(np.arange(len(self.run_line)), self._pieces() + 1)

    def samples(self):
        """Waypoints in travel order: (W,) s, t [m] and line; ends exact, spacing <= step."""
        pieces = self._pieces()
        counts = pieces + 1
        strip = self.sample_strip()
        index = np.arange(len(strip)) - np.repeat(np.cumsum(counts) - counts, counts)
        fraction = index / np.maximum(pieces[strip], 1)
        fraction = np.where(self.forward[self.run_line[strip]], fraction, 1.0 - fraction)
        length = self.run_high - self.run_low
        line = self.run_line[strip]
        return self.run_low[strip] + fraction * length[strip], self.line_t(line), line


def _onto_surface(runs: _Runs, origin, u, v, w, patch, patch_normals):
    """
    Put the runs' samples on the surface: heights and normals blended from nearby discs.

    Weights fall from 1 at a disc centre to 0 at twice the reach, so a waypoint on a disc
    centre gets (nearly) that disc's plane and normal, and neither jumps between discs.

    :returns: (W, 3) positions, (W, 3) unit normals, (W,) nearest disc (patch index).
    """
    sample_s, sample_t, sample_line = runs.samples()
    s, t, reach = runs.s, runs.t, runs.reach
    count = len(sample_s)
    heights = np.zeros(count)
    normals = np.zeros((count, 3))
    nearest = np.zeros(count, dtype=np.int64)
    line, disc = runs.lines_near(2.0 * reach)
    bounds = np.searchsorted(line, np.arange(runs.line_count + 1))
    sample_bounds = np.searchsorted(sample_line, np.arange(runs.line_count + 1))
    flat = np.abs(patch_normals @ w) >= 0.3
    for k in np.unique(sample_line):
        rows = slice(sample_bounds[k], sample_bounds[k + 1])
        near = disc[bounds[k]:bounds[k + 1]]
        gap = np.hypot(sample_s[rows, None] - s[near][None, :],
                       sample_t[rows, None] - t[near][None, :])
        closest = np.argmin(gap, axis=1)
        nearest[rows] = near[closest]
        weight = np.clip(1.0 - gap / (2.0 * reach), 0.0, None) ** 2
        weight[np.arange(len(closest)), closest] += 1e-12
        points = origin + sample_s[rows, None] * u + sample_t[rows, None] * v
        offset = patch[near][None, :, :] - points[:, None, :]
        # Height along w up to each disc's plane (steep discs: up to its centre).
        height = np.where(flat[near][None, :],
                          np.einsum('wdk,dk->wd', offset, patch_normals[near]) /
                          np.where(flat[near], patch_normals[near] @ w, 1.0)[None, :],
                          offset @ w)
        heights[rows] = (weight * height).sum(axis=1) / weight.sum(axis=1)
        normals[rows] = weight @ patch_normals[near]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    positions = origin + sample_s[:, None] * u + sample_t[:, None] * v + heights[:, None] * w
    return positions, normals, nearest

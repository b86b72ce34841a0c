"""
Synthetic fixtures for the bundled example, tests and benchmarks: scan-like point clouds.

Each scene is a cloud of a fixture's surfaces with about 1 cm point spacing and a few
millimetres of noise, plus what the planner needs to know about it (which parts to leave
out, where the robot may stand). World frame: z up, the floor at z = 0.
"""

from dataclasses import dataclass

from bpo_ros.core.config import load_parameter_file, planner_options
from bpo_ros.core.parameters import shipped_config_file
from bpo_ros.core.placements import PlacementOptions
from bpo_ros.core.planner_options import PlannerOptions
from bpo_ros.core.surface import SurfaceOptions
import numpy as np


@dataclass(frozen=True)
class Scene:
    """A fixture cloud with its planning hints."""

    name: str
    #: (N, 3) float32 cloud [m].
    points: np.ndarray
    #: Boxes [[xmin, ymin, zmin], [xmax, ymax, zmax]] to leave out of the surface [m].
    exclusion_boxes: tuple
    #: Floor rectangle [[xmin, ymin], [xmax, ymax]] the candidate placements come from [m].
    placement_region: tuple
    description: str


def scene_options(scene: Scene, **changes) -> PlannerOptions:
    """
    Return the shipped planner defaults with the scene's surface and placement region.

    The defaults are ``config/planner.yaml``'s (the table's own where it is not shipped);
    ``changes`` replace other options.
    """
    shipped = shipped_config_file('planner.yaml')
    base = planner_options(load_parameter_file(shipped) if shipped is not None else {})
    return PlannerOptions(**{**base.__dict__, **changes,
                             'surface': SurfaceOptions(exclusion_boxes=scene.exclusion_boxes),
                             'placements': PlacementOptions(region=scene.placement_region)})


def _jitter(points: np.ndarray, rng: np.random.Generator, spacing: float,
            noise_m: float) -> np.ndarray:
    """Scan-like: points shaken within their grid cell, plus Gaussian range noise."""
    points = points + rng.uniform(-0.3 * spacing, 0.3 * spacing, points.shape) * [1, 1, 0]
    points[:, 2] += rng.normal(0.0, noise_m, len(points))
    return points


def _grid(x_range, y_range, spacing):
    xs = np.arange(x_range[0], x_range[1] + 1e-9, spacing)
    ys = np.arange(y_range[0], y_range[1] + 1e-9, spacing)
    x, y = np.meshgrid(xs, ys, indexing='ij')
    return np.stack([x.ravel(), y.ravel()], axis=1)


def washbasin(seed: int = 0, spacing: float = 0.01, noise_m: float = 0.003) -> Scene:
    """
    Make the paper's washbasin: a 1.8 m x 0.42 m counter, top at 0.85 m, with three basins.

    The counter spans x in [-0.9, 0.9], y in [-0.21, 0.21] (a wall behind it at y = 0.21,
    the robot's side is y < -0.21). Three elliptic basins, 0.40 m x 0.28 m, centred at
    x = -0.6, 0, 0.6 and y = 0.01, are bowls 0.12 m deep: their insides are scanned too
    and left out of the surface by an exclusion box each (the paper does not clean them).
    Candidate placements: a 3.3 m x 1.5 m rectangle in front of the counter, as in the paper.
    """
    rng = np.random.default_rng(seed)
    top = 0.85
    basins = [(-0.6, 0.01), (0.0, 0.01), (0.6, 0.01)]
    half_a, half_b, depth = 0.20, 0.14, 0.12
    front, back, half_width = -0.21, 0.21, 0.9
    xy = _grid((-half_width, half_width), (front, back), spacing)
    inside = np.zeros(len(xy), dtype=bool)
    bowl_z = np.full(len(xy), top)
    for cx, cy in basins:
        u = ((xy[:, 0] - cx) / half_a) ** 2 + ((xy[:, 1] - cy) / half_b) ** 2
        hole = u < 1.0
        inside |= hole
        bowl_z[hole] = top - depth * (1.0 - u[hole])      # a paraboloid bowl
    counter = np.column_stack([xy[~inside], np.full((~inside).sum(), top)])
    bowls = np.column_stack([xy[inside], bowl_z[inside]])
    # The counter's front edge (a 3 cm apron), as a scanner sees it from the robot's side.
    edge_x = np.arange(-half_width, half_width + 1e-9, spacing)
    edge_z = np.arange(top - 0.03, top, spacing)
    ex, ez = np.meshgrid(edge_x, edge_z, indexing='ij')
    apron = np.column_stack([ex.ravel(), np.full(ex.size, front), ez.ravel()])
    points = np.vstack([_jitter(counter, rng, spacing, noise_m),
                        _jitter(bowls, rng, spacing, noise_m), apron])
    exclusion = tuple(((cx - half_a - 0.01, cy - half_b - 0.01, top - depth - 0.05),
                       (cx + half_a + 0.01, cy + half_b + 0.01, top - 0.015))
                      for cx, cy in basins)
    # The apron is vertical and below the rim: keep only the counter's top.
    exclusion += (((-half_width - 0.1, front - 0.05, 0.0), (half_width + 0.1, back + 0.05,
                                                            top - 0.015)),)
    return Scene(name='washbasin', points=points.astype(np.float32), exclusion_boxes=exclusion,
                 placement_region=((-1.65, front - 1.5), (1.65, front)),
                 description=washbasin.__doc__.strip().splitlines()[0])


def table(seed: int = 0, spacing: float = 0.01, noise_m: float = 0.003) -> Scene:
    """Make a 1.2 m x 0.8 m table top at 0.75 m, free on all four sides."""
    rng = np.random.default_rng(seed)
    xy = _grid((-0.6, 0.6), (-0.4, 0.4), spacing)
    points = _jitter(np.column_stack([xy, np.full(len(xy), 0.75)]), rng, spacing, noise_m)
    return Scene(name='table', points=points.astype(np.float32), exclusion_boxes=(),
                 placement_region=((-1.7, -1.5), (1.7, 1.5)),
                 description=table.__doc__.strip())


def l_counter(seed: int = 0, spacing: float = 0.01, noise_m: float = 0.003) -> Scene:
    """Make an L-shaped kitchen counter in a corner: 1.8 m and 1.4 m legs, 0.6 m deep, 0.9 m up."""
    rng = np.random.default_rng(seed)
    leg_a = _grid((0.0, 1.8), (0.0, 0.6), spacing)
    leg_b = _grid((0.0, 0.6), (0.6, 2.0), spacing)
    xy = np.vstack([leg_a, leg_b])
    points = _jitter(np.column_stack([xy, np.full(len(xy), 0.9)]), rng, spacing, noise_m)
    return Scene(name='l_counter', points=points.astype(np.float32), exclusion_boxes=(),
                 placement_region=((0.4, 0.4), (2.6, 2.8)),
                 description=l_counter.__doc__.strip())


SCENES = {'washbasin': washbasin, 'table': table, 'l_counter': l_counter}

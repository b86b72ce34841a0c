"""
The planner's settings: one :class:`PlannerOptions` of every stage's options.

Their defaults and ranges are those of the parameter table (:mod:`bpo_ros.core.config`,
config/planner.yaml); :func:`~bpo_ros.core.pipeline.plan` takes one.
"""

from dataclasses import asdict, dataclass

from bpo_ros.core.coverage_path import CoveragePathOptions
from bpo_ros.core.errors import ConfigurationError
from bpo_ros.core.optimization import NsgaOptions
from bpo_ros.core.placements import PlacementOptions, RobustOptions
from bpo_ros.core.refinement import RefinementOptions
from bpo_ros.core.surface import SurfaceOptions
import numpy as np

SELECTION_POLICIES = ('max_coverage', 'min_time', 'knee')
OBJECTIVES = ('robust', 'nominal')


@dataclass(frozen=True)
class PlannerOptions:
    """Every setting of the planner; see config/planner.yaml for units and defaults."""

    surface: SurfaceOptions = SurfaceOptions()
    placements: PlacementOptions = PlacementOptions()
    optimization: NsgaOptions = NsgaOptions()
    refinement: RefinementOptions = RefinementOptions()
    #: Raster passes over each placement's discs: the chosen plan's cleaning time, and
    #: the path the execution sweeps.
    coverage_path: CoveragePathOptions = CoveragePathOptions()
    #: NSGA-II runs with m genes for m in [min_placements, max_placements].
    min_placements: int = 2
    max_placements: int = 4
    #: Which front member to take: 'max_coverage' (the paper's; ties -> lower time),
    #: 'min_time' (fastest with coverage >= target_coverage), or 'knee'.
    selection_policy: str = 'max_coverage'
    target_coverage: float = 0.95
    fine_tune: bool = True
    #: Confirm the chosen plan's discs with inverse kinematics.
    verify_with_ik: bool = True
    #: Time each chosen placement's sweep by its IK trajectory (TOPP-RA within the joint
    #: limits, what the execution sends), not by the coverage path's Cartesian model alone:
    #: near a singularity the joints' speed limits slow the tool (on the L-shaped counter
    #: one sweep took 542 s where the model said 299 s).
    time_with_trajectories: bool = True
    #: Keep the arm out of the fixture's own voxels: in the matrix the candidates are
    #: screened and searched on, in fine-tuning and in the final answer.
    environment_collision: bool = True
    occupancy_resolution_m: float = 0.02
    #: Lift height during the search [m]; None = the level reaching most (candidate,
    #: disc) pairs. Fine-tuning then sets each placement's own lift.
    search_lift_m: float | None = None
    #: What the search maximises: 'robust' coverage (reached under the placement error of
    #: ``robust``) or 'nominal' coverage (at the exact pose).
    objective: str = 'robust'
    robust: RobustOptions = RobustOptions()

    def __post_init__(self):
        if not isinstance(self.min_placements, int) or not isinstance(self.max_placements, int) \
                or self.min_placements < 1 or self.max_placements > 6:
            raise ConfigurationError(
                f'min_placements = {self.min_placements!r}, max_placements = '
                f'{self.max_placements!r}; expected whole numbers in [1, 6]')
        if self.min_placements > self.max_placements:
            raise ConfigurationError(
                f'min_placements = {self.min_placements} > max_placements = '
                f'{self.max_placements}')
        if self.objective not in OBJECTIVES:
            raise ConfigurationError(f'objective = {self.objective!r}; expected one of '
                                     f'{", ".join(OBJECTIVES)}')
        if self.selection_policy not in SELECTION_POLICIES:
            raise ConfigurationError(
                f'selection_policy = {self.selection_policy!r}; expected one of '
                f'{", ".join(SELECTION_POLICIES)}')
        if not (isinstance(self.target_coverage, (int, float)) and
                0.0 < self.target_coverage <= 1.0):
            raise ConfigurationError(
                f'target_coverage = {self.target_coverage!r}; expected a number in (0, 1]')
        if not (self.occupancy_resolution_m > 0):
            raise ConfigurationError(
                f'occupancy_resolution_m = {self.occupancy_resolution_m!r}; expected > 0')

    def to_mapping(self) -> dict:
        """Plain nested mapping (for YAML provenance)."""
        return _plain(asdict(self))


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value

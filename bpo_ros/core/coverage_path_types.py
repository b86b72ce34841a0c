"""
The coverage path's data: how a patch is swept (options), and its waypoints in strips.

A :class:`CoveragePath` is what :func:`~bpo_ros.core.coverage_path.plan_coverage_path`
makes for a placement's discs: tool contact points on the surface in execution order,
grouped into strips swept without lifting the tool, each waypoint on a disc. The
execution follows it (path coverage: the contact length swept over the contact length
planned), and its time is :func:`~bpo_ros.core.cleaning_time.cleaning_time_s`.
"""

from dataclasses import dataclass, field

from bpo_ros.core.errors import check_number, InputError
import numpy as np

#: Most waypoints a path may have (about 4 km of contact at 2 cm): bounds memory and the
#: IK work of a path, whatever the input.
MAX_WAYPOINTS = 200_000


@dataclass(frozen=True)
class CoveragePathOptions:
    """How a patch of discs is swept, and the tool motion of the time model."""

    #: Width one pass cleans [m].
    tool_width_m: float = 0.08
    #: Share of the tool width neighbouring passes overlap [-].
    pass_overlap: float = 0.1
    #: Spacing of waypoints along a pass [m].
    waypoint_spacing_m: float = 0.02
    #: Tool lifted off along the surface normal between strips [m].
    transfer_clearance_m: float = 0.05
    #: Tool acceleration of the time model (and of the trajectories' tool path) [m/s^2].
    acceleration_mps2: float = 0.5

    def __post_init__(self):
        check_number('tool_width_m', self.tool_width_m, 0.005, 1.0)
        check_number('pass_overlap', self.pass_overlap, 0.0, 0.9)
        check_number('waypoint_spacing_m', self.waypoint_spacing_m, 0.001, 0.5)
        check_number('transfer_clearance_m', self.transfer_clearance_m, 0.0, 0.5)
        check_number('acceleration_mps2', self.acceleration_mps2, 0.01, 10.0)

    @property
    def pass_spacing_m(self) -> float:
        """Distance between neighbouring pass lines [m]."""
        return self.tool_width_m * (1.0 - self.pass_overlap)


@dataclass(frozen=True)
class CoveragePath:
    """
    Tool waypoints on the surface, in execution order, grouped into strips.

    A strip is a run of waypoints swept in contact without lifting the tool; between two
    strips the tool is lifted, moved and put down again.
    """

    #: (W, 3) tool contact points on the surface, planning frame [m].
    positions: np.ndarray
    #: (W, 3) unit surface normals; the tool approaches along -normal.
    normals: np.ndarray
    #: (W,) strip id 0..S-1 of each waypoint; a strip's waypoints are consecutive.
    strips: np.ndarray
    #: (W,) the disc (index into the centres the path was made from) each waypoint is on.
    discs: np.ndarray
    #: The options the path was made with (the trajectory's clearance and tool acceleration).
    options: CoveragePathOptions = field(default_factory=CoveragePathOptions)

    def __len__(self) -> int:
        return len(self.positions)

    @property
    def strip_count(self) -> int:
        """Return the number of strips S."""
        return int(self.strips[-1]) + 1 if len(self.strips) else 0

    def strip_slices(self) -> list[slice]:
        """Return the waypoint slice of each strip, in execution order."""
        starts = np.flatnonzero(self.strip_starts)
        ends = np.append(starts[1:], len(self.strips))
        return [slice(int(a), int(b)) for a, b in zip(starts, ends)]

    @property
    def strip_starts(self) -> np.ndarray:
        """(W,) bool: the waypoint begins a strip."""
        starts = np.ones(len(self.strips), dtype=bool)
        starts[1:] = self.strips[1:] != self.strips[:-1]
        return starts

    @property
    def segment_lengths(self) -> np.ndarray:
        """(W,) contact length from the previous waypoint to this one [m]; 0 at strip starts."""
        lengths = np.zeros(len(self.positions))
        if len(self.positions) > 1:
            lengths[1:] = np.linalg.norm(np.diff(self.positions, axis=0), axis=1)
        lengths[self.strip_starts] = 0.0
        return lengths

    @property
    def strip_lengths_m(self) -> np.ndarray:
        """(S,) contact length of each strip [m]."""
        return np.bincount(self.strips, weights=self.segment_lengths,
                           minlength=self.strip_count)

    @property
    def contact_length_m(self) -> float:
        """Length swept in contact: the sum of the strips' polyline lengths [m]."""
        return float(self.segment_lengths.sum())

    def contact_length_per_disc(self, disc_ids) -> np.ndarray:
        """
        Contact length attributed to each of ``disc_ids`` [m].

        The segment from waypoint i-1 to waypoint i counts for waypoint i's disc, so the
        lengths of all discs add up to :attr:`contact_length_m`.

        :param disc_ids: (D,) disc indices (as in :attr:`discs`), distinct.
        :returns: (D,) lengths; 0 for discs the path does not touch.
        """
        ids = np.asarray(disc_ids, dtype=np.int64).reshape(-1)
        order = np.argsort(ids, kind='stable')
        ordered = ids[order]
        where = np.searchsorted(ordered, self.discs)
        hit = where < len(ordered)
        hit[hit] = ordered[where[hit]] == self.discs[hit]
        lengths = np.zeros(len(ids))
        lengths[order] = np.bincount(where[hit], weights=self.segment_lengths[hit],
                                     minlength=len(ids))
        return lengths

    def subset(self, mask) -> 'CoveragePath':
        """
        Keep the waypoints where ``mask`` holds (e.g. those IK reaches).

        Kept waypoints stay one strip only where nothing between them was removed: a
        removed waypoint splits its strip, so the tool is lifted over the gap.
        """
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self.strips.shape:
            raise InputError(f'subset mask has shape {mask.shape}; expected '
                             f'{self.strips.shape} (one entry per waypoint)')
        kept = np.flatnonzero(mask)
        new_strip = np.ones(len(kept), dtype=bool)
        new_strip[1:] = (np.diff(kept) != 1) | (self.strips[kept[1:]] != self.strips[kept[:-1]])
        return CoveragePath(self.positions[kept], self.normals[kept],
                            np.cumsum(new_strip) - 1, self.discs[kept], self.options)

    @classmethod
    def empty(cls, options: CoveragePathOptions = CoveragePathOptions()) -> 'CoveragePath':
        """Return a path without waypoints."""
        return cls(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64),
                   np.zeros(0, np.int64), options)

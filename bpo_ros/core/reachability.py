"""
The offline reachability map (RM) of the paper's section III-C: what it holds, building, file.

The map stores, under each key (a (radial distance, height) cell about the first arm
joint's axis in the arm mount frame, and a bin of approach directions), the best few arm
configurations whose tool point lies in the cell and whose approach lies within the map's
cone of the bin. It is built by :mod:`~bpo_ros.core.reachability_build` and kept in the
file format of :mod:`~bpo_ros.core.reachability_format`; it is asked for a robot through
:class:`~bpo_ros.core.arm_reach.ArmReach` (the query).
"""

import types

# ArmReach, QueryResult and world_T_base were this module's: importers of them keep working.
from bpo_ros.core.arm_reach import ArmReach, QueryResult, world_T_base  # noqa: F401
from bpo_ros.core.errors import ReachabilityMapError
from bpo_ros.core.reachability_build import _Sampling, build_map
from bpo_ros.core.reachability_format import direction_bin_count, key_table_size, MapOptions
from bpo_ros.core.reachability_format import read_map_file
from bpo_ros.core.reachability_format import write_map_file
from bpo_ros.core.robot import Robot
import numpy as np


class ReachabilityMap:
    """
    Where the arm's tool can be, in which approach directions, with which manipulability.

    Build with :meth:`build` (or the ``build_reachability_map`` command), keep with
    :meth:`save`, get back with :meth:`load`; ask it through
    :class:`~bpo_ros.core.arm_reach.ArmReach`.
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

    def _unpack(self, arrays: dict, metadata: dict) -> None:
        self._arrays = arrays
        self.metadata = metadata
        #: The robot description the map was built for (its SHA-256).
        self.robot_hash = str(metadata['robot_hash'])
        arm_joints = metadata['arm_joints']
        # The build's joint grid, as the file keeps it: grid index -> joint values in one
        # place (_Sampling.configurations) for the build and the map's readers.
        self._sampling = _Sampling(
            values=[np.asarray(v, dtype=float) for v in metadata['joint_grid']],
            sampled=np.array([arm_joints.index(j) for j in metadata['sampled_joints']]),
            fixed={arm_joints.index(j): float(v) for j, v in metadata['held_joints'].items()})
        #: Joint 1's value in every stored configuration [rad] (the map's symmetry).
        self.first_joint_held_rad = float(metadata['held_joints'][arm_joints[0]])
        self.first_joint_limits_rad = np.asarray(metadata['joint_limits'], dtype=float)[0, :2]
        #: Tops of the stationary base and the lift-carried parts in the mount frame [m]
        #: (None: no such part); configurations reaching below them are checked against
        #: the robot's base at query time.
        self.base_tops_m = (metadata['stationary_top_m'], metadata['carried_top_m'])
        self.collision_margin_m = float(metadata['options']['collision_margin_m'])
        self.resolution_m = float(metadata['options']['resolution_m'])
        self.per_face = int(metadata['options']['direction_bins_per_face'])
        self.cone_deg = float(metadata['options']['approach_cone_deg'])
        self.bins = direction_bin_count(self.per_face)
        self.radial_cells = int(metadata['radial_cells'])
        self.lowest_height_cell = int(metadata['lowest_height_cell'])
        self.keys = arrays['keys']
        self.candidates = arrays['candidates']
        # Dense (cell, bin) -> row table: a key's row is one index, no search (a query's
        # whole lookup).
        self.row_of_key = np.full(
            key_table_size(self.radial_cells, metadata['height_cells'], self.per_face), -1,
            dtype=np.int32)
        self.row_of_key[self.keys] = np.arange(len(self.keys), dtype=np.int32)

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
        """SHA-256 of the map's arrays and metadata (``reachability_format.content_hash``)."""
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
        q = self._sampling.configurations(self._arrays['config_grid_index'][config_index],
                                          len(self.metadata['arm_joints']))
        q[:, 0] = first_joint_rad
        return q

    def joint_configuration(self, config_index: int, first_joint_rad: float) -> np.ndarray:
        """Arm joint values [rad] of a stored configuration with the first joint set."""
        return self.joint_configurations([config_index], [first_joint_rad])[0]


__all__ = ['ArmReach', 'ReachabilityMap', 'QueryResult', 'world_T_base']

"""
What planner_node publishes besides the plan message, and the last plan kept over restarts.

:func:`plan_markers` draws a plan for RViz users (discs coloured by placement, robot
footprints). :class:`LastPlanStore` keeps the published messages of the last good plan in
``data_directory`` (one file, :data:`LAST_PLAN_FILE`, written atomically: temp file,
fsync, rename), so the node republishes them when it starts again; a plan made for
another robot description or reachability map, or a damaged file, is not republished.
"""

import json
import os
from pathlib import Path
import tempfile
import time

from bpo_interfaces.msg import PlacementPlan
from bpo_ros.nodes.conversions import yaw_pose
from geometry_msgs.msg import Point, PoseArray
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

#: The file in ``data_directory`` that holds the last good plan.
LAST_PLAN_FILE = 'last_plan.npz'
LAST_PLAN_FORMAT = 1
#: The messages of a plan as published and kept, in publishing order: name, type.
PLAN_MESSAGES = {'placement_plan': PlacementPlan, 'base_placements': PoseArray,
                 'summary': String, 'markers': MarkerArray}


class UnusableLastPlan(Exception):
    """The kept plan cannot be republished; the message says why."""


class LastPlanStore:
    """The last good plan's messages in ``directory``, for one robot and reachability map."""

    def __init__(self, directory: Path, robot_hash: str, map_hash: str):
        self.directory, self.robot_hash, self.map_hash = directory, robot_hash, map_hash

    @property
    def path(self) -> Path:
        """Return the file that holds the last plan."""
        return self.directory / LAST_PLAN_FILE

    def save(self, messages: dict):
        """
        Write the published ``messages`` (by :data:`PLAN_MESSAGES` name) atomically.

        :raises OSError: the directory cannot be made or written; nothing is left behind.
        """
        directory = self.directory
        temporary = None
        try:
            directory.mkdir(parents=True, exist_ok=True)
            header = {'format': LAST_PLAN_FORMAT, 'robot_hash': self.robot_hash,
                      'reachability_map_hash': self.map_hash,
                      'saved_at': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}
            arrays = {'header': json.dumps(header).encode()}
            for name in PLAN_MESSAGES:
                arrays[name] = serialize_message(messages[name])
            descriptor, temporary = tempfile.mkstemp(dir=directory, prefix='.last_plan.',
                                                     suffix='.partial')
            with os.fdopen(descriptor, 'wb') as stream:
                np.savez(stream, **{k: np.frombuffer(v, dtype=np.uint8)
                                    for k, v in arrays.items()})
                stream.flush()
                os.fsync(stream.fileno())
            os.replace(temporary, self.path)
            temporary = None
        finally:
            if temporary is not None:
                Path(temporary).unlink(missing_ok=True)

    def load(self):
        """
        Return the kept messages (by name) and when they were saved, or None: no file.

        :raises UnusableLastPlan: the file is unreadable, or made for another robot
            description or reachability map.
        """
        path = self.path
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as archive:
                header = json.loads(archive['header'].tobytes().decode())
                messages = {name: deserialize_message(archive[name].tobytes(), kind)
                            for name, kind in PLAN_MESSAGES.items()}
        except Exception as error:   # a damaged file is reported and ignored, never fatal
            raise UnusableLastPlan(f'unreadable ({type(error).__name__})') from None
        if header.get('robot_hash') != self.robot_hash or \
                header.get('reachability_map_hash') != self.map_hash:
            raise UnusableLastPlan('it was made for another robot description or '
                                   'reachability map')
        return messages, header.get('saved_at')


def plan_markers(result, header, footprint: np.ndarray) -> MarkerArray:
    """Discs coloured by placement and robot footprints, for users with RViz."""
    palette = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
               (0.58, 0.4, 0.74), (0.55, 0.34, 0.29)]
    markers = MarkerArray(markers=[Marker(header=header, action=Marker.DELETEALL)])
    discs = result.discs
    for k, placement in enumerate(result.plan.placements):
        r, g, b = palette[k % len(palette)]
        spheres = Marker(header=header, ns='discs', id=k, type=Marker.SPHERE_LIST,
                         action=Marker.ADD, color=ColorRGBA(r=r, g=g, b=b, a=0.8))
        spheres.pose.orientation.w = 1.0
        spheres.scale.x = spheres.scale.y = spheres.scale.z = float(2 * discs.radii[0])
        spheres.points = [Point(x=float(c[0]), y=float(c[1]), z=float(c[2]))
                          for c in discs.centres[placement.disc_indices]]
        outline = Marker(header=header, ns='footprints', id=k, type=Marker.LINE_STRIP,
                         action=Marker.ADD, color=ColorRGBA(r=r, g=g, b=b, a=1.0))
        outline.pose = yaw_pose(*placement.pose)
        outline.scale.x = 0.02
        outline.points = [Point(x=float(x), y=float(y), z=0.0)
                          for x, y in np.vstack([footprint, footprint[:1]])]
        markers.markers.extend([spheres, outline])
    return markers

"""The scene as ``visualization_msgs/MarkerArray`` for RViz2 and Foxglove (message building only, no rclpy).

One array per published state, in the simulator's world frame, each marker under a namespace
of its own so that a viewer can show or hide it:

- ``arm``: every link of the IIWA as a mesh marker (``MESH_RESOURCE``, the URDF's own STL
  meshes from ``pybullet_data``, by ``file://`` URI) at the link's frame: the arm as the
  simulator moves it, without ``robot_description`` or ``/tf``.
- ``blocks``: the three blocks, cubes in their colours at their poses.
- ``goal``: the episode's goal in words above the target block (``"reach the red block"``),
  and a ring of small spheres around the target block (for PushNext also around the block
  it must end next to, in that block's colour).
- ``tool``: the tool point, a small white sphere.

Markers carry no lifetime: each array replaces the last one (same namespaces and ids).
"""
from __future__ import annotations

import math
from typing import Sequence

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from .conversions import header, pose
from .scene import BLOCK_HALF_SIZE, BLOCK_RGBA

ARM_RGBA = (0.75, 0.75, 0.78, 1.0)
GOAL_TEXT_HEIGHT = 0.03       # metres: the text's height
GOAL_TEXT_ABOVE = 0.09        # metres above the target block's centre
RING_RADIUS = 0.05            # metres around a goal block's centre
RING_POINTS = 12
TOOL_DIAMETER = 0.02


def _colour(rgba: Sequence[float]) -> ColorRGBA:
    return ColorRGBA(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def _marker(stamp: float, frame_id: str, ns: str, ident: int, kind: int, rgba: Sequence[float],
            scale: Sequence[float], position=(0.0, 0.0, 0.0), quaternion=(0.0, 0.0, 0.0, 1.0)) -> Marker:
    m = Marker(header=header(stamp, frame_id), ns=ns, id=ident, type=kind, action=Marker.ADD,
               pose=pose(position, quaternion), color=_colour(rgba))
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in scale)
    return m


def _ring(stamp: float, frame_id: str, ident: int, centre, rgba) -> Marker:
    ring = _marker(stamp, frame_id, "goal", ident, Marker.SPHERE_LIST, rgba, (0.012, 0.012, 0.012))
    for k in range(RING_POINTS):
        angle = 2 * math.pi * k / RING_POINTS
        ring.points.append(Point(x=float(centre[0]) + RING_RADIUS * math.cos(angle),
                                 y=float(centre[1]) + RING_RADIUS * math.sin(angle), z=float(centre[2])))
    return ring


def scene_markers(stamp: float, frame_id: str, links: Sequence[tuple[str, Sequence[float], Sequence[float]]],
                  block_positions, block_quaternions, tool_position, target: int, next_to: int,
                  description: str) -> MarkerArray:
    """The scene's markers: ``links`` as ``(mesh path, position, xyzw quaternion)`` per arm link,
    the blocks (in the simulator's colours, by index), the tool point and the goal (``target`` and,
    for PushNext, ``next_to`` block indices, -1 for none; ``description`` in words)."""
    markers = []
    for i, (mesh, position, quaternion) in enumerate(links):
        m = _marker(stamp, frame_id, "arm", i, Marker.MESH_RESOURCE, ARM_RGBA, (1.0, 1.0, 1.0), position, quaternion)
        m.mesh_resource = f"file://{mesh}"
        markers.append(m)
    edge = 2 * BLOCK_HALF_SIZE
    for i, (position, quaternion) in enumerate(zip(block_positions, block_quaternions)):
        markers.append(_marker(stamp, frame_id, "blocks", i, Marker.CUBE, BLOCK_RGBA[i], (edge, edge, edge),
                               position, quaternion))
    if 0 <= target < len(block_positions):
        centre = block_positions[target]
        text = _marker(stamp, frame_id, "goal", 0, Marker.TEXT_VIEW_FACING, (1.0, 1.0, 1.0, 1.0),
                       (0.0, 0.0, GOAL_TEXT_HEIGHT), (centre[0], centre[1], centre[2] + GOAL_TEXT_ABOVE))
        text.text = description
        markers.append(text)
        markers.append(_ring(stamp, frame_id, 1, centre, BLOCK_RGBA[target]))
    if 0 <= next_to < len(block_positions):
        markers.append(_ring(stamp, frame_id, 2, block_positions[next_to], BLOCK_RGBA[next_to]))
    markers.append(_marker(stamp, frame_id, "tool", 0, Marker.SPHERE, (1.0, 1.0, 1.0, 1.0),
                           (TOOL_DIAMETER,) * 3, tool_position))
    return MarkerArray(markers=markers)

"""Headings on level ground: rotations about the world z axis, and angles of yaw.

A sole (or the feet's frame) on flat ground is placed by its position and its yaw ``psi``, the
angle of its x axis from the world x axis about world z (rad, > 0 turns left). One definition
each of the rotation of a heading, in 3-D (`yaw_rotation`) and in the ground plane
(`planar_rotation`), of its unit vectors (`heading_xy`, `lateral_xy`), of the yaw of a rotation
matrix (`yaw_of_rotation`), of wrapping an angle (`wrap_angle`) and of the mean of two headings
(`mean_yaw`).
"""

import math

import numpy as np


def yaw_rotation(yaw_rad: float) -> np.ndarray:
    """``R_z(yaw)`` (3 x 3): a flat sole turned to ``yaw_rad``."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def planar_rotation(yaw_rad: float) -> np.ndarray:
    """The 2 x 2 rotation of ``yaw_rad`` about world z, acting on ground-plane (x, y) vectors:
    its columns are `heading_xy` and `lateral_xy`."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s], [s, c]])


def heading_xy(yaw_rad: float) -> np.ndarray:
    """The unit vector (x, y) along the heading ``yaw_rad``: ``[cos psi, sin psi]``."""
    return np.array([math.cos(yaw_rad), math.sin(yaw_rad)])


def lateral_xy(yaw_rad: float) -> np.ndarray:
    """The unit vector (x, y) to the left of the heading ``yaw_rad``: ``[-sin psi, cos psi]``."""
    return np.array([-math.sin(yaw_rad), math.cos(yaw_rad)])


def yaw_of_rotation(R) -> float:
    """The yaw (rad) of the rotation matrix ``R`` (3 x 3): the heading of its x axis,
    ``atan2(R[1, 0], R[0, 0])``."""
    return np.arctan2(R[1, 0], R[0, 0])


def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def mean_yaw(yaw_a: float, yaw_b: float) -> float:
    """The mean of two headings (rad), the shorter way round."""
    return math.atan2(math.sin(yaw_a) + math.sin(yaw_b), math.cos(yaw_a) + math.cos(yaw_b))


def convex_hull(points) -> np.ndarray:
    """The convex hull (k, 2) of the points (n, 2), counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.asarray(points, dtype=float)))

    def turn(o, a, b) -> float:  # > 0: o -> a -> b turns left
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(sequence):
        chain = []
        for p in sequence:
            while len(chain) >= 2 and turn(chain[-2], chain[-1], p) <= 0.0:
                chain.pop()
            chain.append(p)
        return chain

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def distance_beyond_edges(point, hull) -> float:
    """``max_e n_e . (point - a_e)`` over the edges of the counter-clockwise ``hull``, m:
    < 0 inside (minus the distance to the boundary), > 0 outside."""
    hull = np.asarray(hull, dtype=float)
    edges = np.roll(hull, -1, axis=0) - hull
    normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / np.linalg.norm(edges, axis=1)[:, None]
    return float(np.max(np.einsum("ij,ij->i", normals, np.asarray(point, float) - hull)))

"""The viewer's orbit camera and its matrices (right-handed, wgpu clip space)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .gltf import Scene

__all__ = ["Camera", "EYE_FRACTION", "eye_height", "look_at", "perspective", "orthographic"]


#: The default eye height over the tree height: a person's 1.6 m eye before a 5 m tree, the
#: README picture's 3 m before the 9.45 m ``paper`` tree; scaled, so that every tree is seen
#: from the same relative height (a fixed 1.6 m eye looks steeply up a 100 m tree).
EYE_FRACTION = 0.32


def eye_height(scene: Scene) -> float:
    """Default eye height above the tree's base (metres): :data:`EYE_FRACTION` of its height."""
    lo, hi = scene.bounds
    return EYE_FRACTION * float(hi[1] - lo[1])


@dataclass
class Camera:
    """An orbit camera: angles in degrees (azimuth as the sun's), distance in metres."""

    target: np.ndarray
    azimuth: float = 20.0
    elevation: float = 8.0
    distance: float = 10.0
    fov: float = 40.0

    @classmethod
    def fit(cls, scene: Scene, *, azimuth: float = 20.0, elevation: float | None = None,
            fov: float = 40.0, aspect: float = 4 / 3,
            eye_height: float | None = None) -> "Camera":
        """The camera that frames the whole tree (its bounding sphere) from ``azimuth``.

        ``elevation`` None (the default): the eye stands :func:`eye_height` above the
        tree's base (``eye_height`` metres when given), a person's eye height scaled to the
        tree, looking at the tree's centre, so a 100 m tree and a 1 m bush are seen alike.
        """
        lo, hi = scene.bounds
        center = (lo + hi) / 2
        radius = float(np.linalg.norm(hi - lo)) / 2
        half = math.radians(fov) / 2
        half = min(half, math.atan(math.tan(half) * aspect))
        cam = cls(target=center, azimuth=azimuth, elevation=8.0 if elevation is None else elevation,
                  distance=radius / math.sin(half) * 1.05, fov=fov)
        if elevation is None:
            cam.elevation = cam.elevation_for_eye(scene, eye_height)
        return cam

    def elevation_for_eye(self, scene: Scene, height: float | None = None) -> float:
        """The orbit elevation (degrees) that puts the eye ``height`` metres above the tree's
        base (default :func:`eye_height`) at this camera's distance."""
        lo, hi = scene.bounds
        base = float(lo[1])
        h = eye_height(scene) if height is None else float(height)
        s = (base + h - float(self.target[1])) / self.distance
        return math.degrees(math.asin(max(-1.0, min(1.0, s))))

    @property
    def eye(self) -> np.ndarray:
        e, a = math.radians(self.elevation), math.radians(self.azimuth)
        return self.target + self.distance * np.array(
            [math.cos(e) * math.cos(a), math.sin(e), -math.cos(e) * math.sin(a)])

    def view_proj(self, aspect: float, near_far=None) -> np.ndarray:
        near = max(self.distance * 0.01, 0.01)
        far = self.distance * 10 + 2000
        if near_far:
            near, far = near_far
        return perspective(self.fov, aspect, near, far) @ look_at(self.eye, self.target)


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    u = np.asarray(up, float)
    if abs(f @ u) > 0.999:
        u = np.array([0.0, 0.0, 1.0])
    s = np.cross(f, u)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ np.asarray(eye, float)
    return m


def perspective(fov_deg, aspect, near, far) -> np.ndarray:
    """Right-handed perspective to wgpu clip space (depth 0..1)."""
    f = 1.0 / math.tan(math.radians(fov_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = far / (near - far)
    m[2, 3] = near * far / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic(half, near, far) -> np.ndarray:
    m = np.eye(4)
    m[0, 0] = m[1, 1] = 1.0 / half
    m[2, 2] = 1.0 / (near - far)
    m[2, 3] = near / (near - far)
    return m


"""A perspective pinhole camera and its fit to the bounds of a whole animation.

The camera is fitted once to the axis-aligned bounds of *all* frames, so every cell of a
contact sheet uses the same framing and the mesh does not appear to jump between cells.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import RenderError

__all__ = ["Camera", "fit_camera", "up_vector"]

_UP = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def up_vector(up_axis: str | None) -> np.ndarray:
    """Unit up vector for an up-axis name ("X", "Y" or "Z"; None means glTF's Y).

    Returns
    -------
    ndarray of float64, shape (3,)
    """
    key = str(up_axis or "Y").strip().upper()
    if key not in _UP:
        raise RenderError(f"up axis: expected 'X', 'Y' or 'Z', got {up_axis!r}")
    return np.array(_UP[key], dtype=np.float64)


@dataclass(frozen=True)
class Camera:
    """A right-handed look-at camera with a vertical field of view.

    Parameters
    ----------
    eye, target, up : ndarray of float64, shape (3,)
        Camera position, the point it looks at, and the world up direction.
    fov : float
        Vertical field of view in degrees.
    near : float
        Distance of the near plane; geometry closer than this is not drawn.
    """

    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray
    fov: float = 30.0
    near: float = 1e-3

    def rotation(self) -> np.ndarray:
        """World-to-view rotation, float64 (3, 3): rows are right, up and backward.

        View space looks down -Z (OpenGL convention), so visible points have z < 0.
        """
        back = np.asarray(self.eye, np.float64) - np.asarray(self.target, np.float64)
        back /= np.linalg.norm(back)
        right = np.cross(np.asarray(self.up, np.float64), back)
        n = np.linalg.norm(right)
        if n < 1e-12:  # looking straight along the up axis: any perpendicular will do
            helper = np.array([1.0, 0.0, 0.0]) if abs(back[0]) < 0.9 else np.array([0, 1.0, 0])
            right = np.cross(helper, back)
            n = np.linalg.norm(right)
        right /= n
        true_up = np.cross(back, right)
        return np.stack([right, true_up, back])

    def to_view(self, points: np.ndarray) -> np.ndarray:
        """World points to view space.

        Parameters
        ----------
        points : ndarray of float, shape (n, 3)

        Returns
        -------
        ndarray of float64, shape (n, 3)
        """
        rot = self.rotation()
        return (np.asarray(points, np.float64) - np.asarray(self.eye, np.float64)) @ rot.T

    def focal(self) -> float:
        """``1 / tan(fov / 2)``: the projection scale of the vertical axis."""
        return 1.0 / float(np.tan(np.radians(self.fov) / 2.0))

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """Project world points to pixel coordinates.

        Parameters
        ----------
        points : ndarray of float, shape (n, 3)
        width, height : int
            Image size in pixels; pixel ``(i, j)`` covers ``[i, i+1) x [j, j+1)``, rows
            from the top.

        Returns
        -------
        ndarray of float64, shape (n, 3)
            ``x`` and ``y`` in pixels and the view depth (> 0 in front of the camera).
        """
        v = self.to_view(points)
        depth = -v[:, 2]
        safe = np.where(depth != 0, depth, np.finfo(np.float64).tiny)
        f = self.focal()
        aspect = width / height
        x = (f / aspect * v[:, 0] / safe + 1.0) * 0.5 * width
        y = (1.0 - f * v[:, 1] / safe) * 0.5 * height
        return np.stack([x, y, depth], axis=1)

    def to_json(self) -> dict[str, object]:
        """Plain-JSON form (for image provenance)."""
        return {
            "eye": [round(float(v), 6) for v in self.eye],
            "target": [round(float(v), 6) for v in self.target],
            "up": [round(float(v), 6) for v in self.up],
            "fov": float(self.fov),
        }


def fit_camera(lo: np.ndarray, hi: np.ndarray, *, up_axis: str | None = "Y",
               azimuth: float = 30.0, elevation: float = 20.0, fov: float = 30.0,
               aspect: float = 1.0, margin: float = 0.06) -> Camera:
    """A camera that sees the whole box ``[lo, hi]`` from the given direction.

    Parameters
    ----------
    lo, hi : ndarray of float, shape (3,)
        Bounds of every frame to be drawn (the union, so the framing never changes).
    up_axis : {"X", "Y", "Z"} or None
        World up axis; the camera orbits around it.
    azimuth, elevation : float
        Degrees. Azimuth 0 looks at the front (from +Z for Y-up, from -Y for Z-up, from +Y
        for X-up), positive values orbit counter-clockwise seen from above; elevation
        raises the camera above the horizon.
    fov : float
        Vertical field of view in degrees.
    aspect : float
        Image width / height.
    margin : float
        Fraction of the half image left free around the box.

    Returns
    -------
    Camera
        Looking at the box centre from the nearest distance at which all eight corners
        project inside the image shrunk by ``margin``.
    """
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    finite = bool(np.isfinite(lo).all() and np.isfinite(hi).all())
    if lo.shape != (3,) or hi.shape != (3,) or not finite:
        raise RenderError("camera bounds: expected two finite 3-vectors")
    up = up_vector(up_axis)
    axis = int(np.argmax(up))
    # front direction and a right direction in the ground plane of each up axis
    front = {1: np.array([0.0, 0.0, 1.0]), 2: np.array([0.0, -1.0, 0.0]),
             0: np.array([0.0, 1.0, 0.0])}[axis]
    right = np.cross(up, front)
    az, el = np.radians(azimuth), np.radians(elevation)
    ground = np.cos(az) * front + np.sin(az) * right
    direction = np.cos(el) * ground + np.sin(el) * up  # from the target towards the eye
    centre = (lo + hi) / 2.0
    extent = hi - lo
    scale = float(np.linalg.norm(extent))
    if scale <= 0.0:
        scale = 1.0  # a single point: any distance shows it
    corners = np.array([[lo[0] if (k & 1) == 0 else hi[0],
                         lo[1] if (k & 2) == 0 else hi[1],
                         lo[2] if (k & 4) == 0 else hi[2]] for k in range(8)])
    probe = Camera(centre + direction * scale, centre, up, fov)
    rel = (corners - centre) @ probe.rotation().T  # corners in the camera's frame at the centre
    tan_y = np.tan(np.radians(fov) / 2.0) * (1.0 - margin)
    tan_x = tan_y * aspect
    # a corner at lateral offset x and depth offset z (towards the camera) stays inside when
    # |x| <= tan * (d - z), i.e. d >= |x| / tan + z
    need = np.maximum(np.abs(rel[:, 0]) / tan_x, np.abs(rel[:, 1]) / tan_y) + rel[:, 2]
    dist = float(max(need.max(), 1e-6 * scale))
    # keep the near plane in front of the closest corner (relative: any scene scale works)
    gap = dist - float(rel[:, 2].max())
    near = 0.01 * gap if gap > 0 else 1e-3 * dist
    return Camera(centre + direction * dist, centre, up, float(fov), near)

"""The simulated camera: OpenCV's pinhole + radial-tangential model, forward and EXACTLY inverted.

Model (the one ``cv2.projectPoints`` implements with 5 coefficients D = k1 k2 p1 p2 k3)::

    X_cam = R X_world + t                         (world -> camera, metres)
    x, y  = X/Z, Y/Z                              (normalized, undistorted)
    r2    = x^2 + y^2,  radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3
    x_d   = x radial + 2 p1 x y + p2 (r2 + 2 x^2)
    y_d   = y radial + p1 (r2 + 2 y^2) + 2 p2 x y
    u, v  = fx x_d + cx,  fy y_d + cy

The renderer needs the inverse (pixel -> ray). It is solved here by Newton's method on the
2x2 system with the analytic Jacobian, in float64, to ~1e-13 in normalized coordinates, so
that the pipeline's own undistortion (``cv2.undistortPoints``, an approximate fixed point)
is tested against the exact answer rather than against itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

_CHUNK = 1 << 15


def distort_normalized(xy: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Undistorted normalized coordinates (..., 2) -> distorted normalized (..., 2)."""
    k1, k2, p1, p2, k3 = (float(v) for v in D)
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def undistort_normalized(xyd: np.ndarray, D: np.ndarray, tol: float = 1e-13, max_iter: int = 30) -> np.ndarray:
    """Exact inverse of :func:`distort_normalized` by Newton's method; (..., 2) float64.

    Starts from x = x_d and stops when the largest residual |distort(x) - x_d| is below
    ``tol`` (normalized units; 1e-13 is ~3e-10 px at fx = 3000) or after ``max_iter`` steps.
    """
    k1, k2, p1, p2, k3 = (float(v) for v in D)
    target = np.asarray(xyd, dtype=np.float64)
    if not any((k1, k2, p1, p2, k3)):
        return target.copy()
    if target.size > 2 * _CHUNK:  # in cache-sized chunks: several times faster on big grids
        flat = target.reshape(-1, 2)
        out = np.empty_like(flat)
        for i in range(0, flat.shape[0], _CHUNK):
            out[i : i + _CHUNK] = undistort_normalized(flat[i : i + _CHUNK], D, tol, max_iter)
        return out.reshape(target.shape)
    x = target[..., 0].copy()
    y = target[..., 1].copy()
    xd, yd = target[..., 0], target[..., 1]
    for _ in range(max_iter):
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        fx_ = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
        fy_ = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
        if max(float(np.abs(fx_).max(initial=0.0)), float(np.abs(fy_).max(initial=0.0))) < tol:
            break
        g = 2.0 * k1 + r2 * (4.0 * k2 + 6.0 * k3 * r2)  # d(radial)/d(r2) * 2
        j11 = radial + g * x * x + 2.0 * p1 * y + 6.0 * p2 * x
        j12 = g * x * y + 2.0 * p1 * x + 2.0 * p2 * y
        j21 = g * x * y + 2.0 * p1 * x + 2.0 * p2 * y
        j22 = radial + g * y * y + 6.0 * p1 * y + 2.0 * p2 * x
        det = j11 * j22 - j12 * j21
        x = x - (j22 * fx_ - j12 * fy_) / det
        y = y - (j11 * fy_ - j21 * fx_) / det
    return np.stack([x, y], axis=-1)


@dataclass(frozen=True)
class Camera:
    """A calibrated camera: K (3, 3), D (5,), world->camera R (3, 3) and t (3,) in metres."""

    K: np.ndarray
    D: np.ndarray = field(default_factory=lambda: np.zeros(5))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", np.asarray(self.K, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "D", np.asarray(self.D, dtype=np.float64).reshape(-1)[:5])
        object.__setattr__(self, "R", np.asarray(self.R, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "t", np.asarray(self.t, dtype=np.float64).reshape(3))
        if self.D.size < 5:
            object.__setattr__(self, "D", np.pad(self.D, (0, 5 - self.D.size)))

    @property
    def centre(self) -> np.ndarray:
        """Camera centre in world coordinates (3,)."""
        return -self.R.T @ self.t

    def to_camera(self, X: np.ndarray) -> np.ndarray:
        """World points (N, 3) -> camera coordinates (N, 3)."""
        return np.asarray(X, dtype=np.float64) @ self.R.T + self.t

    def project(self, X: np.ndarray) -> np.ndarray:
        """World points (N, 3) -> pixels (N, 2), the same numbers as ``cv2.projectPoints``."""
        Xc = self.to_camera(X)
        xy = Xc[:, :2] / Xc[:, 2:3]
        return self.normalized_to_pixel(distort_normalized(xy, self.D))

    def normalized_to_pixel(self, xyd: np.ndarray) -> np.ndarray:
        K = self.K
        return np.stack([K[0, 0] * xyd[..., 0] + K[0, 1] * xyd[..., 1] + K[0, 2], K[1, 1] * xyd[..., 1] + K[1, 2]], axis=-1)

    def pixel_to_normalized(self, uv: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) -> undistorted normalized coordinates (..., 2), exact inversion."""
        uv = np.asarray(uv, dtype=np.float64)
        K = self.K
        yd = (uv[..., 1] - K[1, 2]) / K[1, 1]
        xd = (uv[..., 0] - K[0, 2] - K[0, 1] * yd) / K[0, 0]
        return undistort_normalized(np.stack([xd, yd], axis=-1), self.D)

    def rays(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rays through pixels: origin (3,) and world directions (..., 3).

        Directions are R^T (x, y, 1), not unit length: a hit at parameter s along them lies at
        depth s along this camera's optical axis (the renderer's depth output relies on it).
        """
        xy = self.pixel_to_normalized(uv)
        d_cam = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
        return self.centre, d_cam @ self.R

    def scaled(self, s: float) -> "Camera":
        """The same camera on an image resized by ``s`` (docs/design.md pixel-centre rule)."""
        K = self.K.copy()
        K[0, 0] *= s
        K[0, 1] *= s
        K[1, 1] *= s
        K[0, 2] = (K[0, 2] + 0.5) * s - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * s - 0.5
        return Camera(K, self.D, self.R, self.t)

    def posed(self, R: np.ndarray, t: np.ndarray) -> "Camera":
        """The same intrinsics with another world->camera pose."""
        return Camera(self.K, self.D, R, t)


def rotation_from_rvec(rvec: np.ndarray) -> np.ndarray:
    """Rodrigues vector (3,) radians -> rotation matrix (3, 3)."""
    import cv2

    return cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))[0]

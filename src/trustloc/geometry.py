"""Anchor placements: ball, altitude-limited "spherical cap" and the map box.

All samplers are batched: ``f(..., n, rng, batch=(B1, B2, ...))`` returns points of shape
``(*batch, n, 3)`` in m, drawn with the given ``numpy.random.Generator`` only.

The altitude-limited placement of Sec. IV-C / Sec. V-B (``fig:altitudedemo``) is defined
by the maximum anchor distance ``d_max`` and the altitude range ``R_z`` with
``d_max² = R_x² + R_y² + R_z²`` and ``R_x = R_y``, so ``R_x = √((d_max² − R_z²)/2)``. The
paper sweeps ``R_z = 3 … 29`` m at ``d_max = 50`` m, and ``R_z = d_max/√3 ≈ 28.9`` m is its
isotropic benchmark ``R_x = R_y = R_z``. Two readings are offered
(``r_z_reading``):

* ``"box"`` (default): anchors uniform in the box ``|Δx| ≤ R_x, |Δy| ≤ R_y, |Δz| ≤ R_z``
  around the target. Its corners lie exactly on the sphere of radius d_max (this is the only
  reading in which ``d_max² = R_x² + R_y² + R_z²`` holds literally and in which
  ``R_x``/``R_y`` "correspondingly change" with R_z, as the text says), every anchor is
  within d_max, and at ``R_z = d_max/√3`` the box is a cube whose directions have the
  isotropic second moments ``E[u uᵀ] = I/3`` of the ball.
* ``"slab"``: anchors uniform in the ball of radius d_max cut to ``|Δz| ≤ R_z`` (a sphere
  with its top and bottom caps removed). Its horizontal extent does not depend on R_z, and
  it becomes isotropic only at ``R_z = d_max``.
"""

from __future__ import annotations

import numpy as np

from ._validate import as_float_array, check_choice, check_positive
from .errors import bad_param

__all__ = [
    "R_Z_READINGS",
    "cap_half_extents",
    "sample_box",
    "sample_sphere",
    "sample_spherical_cap",
]

R_Z_READINGS = ("box", "slab")


def _batch_shape(batch, func):
    if batch is None:
        return ()
    if isinstance(batch, (int, np.integer)) and not isinstance(batch, bool):
        batch = (int(batch),)
    try:
        shape = tuple(int(b) for b in batch)
    except TypeError:
        raise bad_param(func, "batch", "an int or a tuple of ints", batch) from None
    if any(b < 0 for b in shape):
        raise bad_param(func, "batch", "non-negative sizes", batch)
    return shape


def _center(center_m, func):
    if center_m is None:
        return np.zeros(3)
    return as_float_array(center_m, func, "center_m", ndim_min=1, last=3)


def _shift(pts, c, func):
    """``pts (*batch, n, 3) + c[..., None, :]``; InputError when ``center_m`` does not fit."""
    try:
        np.broadcast_shapes(pts.shape, c.shape[:-1] + (1, 3))
    except ValueError:
        raise bad_param(func, "center_m", f"an array of shape (3,) or broadcastable to the "
                        f"batch shape {pts.shape[:-2]} + (3,)", f"shape {c.shape}") from None
    return pts + c[..., None, :]


def _check_n(n, func):
    check_positive(n, func, "n", strict=False, integer=True)
    return int(n)


def sample_sphere(radius_m: float, n: int, rng: np.random.Generator, *, batch=(),
                  center_m=None) -> np.ndarray:
    """Points uniform in the ball of radius ``radius_m`` around ``center_m``.

    Direction from a normalised Gaussian, radius ``R U^(1/3)`` (radial CDF ``(r/R)³``).

    Parameters
    ----------
    radius_m : float
        Ball radius (m), > 0.
    n : int
        Points per batch element.
    rng : numpy.random.Generator
    batch : int or tuple of int
        Leading batch shape.
    center_m : array_like, shape (3,) or ``(*batch, 3)``, optional
        Ball centre (default the origin).

    Returns
    -------
    points_m : ndarray, shape ``(*batch, n, 3)``
    """
    func = "sample_sphere"
    check_positive(radius_m, func, "radius_m")
    n = _check_n(n, func)
    shape = _batch_shape(batch, func) + (n,)
    c = _center(center_m, func)
    v = rng.standard_normal(shape + (3,))
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    norm[norm == 0] = 1.0
    r = radius_m * np.cbrt(rng.random(shape + (1,)))
    return _shift(v / norm * r, c, func)


def cap_half_extents(r_z_m: float, d_max_m: float = 50.0) -> tuple[float, float, float]:
    """``(R_x, R_y, R_z)`` with ``R_x = R_y = √((d_max² − R_z²)/2)`` (Sec. IV-C)."""
    func = "cap_half_extents"
    check_positive(r_z_m, func, "r_z_m")
    check_positive(d_max_m, func, "d_max_m")
    if not r_z_m < d_max_m:
        raise bad_param(func, "r_z_m", f"< d_max_m={d_max_m}", r_z_m)
    rx = float(np.sqrt(0.5 * (d_max_m**2 - r_z_m**2)))
    return rx, rx, float(r_z_m)


def sample_spherical_cap(r_z_m: float, n: int, rng: np.random.Generator, *,
                         d_max_m: float = 50.0, r_z_reading: str = "box", batch=(),
                         center_m=None) -> np.ndarray:
    """Anchors within ``d_max`` of the target and altitude range ``R_z`` (``fig:altitudedemo``).

    Parameters
    ----------
    r_z_m : float
        Altitude half-range R_z (m), ``0 < R_z < d_max``.
    n : int
        Anchors per batch element.
    rng : numpy.random.Generator
    d_max_m : float
        Maximum anchor distance d_max (m), default 50.
    r_z_reading : {"box", "slab"}
        Meaning of R_z (module docstring). ``"box"``: uniform in
        ``[±R_x] × [±R_y] × [±R_z]`` with ``R_x = R_y = √((d_max² − R_z²)/2)``;
        ``"slab"``: uniform in the ball of radius d_max with ``|Δz| ≤ R_z``.
    batch : int or tuple of int
    center_m : array_like, shape (3,) or ``(*batch, 3)``, optional
        The target position (default the origin).

    Returns
    -------
    points_m : ndarray, shape ``(*batch, n, 3)``
    """
    func = "sample_spherical_cap"
    check_positive(r_z_m, func, "r_z_m")
    check_positive(d_max_m, func, "d_max_m")
    if not r_z_m < d_max_m:
        raise bad_param(func, "r_z_m", f"< d_max_m={d_max_m}", r_z_m)
    check_choice(r_z_reading, R_Z_READINGS, func, "r_z_reading")
    n = _check_n(n, func)
    shape = _batch_shape(batch, func) + (n,)
    c = _center(center_m, func)
    if r_z_reading == "box":
        half = np.array(cap_half_extents(r_z_m, d_max_m))
        pts = rng.uniform(-1.0, 1.0, size=shape + (3,)) * half
    else:
        # z has marginal density ∝ d² − z² on [−R_z, R_z]; invert its CDF
        # F(z) = d² z − z³/3 with the trigonometric root of the depressed cubic, then draw
        # (x, y) uniform in the disc of radius √(d² − z²).
        d = float(d_max_m)
        fz = d * d * r_z_m - r_z_m**3 / 3.0
        t = rng.uniform(-fz, fz, size=shape)
        phi = np.arccos(np.clip(-1.5 * t / d**3, -1.0, 1.0))
        z = 2.0 * d * np.cos(phi / 3.0 - 2.0 * np.pi / 3.0)
        rho = np.sqrt(np.maximum(d * d - z * z, 0.0)) * np.sqrt(rng.random(shape))
        ang = rng.uniform(0.0, 2.0 * np.pi, size=shape)
        pts = np.stack([rho * np.cos(ang), rho * np.sin(ang), z], axis=-1)
    return _shift(pts, c, func)


def sample_box(n: int, rng: np.random.Generator, *, box_m=(300.0, 300.0, 10.0), batch=(),
               origin_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Points uniform in the map box ``origin + [0, box_x] × [0, box_y] × [0, box_z]``.

    Parameters
    ----------
    n : int
    rng : numpy.random.Generator
    box_m : array_like, shape (3,)
        Map size (m), default ``[300, 300, 10]`` (``tab:setup2``); each side >= 0.
    batch : int or tuple of int
    origin_m : array_like, shape (3,)
        Lower corner of the map.

    Returns
    -------
    points_m : ndarray, shape ``(*batch, n, 3)``
    """
    func = "sample_box"
    box = as_float_array(box_m, func, "box_m", ndim_min=1, last=3, nonneg=True)
    if box.ndim != 1:
        raise bad_param(func, "box_m", "a vector of 3 sizes", box.shape)
    org = as_float_array(origin_m, func, "origin_m", ndim_min=1, last=3)
    n = _check_n(n, func)
    shape = _batch_shape(batch, func) + (n,)
    return org + rng.random(shape + (3,)) * box

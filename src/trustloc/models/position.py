"""Position error of the broadcast anchor positions (Sec. III-B, ``eq:PosErr1``–``eq:PosErr3``).

``p° = p + e`` with ``e ~ N(0, σ_p²/3 · I3)`` (error power σ_p² spread evenly over the three
axes). σ_p is drawn per anchor from a uniform law whose reading is ambiguous in the paper:

* ``sigma_p_reading="variance"`` (default): σ_p² ~ U(low, high) m², as ``tab:setup1`` and
  ``tab:setup2`` print (σ²_p,n ~ U(0.1, 3.0)); σ_p then lies in [√0.1, √3] = [0.32, 1.73] m.
* ``sigma_p_reading="std"``: σ_p ~ U(low, high) m, as the text of Sec. III-B and
  Sec. V-B print ([σ_p^min, σ_p^max] = [0.1, 3]).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .._docfill import fill_common
from .._validate import as_float_array, check_positive
from ..config import Config, param
from ..errors import InputError

__all__ = ["DEFAULT_POSITION", "SIGMA_P_READINGS", "PositionErrorModel", "perturb_position"]

SIGMA_P_READINGS = ("variance", "std")


@lru_cache(maxsize=16)
def _leggauss(n: int):
    """Cached Gauss–Legendre nodes and weights on [-1, 1] (shared by the quadratures)."""
    x, w = np.polynomial.legendre.leggauss(n)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


@dataclass(frozen=True)
class PositionErrorModel(Config):
    """Law of the per-anchor position-error level σ_p (``tab:setup1``, ``tab:setup2``)."""

    low: float = param(0.1, ge=0.0, doc="lower bound of the uniform law (σ_p² in m² or σ_p in m)")
    high: float = param(3.0, ge=0.0, doc="upper bound of the uniform law (σ_p² in m² or σ_p in m)")
    sigma_p_reading: str = param("variance", choices=SIGMA_P_READINGS, reading=True,
                                 doc="which quantity is uniform: σ_p² (variance) or σ_p (std); "
                                     "see trustloc.models.position")

    __relations__ = (("high", ">=", "low"),)

    @property
    def sigma_p_min_m(self) -> float:
        """Smallest σ_p (m) the law can produce: the floor TAD puts under σ^f."""
        return float(np.sqrt(self.low) if self.sigma_p_reading == "variance" else self.low)

    @property
    def sigma_p_max_m(self) -> float:
        """Largest σ_p (m) the law can produce."""
        return float(np.sqrt(self.high) if self.sigma_p_reading == "variance" else self.high)

    @fill_common
    def sample_sigma(self, shape, rng: np.random.Generator) -> np.ndarray:
        """Draw σ_p (a standard deviation, m) for each anchor.

        Parameters
        ----------
        %(shape_rng)s

        Returns
        -------
        sigma_p_m : ndarray, shape ``shape``
        """
        u = rng.uniform(self.low, self.high, size=shape)
        return np.sqrt(u) if self.sigma_p_reading == "variance" else u

    def quadrature(self, n: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """Gauss–Legendre nodes σ_p (m) and weights (summing to 1) of the σ_p law.

        ``E[g(σ_p)] ≈ Σ w_i g(σ_i)``; exact for polynomials of degree < 2n in the uniform
        variable (σ_p² or σ_p).
        """
        check_positive(n, "PositionErrorModel.quadrature", "n", integer=True)
        x, w = _leggauss(n)
        u = 0.5 * (self.high - self.low) * x + 0.5 * (self.high + self.low)
        sig = np.sqrt(u) if self.sigma_p_reading == "variance" else u
        return sig, 0.5 * w

    def mean_sigma2_m2(self) -> float:
        """``E[σ_p²]`` in m²."""
        if self.sigma_p_reading == "variance":
            return 0.5 * (self.low + self.high)
        a, b = self.low, self.high
        return (a * a + a * b + b * b) / 3.0

    def perturb(self, pos_m, sigma_p_m, rng: np.random.Generator) -> np.ndarray:
        """Same as :func:`perturb_position`."""
        return perturb_position(pos_m, sigma_p_m, rng)


DEFAULT_POSITION = PositionErrorModel()


def perturb_position(pos_m, sigma_p_m, rng: np.random.Generator) -> np.ndarray:
    """Broadcast position ``p° = p + e``, ``e ~ N(0, σ_p²/3 · I3)`` (``eq:PosErr2``).

    Parameters
    ----------
    pos_m : array_like, shape (..., 3)
        True positions.
    sigma_p_m : array_like, shape (...)
        Position-error level σ_p (m) per point, broadcast against ``pos_m[..., 0]``.
    rng : numpy.random.Generator

    Returns
    -------
    pos_m : ndarray, shape (..., 3)
        New array; the input is not modified.
    """
    func = "perturb_position"
    p = as_float_array(pos_m, func, "pos_m", ndim_min=1, last=3)
    s = as_float_array(sigma_p_m, func, "sigma_p_m", nonneg=True)
    try:
        s = np.broadcast_to(s, p.shape[:-1])
    except ValueError:
        raise InputError(f"The 'sigma_p_m' parameter of {func} must broadcast to "
                         f"{p.shape[:-1]}. Got shape {s.shape} instead.") from None
    return p + (s / np.sqrt(3.0))[..., None] * rng.standard_normal(p.shape)

"""Combined per-link distance error and its reference table (Sec. IV-A, Sec. V-A).

A target at ``p_k`` receives an anchor's broadcast position ``p° = p_n + e`` and measures the
range ``d°`` to it. The modelled distance error of the link is

    ε^M = d° − ‖p° − p_k‖,

the ranging error plus the position error seen along the line of sight (the paper adds
ε^p and ε^d "with random angle"; we use the exact norm, not only its projection). With
``d = ‖p_n − p_k‖``, ``s = σ_p/√3`` and the range factor ``L = d°/d`` (log-normal with a
uniform σ_r, :mod:`trustloc.models.ranging`):

* ``‖p° − p_k‖ = ‖d u + e‖`` is ``s`` times a non-central χ with 3 degrees of freedom and
  non-centrality ``λ = d/s``, whose mean is
  ``E‖d u + e‖ = (d + s²/d) erf(λ/√2) + s √(2/π) exp(−λ²/2)`` and second moment
  ``d² + σ_p²``;
* ``L`` and ``e`` are independent, so

      μ^f(d, σ_p) = E[ε^M] = d E[L] − E‖d u + e‖,
      σ^f(d, σ_p)² = d² Var(L) + d² + σ_p² − (E‖d u + e‖)².

Both are evaluated in closed form (erf, erfi), i.e. deterministically, and tabulated on a
grid by :class:`ErrorTable` (Sec. V-A: "σ_M,n … can be built using a pre-determined reference
table"). Estimators and detectors look the table up with the **measured** range d°, because the
target does not know the true distance; the resulting error is of the order of the range error
itself (σ^f changes by ~4.4 % when d is replaced by d° at the paper's σ_r with the default
natural-log reading of ``eq:pathloss``; ~10 % with log10), see
``docs/repro/models-bounds.md``.

The PDF of a zero-mean Gaussian whose standard deviation is U(a, b) (the integral after
``eq:optimize``) is :func:`uniform_sigma_gaussian_pdf`, integrated numerically with
:func:`scipy.integrate.quad_vec` as the paper says; it also equals
``(E1(x²/2b²) − E1(x²/2a²)) / (2√(2π)(b − a))`` with the exponential integral E1, which the
tests use as an independent check.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy import special

from .._validate import as_float_array, check_choice, check_positive
from ..errors import InputError, bad_param
from .position import DEFAULT_POSITION, PositionErrorModel, _leggauss
from .ranging import DEFAULT_RANGING, RangingModel, lognormal_factor_moments, measure_range

__all__ = [
    "DISTANCE_LAWS",
    "ErrorTable",
    "default_table",
    "fit_uniform_sigma",
    "fit_uniform_sigma_binned",
    "fit_uniform_sigma_moments",
    "link_error_moments",
    "link_stats",
    "noncentral_chi3_mean",
    "pooled_error_moments",
    "pooled_range_error_moments",
    "sample_link_error",
    "sample_pooled_errors",
    "sigma_m_vs_coverage",
    "uniform_sigma_bin_probabilities",
    "uniform_sigma_gaussian_pdf",
]

#: how the distance of an anchor within the coverage radius R is distributed
#: ("ball": anchors uniform in the ball, density 3d²/R³; "uniform": d ~ U(0, R))
DISTANCE_LAWS = ("ball", "uniform")

_SQRT_2_PI = np.sqrt(2.0 / np.pi)


def noncentral_chi3_mean(dist_m, s_m):
    """``E‖d u + e‖`` for a unit vector u and ``e ~ N(0, s² I3)`` (m).

    ``(d + s²/d) erf(d/(s√2)) + s √(2/π) exp(−d²/(2s²))``, with the limits ``d`` (s = 0)
    and ``2 s √(2/π)`` (d = 0) taken exactly.

    Parameters
    ----------
    dist_m, s_m : array_like, broadcastable, >= 0
    """
    d, s = np.broadcast_arrays(np.asarray(dist_m, float), np.asarray(s_m, float))
    out = np.empty(d.shape)
    pos_s = s > 0
    pos_d = d > 0
    both = pos_s & pos_d
    dd, ss = d[both], s[both]
    out[both] = ((dd + ss * ss / dd) * special.erf(dd / (ss * np.sqrt(2.0)))
                 + ss * _SQRT_2_PI * np.exp(-0.5 * (dd / ss) ** 2))
    only_s = pos_s & ~pos_d
    out[only_s] = 2.0 * s[only_s] * _SQRT_2_PI
    out[~pos_s] = d[~pos_s]
    return out


def _broadcast_pair(func, d, sp):
    try:
        return np.broadcast_arrays(d, sp)
    except ValueError:
        raise InputError(f"The 'sigma_p_m' parameter of {func} must broadcast to the shape "
                         f"of 'dist_m' {d.shape}. Got shape {sp.shape} instead.") from None


def link_error_moments(dist_m, sigma_p_m, ranging: RangingModel = DEFAULT_RANGING):
    """Exact mean μ^f and standard deviation σ^f of ε^M for one link (m).

    Parameters
    ----------
    dist_m : array_like, shape (...)
        True anchor–target distance d, >= 0.
    sigma_p_m : array_like, broadcast to ``dist_m``
        The anchor's position-error level σ_p (m), >= 0.
    ranging : RangingModel

    Returns
    -------
    mu_f_m, sigma_f_m : ndarray, shape (...)
    """
    func = "link_error_moments"
    d = as_float_array(dist_m, func, "dist_m", nonneg=True)
    sp = as_float_array(sigma_p_m, func, "sigma_p_m", nonneg=True)
    d, sp = _broadcast_pair(func, d, sp)
    m1, m2 = lognormal_factor_moments(ranging)
    er = noncentral_chi3_mean(d, sp / np.sqrt(3.0))
    mu = d * m1 - er
    var = d * d * max(m2 - m1 * m1, 0.0) + d * d + sp * sp - er * er
    return mu, np.sqrt(np.maximum(var, 0.0))


def sample_link_error(dist_m, sigma_p_m, rng: np.random.Generator,
                      ranging: RangingModel = DEFAULT_RANGING):
    """Monte-Carlo draws of ε^M = d° − ‖p° − p_k‖ (m), for checking the closed forms.

    The direction of the link does not matter (the position error is isotropic), so the
    anchor is put on the z axis at distance d.

    Parameters
    ----------
    dist_m, sigma_p_m : array_like, broadcastable, >= 0
    rng : numpy.random.Generator

    Returns
    -------
    eps_m : ndarray, broadcast shape
    """
    func = "sample_link_error"
    d = as_float_array(dist_m, func, "dist_m", nonneg=True)
    sp = as_float_array(sigma_p_m, func, "sigma_p_m", nonneg=True)
    d, sp = _broadcast_pair(func, d, sp)
    d_meas = measure_range(d, rng, ranging)
    e = (sp / np.sqrt(3.0))[..., None] * rng.standard_normal(d.shape + (3,))
    e[..., 2] += d
    return d_meas - np.linalg.norm(e, axis=-1)


def _bilinear(grid_x0, dx, nx, grid_y0, dy, ny, table, x, y):
    """Bilinear interpolation on a uniform grid; x, y inside the grid."""
    fx = (x - grid_x0) / dx
    fy = (y - grid_y0) / dy
    ix = np.clip(np.floor(fx).astype(np.intp), 0, nx - 2)
    iy = np.clip(np.floor(fy).astype(np.intp), 0, ny - 2)
    tx = fx - ix
    ty = fy - iy
    t00 = table[ix, iy]
    t10 = table[ix + 1, iy]
    t01 = table[ix, iy + 1]
    t11 = table[ix + 1, iy + 1]
    return (t00 * (1 - tx) * (1 - ty) + t10 * tx * (1 - ty) + t01 * (1 - tx) * ty
            + t11 * tx * ty)


@dataclass(frozen=True, eq=False)
class ErrorTable:
    """Reference table of the fitted per-link mean μ^f and spread σ^f (Sec. V-A).

    Built on a uniform grid of distance × σ_p from the closed forms of
    :func:`link_error_moments` (deterministic, no Monte Carlo) and looked up by bilinear
    interpolation. Points outside the grid are evaluated with the closed form directly, so
    :meth:`lookup` is defined for every distance >= 0 and σ_p >= 0.

    Attributes
    ----------
    dist_m : ndarray, shape (nd,)
        Distance grid (default 0.5 … 150 m, step 0.25 m).
    sigma_p_m : ndarray, shape (ns,)
        σ_p grid (default 0 … 4 m, step 0.05 m).
    mu_f_m, sigma_f_m : ndarray, shape (nd, ns)
    ranging : RangingModel
    """

    dist_m: np.ndarray
    sigma_p_m: np.ndarray
    mu_f_m: np.ndarray
    sigma_f_m: np.ndarray
    ranging: RangingModel = field(default=DEFAULT_RANGING)

    @classmethod
    def build(cls, *, dist_min_m: float = 0.5, dist_max_m: float = 150.0,
              dist_step_m: float = 0.25, sigma_p_max_m: float = 4.0,
              sigma_p_step_m: float = 0.05,
              ranging: RangingModel = DEFAULT_RANGING) -> ErrorTable:
        """Tabulate μ^f and σ^f on a uniform grid (a few ms)."""
        f = "ErrorTable.build"
        check_positive(dist_min_m, f, "dist_min_m", strict=False)
        check_positive(dist_step_m, f, "dist_step_m")
        check_positive(sigma_p_max_m, f, "sigma_p_max_m")
        check_positive(sigma_p_step_m, f, "sigma_p_step_m")
        if not dist_max_m > dist_min_m + dist_step_m:
            raise bad_param(f, "dist_max_m", "> dist_min_m + dist_step_m", dist_max_m)
        nd = round((dist_max_m - dist_min_m) / dist_step_m) + 1
        ns = round(sigma_p_max_m / sigma_p_step_m) + 1
        d = dist_min_m + dist_step_m * np.arange(nd)
        s = sigma_p_step_m * np.arange(ns)
        mu, sig = link_error_moments(d[:, None], s[None, :], ranging)
        for a in (d, s, mu, sig):
            a.setflags(write=False)
        return cls(d, s, mu, sig, ranging)

    def lookup(self, range_m, sigma_p_m):
        """μ^f and σ^f (m) for each link, from its (measured) range and σ_p.

        Parameters
        ----------
        range_m : array_like, shape (...)
            Range of each link in m, any finite value. The target passes its *measured*
            range d° (it does not know the true distance); the table itself is indexed by
            true distance, which is >= 0, so a negative measured range (possible under
            additive noise near an anchor) is looked up at distance 0.
        sigma_p_m : array_like, broadcast to ``range_m``
            Broadcast position-error level σ_p (m), >= 0.

        Returns
        -------
        mu_f_m, sigma_f_m : ndarray, broadcast shape
        """
        func = "ErrorTable.lookup"
        r = np.maximum(as_float_array(range_m, func, "range_m"), 0.0)
        sp = as_float_array(sigma_p_m, func, "sigma_p_m", nonneg=True)
        try:
            r, sp = np.broadcast_arrays(r, sp)
        except ValueError:
            raise InputError(f"The 'sigma_p_m' parameter of {func} must broadcast to the "
                             f"shape of 'range_m' {r.shape}. Got shape {sp.shape} "
                             "instead.") from None
        d0, dd, nd = self.dist_m[0], self.dist_m[1] - self.dist_m[0], self.dist_m.size
        s0, ds, ns = self.sigma_p_m[0], self.sigma_p_m[1] - self.sigma_p_m[0], \
            self.sigma_p_m.size
        inside = (r >= d0) & (r <= self.dist_m[-1]) & (sp >= s0) & (sp <= self.sigma_p_m[-1])
        mu = np.empty(r.shape)
        sig = np.empty(r.shape)
        ri, si = r[inside], sp[inside]
        mu[inside] = _bilinear(d0, dd, nd, s0, ds, ns, self.mu_f_m, ri, si)
        sig[inside] = _bilinear(d0, dd, nd, s0, ds, ns, self.sigma_f_m, ri, si)
        out = ~inside
        if np.any(out):
            mu[out], sig[out] = link_error_moments(r[out], sp[out], self.ranging)
        return mu, sig


@lru_cache(maxsize=8)
def default_table(ranging: RangingModel = DEFAULT_RANGING) -> ErrorTable:
    """The cached :class:`ErrorTable` with the default grid for ``ranging``."""
    return ErrorTable.build(ranging=ranging)


def link_stats(range_m, sigma_p_m, ranging: RangingModel = DEFAULT_RANGING):
    """``default_table(ranging).lookup(range_m, sigma_p_m)`` → (μ^f, σ^f) in m."""
    return default_table(ranging).lookup(range_m, sigma_p_m)


# ------------------------------------------------------------------------------------------
# the Gaussian with a uniformly distributed standard deviation (integral after eq:optimize)
# ------------------------------------------------------------------------------------------
def _pdf_e1(x, a, b, mu):
    z = 0.5 * (np.asarray(x, float) - mu) ** 2
    out = np.empty(z.shape)
    small = z < 1e-300
    zz = z[~small]
    hi = special.exp1(zz / (b * b))
    lo = special.exp1(zz / (a * a)) if a > 0 else 0.0
    out[~small] = 0.5 * (hi - lo)
    out[small] = np.log(b / a) if a > 0 else np.inf
    return out / ((b - a) * np.sqrt(2.0 * np.pi))


def uniform_sigma_gaussian_pdf(x, a_m: float, b_m: float, *, mu_m: float = 0.0,
                               method: str = "quad"):
    """PDF of ``X | σ ~ N(μ, σ²)`` with ``σ ~ U(a, b)`` (the integral after ``eq:optimize``).

    ``f(x) = 1/(b − a) ∫_a^b φ((x − μ)/σ)/σ dσ``. The paper writes it in ``t = 1/σ`` and
    notes that it has no elementary closed form.

    Parameters
    ----------
    x : array_like, shape (...)
        Points (m).
    a_m, b_m : float
        Bounds of the uniform law of σ, ``0 <= a < b`` (``a = 0`` gives a log singularity
        at ``x = μ``).
    mu_m : float
        Mean.
    method : {"quad", "e1"}
        ``"quad"``: adaptive numerical integration over σ with
        :func:`scipy.integrate.quad_vec` (vectorised over x). ``"e1"``: the equivalent form
        with the exponential integral, ``(E1((x−μ)²/2b²) − E1((x−μ)²/2a²))/(2√(2π)(b−a))``.

    Returns
    -------
    pdf : ndarray, shape (...)
        Density in 1/m.
    """
    func = "uniform_sigma_gaussian_pdf"
    xx = as_float_array(x, func, "x")
    check_positive(a_m, func, "a_m", strict=False)
    check_positive(b_m, func, "b_m")
    if not b_m > a_m:
        raise bad_param(func, "b_m", f"> a_m={a_m}", b_m)
    check_choice(method, ("quad", "e1"), func, "method")
    if method == "e1":
        return _pdf_e1(xx, a_m, b_m, mu_m)
    z2 = ((xx - mu_m) ** 2).ravel()

    def integrand(sig):
        return np.exp(-0.5 * z2 / (sig * sig)) / (sig * np.sqrt(2.0 * np.pi))

    from scipy import integrate  # lazy: keep `import trustloc.models` light

    val, _ = integrate.quad_vec(integrand, a_m, b_m, epsabs=1e-13, epsrel=1e-10)
    return (val / (b_m - a_m)).reshape(xx.shape)


def _kurtosis_uniform_sigma(r):
    """E[X⁴]/E[X²]² of the uniform-σ Gaussian with σ ~ U(r b, b)."""
    num = 3.0 * (1 + r + r**2 + r**3 + r**4) / 5.0
    den = ((1 + r + r**2) / 3.0) ** 2
    return num / den


def fit_uniform_sigma(samples_m, *, mu_m: float | None = None) -> tuple[float, float]:
    """Fit (a, b) of the uniform-σ Gaussian to samples by matching E[x²] and E[x⁴].

    The kurtosis of the model runs from 3 (a = b, a Gaussian) to 5.4 (a = 0); a sample
    kurtosis outside that range is clipped to the nearest end.

    Parameters
    ----------
    samples_m : array_like, shape (n,)
    mu_m : float, optional
        Centre; the sample mean when omitted.

    Returns
    -------
    a_m, b_m : float
    """
    x = as_float_array(samples_m, "fit_uniform_sigma", "samples_m", ndim_min=1).ravel()
    if x.size < 2:
        raise bad_param("fit_uniform_sigma", "samples_m", "at least 2 samples", x.size)
    c = x - (x.mean() if mu_m is None else mu_m)
    m2 = float(np.mean(c ** 2))
    m4 = float(np.mean(c ** 4))
    if not m2 > 0:
        raise bad_param("fit_uniform_sigma", "samples_m", "samples that are not all equal "
                        "to the centre", f"{x.size} samples with zero spread")
    return fit_uniform_sigma_moments(m2, m4)


def fit_uniform_sigma_moments(m2: float, m4: float) -> tuple[float, float]:
    """(a, b) of the uniform-σ Gaussian with second moment ``m2`` and fourth ``m4``."""
    func = "fit_uniform_sigma_moments"
    if not (np.isfinite(m2) and m2 > 0):
        raise bad_param(func, "m2", "a finite second moment > 0 (samples with a spread)", m2)
    if not (np.isfinite(m4) and m4 >= 0):
        raise bad_param(func, "m4", "a finite fourth moment >= 0", m4)
    k = m4 / (m2 * m2)
    if k >= _kurtosis_uniform_sigma(0.0):
        r = 0.0
    elif k <= 3.0:
        r = 1.0
    else:
        from scipy import optimize  # lazy: keep `import trustloc.models` light

        r = optimize.brentq(lambda t: _kurtosis_uniform_sigma(t) - k, 0.0, 1.0 - 1e-12,
                            xtol=1e-14)
    b = np.sqrt(3.0 * m2 / (1 + r + r * r))
    return float(r * b), float(b)


def uniform_sigma_bin_probabilities(edges_m, a_m: float, b_m: float, *, mu_m: float = 0.0,
                                    n_nodes: int = 64) -> np.ndarray:
    """Probabilities of the bins ``edges`` (and the two tails) under the uniform-σ Gaussian.

    ``P(lo < X < hi) = E_σ[Φ((hi − μ)/σ) − Φ((lo − μ)/σ)]``, the expectation over
    σ ~ U(a, b) by Gauss–Legendre quadrature.

    Returns
    -------
    prob : ndarray, shape (len(edges) + 1,)
        ``[P(X < edges[0]), P(bin 0), …, P(X > edges[-1])]``.
    """
    e = as_float_array(edges_m, "uniform_sigma_bin_probabilities", "edges_m", ndim_min=1)
    x, w = _leggauss(n_nodes)
    sig = 0.5 * (b_m - a_m) * x + 0.5 * (b_m + a_m)
    sig = np.maximum(sig, 1e-12)
    cdf = np.sum(0.5 * w[:, None] * special.ndtr((e[None, :] - mu_m) / sig[:, None]), axis=0)
    return np.diff(np.concatenate([[0.0], cdf, [1.0]]))


def fit_uniform_sigma_binned(edges_m, counts, *, below: int = 0, above: int = 0,
                             mu_m: float = 0.0) -> tuple[float, float]:
    """Maximum-likelihood (a, b) of the uniform-σ Gaussian from a histogram.

    Maximises the multinomial log-likelihood of the bin counts (with the counts ``below``
    and ``above`` the edges as two tail bins); started from the moment fit of the histogram.

    Returns
    -------
    a_m, b_m : float
    """
    func = "fit_uniform_sigma_binned"
    e = as_float_array(edges_m, func, "edges_m", ndim_min=1)
    c = as_float_array(counts, func, "counts", ndim_min=1, nonneg=True)
    if c.size != e.size - 1:
        raise bad_param(func, "counts", f"{e.size - 1} bin counts", c.size)
    allc = np.concatenate([[below], c, [above]])
    mid = 0.5 * (e[:-1] + e[1:]) - mu_m
    tot = max(c.sum(), 1.0)
    m2 = float(np.sum(c * mid**2) / tot)
    if not m2 > 0:
        raise bad_param(func, "counts", "counts with some weight away from 'mu_m' (the "
                        "histogram's moments start the fit)", f"second moment {m2!r}")
    m4 = float(np.sum(c * mid**4) / tot)
    a0, b0 = fit_uniform_sigma_moments(m2, m4)

    def nll(theta):
        a = np.exp(theta[0])
        b = a + np.exp(theta[1])
        p = uniform_sigma_bin_probabilities(e, a, b, mu_m=mu_m)
        return -float(np.sum(allc * np.log(np.maximum(p, 1e-300))))

    x0 = np.log([max(a0, 0.05 * b0), max(b0 - a0, 0.05 * b0)])
    from scipy import optimize  # lazy: keep `import trustloc.models` light

    res = optimize.minimize(nll, x0, method="Nelder-Mead",
                            options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 2000})
    a = float(np.exp(res.x[0]))
    return a, float(a + np.exp(res.x[1]))


# ------------------------------------------------------------------------------------------
# pooled error within a coverage radius (fig:errconvert, fig:coverteddist)
# ------------------------------------------------------------------------------------------
def _distance_quadrature(coverage_m, law, n):
    x, w = _leggauss(n)
    R = np.asarray(coverage_m, float)[..., None]
    d = 0.5 * R * (x + 1.0)
    if law == "ball":
        wd = 0.5 * w * 3.0 * d * d / R**2          # density 3d²/R³ times dd = R/2 dx
    else:
        wd = 0.5 * w * np.ones_like(d)
    return d, wd


def _check_pooled_args(func, coverage_m, ranging, position, distance_law):
    R = as_float_array(coverage_m, func, "coverage_m")
    if np.any(R <= 0):
        raise bad_param(func, "coverage_m", "> 0", float(np.min(R)))
    if not isinstance(ranging, RangingModel):
        raise bad_param(func, "ranging", "a RangingModel", type(ranging).__name__)
    if not isinstance(position, PositionErrorModel):
        raise bad_param(func, "position", "a PositionErrorModel", type(position).__name__)
    check_choice(distance_law, DISTANCE_LAWS, func, "distance_law")
    return R


def pooled_error_moments(coverage_m, *, ranging: RangingModel = DEFAULT_RANGING,
                         position: PositionErrorModel = DEFAULT_POSITION,
                         distance_law: str = "ball", n_dist: int = 96, n_sigma: int = 24):
    """Mean and standard deviation (m) of ε^M pooled over the links within a coverage.

    Anchors are uniform within the coverage radius R (``distance_law="ball"``: density
    3d²/R³; ``"uniform"``: d ~ U(0, R)), σ_p follows ``position`` and σ_r follows
    ``ranging``. Computed by Gauss–Legendre quadrature of the per-link closed forms
    (deterministic): ``E[ε] = E[μ^f]``, ``Var ε = E[σ^f²] + Var μ^f``.

    Parameters
    ----------
    coverage_m : array_like, shape (...)
        Coverage radii R (m), > 0.

    Returns
    -------
    mean_m, std_m : ndarray, shape (...)
    """
    func = "pooled_error_moments"
    R = _check_pooled_args(func, coverage_m, ranging, position, distance_law)
    d, wd = _distance_quadrature(R, distance_law, n_dist)           # (..., nd)
    sp, ws = position.quadrature(n_sigma)                            # (ns,)
    mu, sig = link_error_moments(d[..., None], sp, ranging)          # (..., nd, ns)
    w = wd[..., None] * ws
    m1 = np.sum(w * mu, axis=(-2, -1))
    m2 = np.sum(w * (sig * sig + mu * mu), axis=(-2, -1))
    return m1, np.sqrt(np.maximum(m2 - m1 * m1, 0.0))


def pooled_range_error_moments(coverage_m, *, ranging: RangingModel = DEFAULT_RANGING,
                               distance_law: str = "ball"):
    """Mean and standard deviation (m) of the ranging error ε^d = d° − d alone, pooled over
    distances within the coverage (closed form).

    Returns
    -------
    mean_m, std_m : ndarray, shape of ``coverage_m``
    """
    func = "pooled_range_error_moments"
    R = _check_pooled_args(func, coverage_m, ranging, DEFAULT_POSITION, distance_law)
    m1, m2 = lognormal_factor_moments(ranging)
    # E[d^k] of the distance law
    if distance_law == "ball":
        ed, ed2 = 0.75 * R, 0.6 * R**2
    else:
        ed, ed2 = 0.5 * R, R**2 / 3.0
    mean = ed * (m1 - 1.0)
    var = ed2 * (m2 - 2.0 * m1 + 1.0) - mean * mean
    return mean, np.sqrt(np.maximum(var, 0.0))


def sigma_m_vs_coverage(coverage_m, *, ranging: RangingModel = DEFAULT_RANGING,
                        position: PositionErrorModel = DEFAULT_POSITION,
                        distance_law: str = "ball"):
    """σ_M (m) of the pooled modelled distance error against coverage (``fig:coverteddist``).

    The standard deviation of :func:`pooled_error_moments` (the spread around the pooled
    mean, which is small: the Gaussian fit N(μ, σ_M²) of ``fig:FittedG``).

    Parameters
    ----------
    coverage_m : array_like, shape (...)
        Coverage radii (m), > 0 (the paper: 5 … 100 m; 50 m in most experiments).

    Returns
    -------
    sigma_m : ndarray, shape (...)
    """
    return pooled_error_moments(coverage_m, ranging=ranging, position=position,
                                distance_law=distance_law)[1]


def sample_pooled_errors(coverage_m: float, n: int, rng: np.random.Generator, *,
                         ranging: RangingModel = DEFAULT_RANGING,
                         position: PositionErrorModel = DEFAULT_POSITION,
                         distance_law: str = "ball"):
    """Monte-Carlo draws of the pooled ranging error ε^d and combined error ε^M (m).

    Parameters
    ----------
    coverage_m : float
        Coverage radius R (m).
    n : int
        Number of links.
    rng : numpy.random.Generator

    Returns
    -------
    eps_d_m, eps_m_m : ndarray, shape (n,)
        ``d° − d`` and ``d° − ‖p° − p_k‖`` of the same links.
    """
    func = "sample_pooled_errors"
    check_positive(coverage_m, func, "coverage_m")
    check_positive(n, func, "n", integer=True)
    _check_pooled_args(func, coverage_m, ranging, position, distance_law)
    u = rng.random(n)
    d = coverage_m * (np.cbrt(u) if distance_law == "ball" else u)
    sp = position.sample_sigma(n, rng)
    d_meas = measure_range(d, rng, ranging)
    e = (sp / np.sqrt(3.0))[:, None] * rng.standard_normal((n, 3))
    e[:, 2] += d
    return d_meas - d, d_meas - np.linalg.norm(e, axis=-1)

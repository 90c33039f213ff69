"""RSSI path-loss ranging model (Sec. III-A, ``eq:pathloss``, ``tab:pathpara``).

The received signal strength at distance ``d`` is

    P_r(d) = P_r(d0) - 10 n_p log(d / d0) + X,   X ~ N(0, σ_r²),   σ_r ~ U(σ_r_min, σ_r_max)

(``eq:pathloss``; σ_r is redrawn for every link and every call, "σ_r(t) ~ U"). The target
inverts the mean path loss to get its range, ``d° = d0 b^((P_r(d0) - P_r) / (10 n_p))`` for
the logarithm base b, which equals ``d · exp(-κ X)`` with ``κ = ln b / (10 n_p)``. The range
is therefore log-normal around the true distance: its error grows linearly with distance and
has a small positive mean ``d (E[exp(κ² σ_r² / 2)] - 1)`` (``fig:RSSI100``).

Reading of the logarithm's base (``RangingModel.log_base``). ``eq:pathloss`` writes
"log" without a base. The textbook dB path-loss model uses log10 (``log_base="10"``). The
paper's reported error levels are reproduced only with the natural logarithm
(``log_base="e"``, the default): with it, and nothing else changed, the ``magd-step-size``
and ``tab:setup2`` no-attack errors come close to the paper's, while log10 gives errors well
above them (the numbers of the recorded full run: docs/reproduction.md, generated).
Natural log is what a simulation written with ``numpy.log`` computes; it is equivalent to
log10 with σ_r divided by ln 10. Physically it is implausible for a real receiver (the mean
RSSI it implies at tens of metres lies far below any receiver's sensitivity; the
``ranging-error`` summary gives it at 50 m): model real radios with ``log_base="10"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import special

from .._docfill import fill_common
from .._threads import run_rows
from .._validate import as_float_array
from ..config import Config, param
from ..errors import bad_param

__all__ = [
    "DEFAULT_RANGING",
    "LOG_BASES",
    "log_factor",
    "path_loss_db",
    "RangingModel",
    "lognormal_factor_moments",
    "mean_rssi_dbm",
    "measure_range",
    "range_error_moments",
    "range_from_rssi",
    "rssi_dbm",
    "sample_sigma_r",
]


#: the readings of eq:pathloss's logarithm
LOG_BASES = ("e", "10")


@dataclass(frozen=True)
class RangingModel(Config):
    """Parameters of the RSSI path-loss model (``tab:pathpara``).

    Attributes
    ----------
    n_p : float
        Path-loss exponent (3.0).
    d0_m : float
        Reference distance d0 in m (1.0).
    p0_dbm : float
        Mean RSSI at the reference distance, P_r(d0), in dBm (-30.0).
    sigma_r_min_db, sigma_r_max_db : float
        Range of the uniform law of the RSSI noise standard deviation σ_r in dB ([0.5, 2]).
    log_base : {"e", "10"}
        Base of the logarithm in ``eq:pathloss`` (printed without a base). ``"e"`` (default)
        reproduces the paper's reported errors; ``"10"`` is the textbook dB model. See the
        module docstring.
    """

    n_p: float = param(3.0, gt=0.0, doc="path-loss exponent n_p (tab:pathpara)")
    d0_m: float = param(1.0, gt=0.0, unit="m", doc="reference distance d0")
    p0_dbm: float = param(-30.0, unit="dBm", doc="mean RSSI at the reference distance, P_r(d0)")
    sigma_r_min_db: float = param(0.5, ge=0.0, unit="dB",
                                  doc="lower bound of the uniform law of σ_r")
    sigma_r_max_db: float = param(2.0, ge=0.0, unit="dB",
                                  doc="upper bound of the uniform law of σ_r")
    log_base: str = param("e", choices=LOG_BASES, reading=True,
                          doc="base of the logarithm in eq:pathloss (printed without a base)")

    __relations__ = (("sigma_r_max_db", ">=", "sigma_r_min_db"),)

    @property
    def log_factor(self) -> float:
        """``ln b`` for the logarithm base b (1 for ``"e"``, ln 10 for ``"10"``)."""
        return log_factor(self.log_base)

    @property
    def kappa(self) -> float:
        """``ln(b) / (10 n_p)``: 1 dB of RSSI error is a factor ``exp(κ)`` in range."""
        return float(self.log_factor / (10.0 * self.n_p))


DEFAULT_RANGING = RangingModel()


def log_factor(log_base: str) -> float:
    """``ln b`` of the logarithm base ``b`` of ``eq:pathloss`` (one of :data:`LOG_BASES`)."""
    return 1.0 if log_base == "e" else float(np.log(10.0))


def path_loss_db(dist_m, *, n_p: float, d0_m: float, log_base: str):
    """The path loss ``10 n_p log_b(d / d0)`` in dB of ``eq:pathloss`` (the one place the law
    is written; the RSSI is ``P_r(d0)`` minus it), for any array of distances d > 0."""
    return 10.0 * n_p * np.log(np.asarray(dist_m, dtype=float) / d0_m) / log_factor(log_base)


def _check_model(model, func):
    if not isinstance(model, RangingModel):
        raise bad_param(func, "model", "a RangingModel", type(model).__name__)
    return model


@fill_common
def sample_sigma_r(shape, rng: np.random.Generator, model: RangingModel = DEFAULT_RANGING):
    """Draw σ_r ~ U(σ_r_min, σ_r_max) in dB, one per link and call.

    Parameters
    ----------
    %(shape_rng)s

    Returns
    -------
    sigma_r_db : ndarray, shape ``shape``
    """
    _check_model(model, "sample_sigma_r")
    return rng.uniform(model.sigma_r_min_db, model.sigma_r_max_db, size=shape)


def mean_rssi_dbm(dist_m, model: RangingModel = DEFAULT_RANGING):
    """Noise-free RSSI ``P_r(d0) - 10 n_p log(d/d0)`` in dBm (``eq:pathloss``), d > 0."""
    func = "mean_rssi_dbm"
    _check_model(model, func)
    d = as_float_array(dist_m, func, "dist_m")
    if np.any(d <= 0):
        raise bad_param(func, "dist_m", "> 0 everywhere (log path loss)", float(np.min(d)))
    return model.p0_dbm - path_loss_db(d, n_p=model.n_p, d0_m=model.d0_m,
                                       log_base=model.log_base)


def rssi_dbm(dist_m, rng: np.random.Generator, model: RangingModel = DEFAULT_RANGING, *,
             sigma_r_db=None):
    """Simulated RSSI in dBm at true distance ``dist_m`` (``eq:pathloss``).

    Parameters
    ----------
    dist_m : array_like, shape (...)
        True distances, > 0.
    rng : numpy.random.Generator
    model : RangingModel
    sigma_r_db : array_like, optional
        Noise standard deviation per link (broadcast to ``dist_m``); drawn
        U(σ_r_min, σ_r_max) per link when omitted.

    Returns
    -------
    rssi_dbm : ndarray, shape (...)
    """
    mean = mean_rssi_dbm(dist_m, model)
    if sigma_r_db is None:
        sigma_r_db = sample_sigma_r(mean.shape, rng, model)
    else:
        sigma_r_db = _sigma_r_to(as_float_array(sigma_r_db, "rssi_dbm", "sigma_r_db",
                                                nonneg=True), mean.shape, "rssi_dbm")
    return mean + np.broadcast_to(sigma_r_db, mean.shape) * rng.standard_normal(mean.shape)


def _sigma_r_to(s, shape, func):
    try:
        return np.broadcast_to(s, shape)
    except ValueError:
        raise bad_param(func, "sigma_r_db", f"broadcastable to the distances' shape {shape}",
                        f"shape {s.shape}") from None


def range_from_rssi(rssi, model: RangingModel = DEFAULT_RANGING):
    """Invert the mean path loss: ``d° = d0 · b^((P_r(d0) - RSSI) / (10 n_p))`` in m.

    Parameters
    ----------
    rssi : array_like, shape (...)
        RSSI in dBm.

    Returns
    -------
    range_m : ndarray, shape (...)
    """
    func = "range_from_rssi"
    _check_model(model, func)
    p = as_float_array(rssi, func, "rssi")
    return model.d0_m * np.exp((model.p0_dbm - p) * model.kappa)


def measure_range(true_dist_m, rng: np.random.Generator, model: RangingModel = DEFAULT_RANGING,
                  *, sigma_r_db=None, threads: int | None = None):
    """Measured RSSI range d° for true distances (path loss, noise, inversion).

    Equal to ``range_from_rssi(rssi_dbm(d))`` (tested), computed as ``d · exp(-κ X)`` so that
    ``d = 0`` (an anchor on top of the target) gives ``0`` instead of a log of zero.

    Parameters
    ----------
    true_dist_m : array_like, shape (...)
        True distances in m, >= 0.
    rng : numpy.random.Generator
    model : RangingModel
    sigma_r_db : array_like, optional
        σ_r per link; drawn U(σ_r_min, σ_r_max) per link and call when omitted.
    threads : int, optional
        Threads of the arithmetic after the draws on a large input (default
        ``TRUSTLOC_THREADS`` or every core). The draws come from ``rng`` in one sequence
        (σ_r of every link, then its noise), so the result does not depend on it.

    Returns
    -------
    range_m : ndarray, shape (...)
        Always >= 0.
    """
    func = "measure_range"
    _check_model(model, func)
    d = as_float_array(true_dist_m, func, "true_dist_m", nonneg=True)
    drawn = sigma_r_db is None
    if drawn:
        # σ_r = a + (b - a) u from the same doubles Generator.uniform(a, b) draws
        sigma = np.empty(d.shape)
        rng.random(out=sigma)
    else:
        sigma = np.array(_sigma_r_to(as_float_array(sigma_r_db, func, "sigma_r_db",
                                                    nonneg=True), d.shape, func), float)
    out = np.empty(d.shape)
    rng.standard_normal(out=out)
    lo, width = model.sigma_r_min_db, model.sigma_r_max_db - model.sigma_r_min_db
    neg_kappa = -model.kappa
    dv, sv, ov = d.reshape(-1), sigma.reshape(-1), out.reshape(-1)

    def blocks(a, b):
        # in place, one cache-sized block at a time: X = σ_r z, then eq:pathloss inverted,
        # d° = d0 b^((P0 - P0 + 10 n_p log_b(d/d0) - X)/(10 n_p)) = d e^{-κX}
        for i in range(a * _BLOCK, min(b * _BLOCK, ov.size), _BLOCK):
            j = min(i + _BLOCK, ov.size)
            if drawn:
                np.multiply(sv[i:j], width, out=sv[i:j])
                np.add(sv[i:j], lo, out=sv[i:j])
            np.multiply(sv[i:j], ov[i:j], out=ov[i:j])
            np.multiply(ov[i:j], neg_kappa, out=ov[i:j])
            np.exp(ov[i:j], out=ov[i:j])
            np.multiply(dv[i:j], ov[i:j], out=ov[i:j])

    run_rows(blocks, (), -(-ov.size // _BLOCK), threads, func, min_work=4)
    return out if out.ndim else out[()]


#: elements per block of :func:`measure_range`'s in-place arithmetic (L2-sized)
_BLOCK = 32_768


def _mean_exp_c_sigma2(c, a, b):
    """``E[exp(c σ²)]`` for σ ~ U(a, b), c >= 0 (closed form with erfi)."""
    c = np.asarray(c, dtype=float)
    if b - a <= 1e-12 * max(b, 1.0):
        return np.exp(c * a * a)
    sc = np.sqrt(np.maximum(c, 1e-300))
    val = np.sqrt(np.pi) / (2.0 * sc) * (special.erfi(sc * b) - special.erfi(sc * a)) / (b - a)
    return np.where(c > 0, val, 1.0)


def lognormal_factor_moments(model: RangingModel = DEFAULT_RANGING):
    """First two moments of the range factor ``L = d°/d = exp(-κX)``.

    With X | σ_r ~ N(0, σ_r²) and σ_r ~ U(a, b): ``E[L] = E[exp(κ²σ_r²/2)]`` and
    ``E[L²] = E[exp(2κ²σ_r²)]``, each ``(1/(b-a)) ∫_a^b exp(cσ²) dσ = √π (erfi(√c b) -
    erfi(√c a)) / (2√c (b-a))``.

    Returns
    -------
    mean, second_moment : float
    """
    _check_model(model, "lognormal_factor_moments")
    k2 = model.kappa ** 2
    a, b = model.sigma_r_min_db, model.sigma_r_max_db
    return float(_mean_exp_c_sigma2(0.5 * k2, a, b)), float(_mean_exp_c_sigma2(2.0 * k2, a, b))


def range_error_moments(dist_m, model: RangingModel = DEFAULT_RANGING):
    """Closed-form mean and standard deviation of the range error ``d° - d`` (m).

    Parameters
    ----------
    dist_m : array_like, shape (...)
        True distances, >= 0.

    Returns
    -------
    mean_m, std_m : ndarray, shape (...)
        ``d (E[L] - 1)`` and ``d sqrt(E[L²] - E[L]²)`` (both linear in d).
    """
    d = as_float_array(dist_m, "range_error_moments", "dist_m", nonneg=True)
    m1, m2 = lognormal_factor_moments(model)
    return d * (m1 - 1.0), d * np.sqrt(max(m2 - m1 * m1, 0.0))

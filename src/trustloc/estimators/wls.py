"""Weighted least squares (WLS) localization, Sec. V-A.

    u = (Aᵀ W A)⁻¹ Aᵀ W b,   W = diag(1/σ_M,n^weight_power)

The printed formula (A Wᵀ A)⁻¹ Aᵀ W b is read as the standard (Aᵀ W A)⁻¹ Aᵀ W b (a typo:
A Wᵀ A is not even conformable). The paper defines W = [1/σ_M,1 … 1/σ_M,n], i.e. the
*inverse standard deviation*, not the inverse variance 1/σ² that the Gauss–Markov theorem
would suggest; we keep the printed choice as the default ``weight_power=1`` and expose
``weight_power=2`` (inverse variance). The solve uses the weighted-centroid frame described
in :mod:`trustloc.estimators.ls`.
"""

from __future__ import annotations

from .. import plugins
from ..config import Config, param
from ..errors import bad_param
from ._frontend import configure, fill_doc, geometry_rtol_param, params_class, prepare, weights
from .ls import _run_linear


@params_class
class WLSParams(Config):
    """Parameters of :func:`wls` (Sec. V-A).

    Attributes
    ----------
    weight_power : float
        W_nn = σ_M,n^(−weight_power). 1 is the paper's printed W = diag(1/σ_M,n);
        2 gives inverse-variance weights.
    %(geometry_rtol)s
    """

    weight_power: float = param(1.0, ge=0.0, reading=True,
                                doc="W = diag(σ_M^-weight_power): 1 as printed, 2 inverse variance")
    geometry_rtol: float = geometry_rtol_param()


@fill_doc
@plugins.builtin("estimator", "wls", params=WLSParams, takes_x0=False, takes_sigma=True,
                 iterative=False)
def wls(anchor_pos_m, range_m, sigma_m, *, mask=None, params: WLSParams | None = None,
        backend: str | None = None, threads: int | None = None):
    """Weighted least-squares position (Sec. V-A).

    Parameters
    ----------
    %(anchor_pos_m)s
    %(range_m)s
    sigma_m : float or array_like, broadcastable to (..., N)
        Per-link modelled distance-error std σ_M,n (metres, > 0), e.g. from
        ``trustloc.models.combined.default_table().lookup``; missing or ≤ 0 raises
        InputError.
    %(mask)s
    params : WLSParams, optional
    %(backend_threads)s

    Returns
    -------
    Estimate
        ``cost`` = Σ W_nn (A u − b)_n².

    Raises
    ------
    %(raises)s
    """
    func = "wls"
    params = configure(func, backend, params, WLSParams)
    if sigma_m is None:
        raise bad_param(func, "sigma_m", "a positive scalar or per-link array (WLS weights "
                        "are 1/sigma_M)", None)
    power = float(params.weight_power)
    # kernels validate σ through the weights, which only works when σ ↦ σ^-p is monotone
    prob = prepare(func, anchor_pos_m, range_m, sigma_m, mask, None,
                   check_values=power == 0.0)
    w = weights(prob.sigma_m, power)
    return _run_linear(func, prob, w, params.geometry_rtol, "wls", threads)

"""Fisher information and Cramér–Rao lower bounds of 3-D range-based localization (Sec. IV, VI).

With ranges ``d°_n ~ N(‖p_k − p_n‖, σ_n²)`` the Fisher information matrix of the target
position is (``eq:fim3D``, generalised to a per-link σ_n)

    I = Σ_n u_n u_nᵀ / σ_n²,        u_n = (p_k − p_n) / ‖p_k − p_n‖,

and the CRLB on the mean squared position error is ``tr(I⁻¹)`` (``eq:CRLB``, ``eq:ivFIM``:
``I⁻¹ = adj(I)/|I|``). Everything is batched over leading axes.

Closed forms (``theorem:crlb``). Because ``tr(I) = Σ 1/σ_n² = N/σ²`` for *any* geometry, the
AM–HM inequality on the eigenvalues gives ``tr(I⁻¹) ≥ 9/tr(I) = 9σ²/N``, with equality exactly
when ``I`` is a multiple of the identity (isotropic anchors, e.g. ± unit axes). The paper's
``6σ²/N`` (``eq:CRLBclosed41``) is therefore a valid lower bound but loose by a factor 1.5:
no geometry reaches it. Both are provided (:func:`crlb_paper_closed_form`,
:func:`crlb_tight`). The appendix's derivation loses the factor where it takes
E{cos²θ} = 1/2 for a uniformly random direction in 3-D; the 3-D value 1/3 gives 9σ²/N.

Singular FIMs (fewer than three independent directions, coplanar/collinear geometry, all
links masked) have an infinite CRLB: :func:`crlb_from_fim` returns ``inf`` where the smallest
eigenvalue is below ``singular_rtol`` times the largest (default 1e-10), never NaN. A link whose
anchor sits on the target (d = 0) has no direction and contributes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import as_float_array, as_mask, check_choice, check_positive, check_type
from .attacks import SEC_VI_C, AttackConfig
from .errors import InputError, bad_param

__all__ = [
    "ATTACK_MODES",
    "AttackBound",
    "crlb",
    "crlb_from_fim",
    "crlb_paper_closed_form",
    "crlb_reduced",
    "crlb_scaled",
    "crlb_tight",
    "crlb_under_attack",
    "falsified_sigma_m",
    "fim",
    "fim_scaled",
    "fim_under_attack",
    "scale_matrix",
    "SCALED_READINGS",
]

#: the attack modes of Sec. VI-A whose Fisher information the paper derives (eq:FIMattack)
ATTACK_MODES = ("jamming", "bias", "manipulation")


def _geometry(func, anchor_pos_m, target_m, mask):
    """Unit vectors u_n = (p_k − p_n)/‖·‖ (0 for d = 0 and for masked-out slots) and mask.

    Masked-out slots may hold anything (NaN padding included); they are ignored.
    """
    a = as_float_array(anchor_pos_m, func, "anchor_pos_m", ndim_min=2, last=3, finite=False)
    t = as_float_array(target_m, func, "target_m", ndim_min=1, last=3)
    try:
        batch = np.broadcast_shapes(a.shape[:-2], t.shape[:-1])
    except ValueError:
        raise InputError(f"The 'target_m' parameter of {func} must broadcast against the "
                         f"batch shape {a.shape[:-2]} of 'anchor_pos_m'. Got shape "
                         f"{t.shape} instead.") from None
    n = a.shape[-2]
    m = np.array(as_mask(mask, batch + (n,), func))
    finite = np.broadcast_to(np.all(np.isfinite(a), axis=-1), batch + (n,))
    if np.any(m & ~finite):
        raise InputError(f"The 'anchor_pos_m' parameter of {func} must be finite where "
                         f"'mask' is True. Got {int(np.sum(m & ~finite))} non-finite "
                         "link(s) instead.")
    a = np.where(finite[..., None], a, 0.0) if not np.all(finite) else a
    diff = np.broadcast_to(t[..., None, :] - a, batch + (n, 3))   # (..., N, 3), p_k − p_n
    dist = np.linalg.norm(diff, axis=-1)
    ok = (dist > 0) & m
    safe = np.where(ok, dist, 1.0)
    u = np.where(ok[..., None], diff / safe[..., None], 0.0)
    return u, m, batch, n


def _inv_var(func, sigma_m, shape, mask, name="sigma_m"):
    """``1/σ²`` broadcast to the links' shape, 0 for masked-out slots (which are not checked)."""
    s = as_float_array(sigma_m, func, name, finite=False)
    try:
        s = np.broadcast_to(s, shape)
    except ValueError:
        raise InputError(f"The {name!r} parameter of {func} must be a scalar or broadcast "
                         f"to the links' shape {shape}. Got shape {s.shape} "
                         "instead.") from None
    bad = (np.isnan(s) | (s <= 0)) & mask
    if np.any(bad):
        raise bad_param(func, name, "> 0 where 'mask' is True (inf allowed: no information)",
                        float(s[bad].flat[0]))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        return np.where(mask, 1.0 / (s * s), 0.0)


def _fim_from_u(u, w):
    # eq:fim3D: I_ij = Σ_n w_n u_n,i u_n,j with w_n = 1/σ_n² (0 for masked links)
    return np.swapaxes(u * w[..., None], -1, -2) @ u


def fim(anchor_pos_m, target_m, sigma_m, mask=None) -> np.ndarray:
    """Fisher information matrix of the target position (``eq:fim3D``).

    Parameters
    ----------
    anchor_pos_m : array_like, shape (..., N, 3)
        Anchor positions (m).
    target_m : array_like, shape (..., 3)
        Target position(s) (m), broadcast against the batch axes of ``anchor_pos_m``.
    sigma_m : float or array_like, shape (..., N)
        Distance-error standard deviation σ_M (m) of each link, > 0 (``inf``: a link with no
        information).
    mask : array_like of bool, shape (..., N), optional
        Links that exist (default all).

    Returns
    -------
    fim : ndarray, shape (..., 3, 3)
        In 1/m².
    """
    return _fim_checked("fim", anchor_pos_m, target_m, sigma_m, mask)


def _fim_checked(func, anchor_pos_m, target_m, sigma_m, mask):
    u, m, batch, n = _geometry(func, anchor_pos_m, target_m, mask)
    return _fim_from_u(u, _inv_var(func, sigma_m, batch + (n,), m))


def crlb_from_fim(fim_m2inv, *, singular_rtol: float = 1e-10) -> np.ndarray:
    """``tr(I⁻¹)`` (m²) of a batch of FIMs (``eq:CRLB``, ``eq:ivFIM``).

    Computed from the eigenvalues (``Σ 1/λ_i``, numerically the same as ``tr adj(I)/|I|``);
    ``inf`` where ``λ_min <= singular_rtol · λ_max`` or the matrix is zero.

    Parameters
    ----------
    fim_m2inv : array_like, shape (..., 3, 3)
        Symmetric positive semi-definite matrices.
    singular_rtol : float
        Relative eigenvalue threshold below which the FIM counts as singular.

    Returns
    -------
    crlb_m2 : ndarray, shape (...)
    """
    func = "crlb_from_fim"
    f = as_float_array(fim_m2inv, func, "fim_m2inv", ndim_min=2, last=3)
    if f.shape[-2] != 3:
        raise bad_param(func, "fim_m2inv", "an array of shape (..., 3, 3)", f.shape)
    check_positive(singular_rtol, func, "singular_rtol")
    lam = np.linalg.eigvalsh(0.5 * (f + np.swapaxes(f, -1, -2)))
    lmax = lam[..., -1]
    ok = (lmax > 0) & (lam[..., 0] > singular_rtol * lmax)
    safe = np.where(ok[..., None], lam, 1.0)
    return np.where(ok, np.sum(1.0 / safe, axis=-1), np.inf)


def crlb(anchor_pos_m, target_m, sigma_m, mask=None, *, singular_rtol: float = 1e-10):
    """CRLB ``tr(I⁻¹)`` on the mean squared 3-D position error (m²), see :func:`fim`.

    Returns
    -------
    crlb_m2 : ndarray, shape (...)
        ``inf`` for singular geometry (never NaN).

    Notes
    -----
    Extreme σ (weights 1/σ² beyond 1e±150, e.g. σ = 1e-200 m, whose square underflows) are
    handled by the homogeneity of the bound, ``CRLB(σ) = σ_ref² CRLB(σ/σ_ref)`` with σ_ref
    the smallest σ of each problem: the result is the bound to within rounding, 0 or ``inf``
    only where it is beyond the float range (``tests/test_robustness.py``). A limit: links
    whose σ is more than ~1e75 times the smallest one of their problem carry weights below
    the float range relative to it and count as no information (the bound can then be
    ``inf`` where a wider float would give a finite value).
    """
    func = "crlb"
    u, m, batch, n = _geometry(func, anchor_pos_m, target_m, mask)
    w = _inv_var(func, sigma_m, batch + (n,), m)
    wu = w[m]
    if wu.size == 0 or (np.all(np.isfinite(wu)) and wu.max() < 1e150
                        and wu[wu > 0].min(initial=1.0) > 1e-150):
        return crlb_from_fim(_fim_from_u(u, w), singular_rtol=singular_rtol)
    s = np.broadcast_to(as_float_array(sigma_m, func, "sigma_m", finite=False), m.shape)
    s_ref = np.min(np.where(m, s, np.inf), axis=-1)                   # (...)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        ratio = np.where(m & np.isfinite(s_ref)[..., None],
                         s_ref[..., None] / np.where(m, s, 1.0), 0.0)
        c = crlb_from_fim(_fim_from_u(u, ratio * ratio), singular_rtol=singular_rtol)
        out = np.where(np.isfinite(c) & np.isfinite(s_ref), s_ref * s_ref * c, np.inf)
    return out


def _closed_form_args(func, sigma_m, n):
    s = as_float_array(sigma_m, func, "sigma_m", nonneg=True)
    nn = as_float_array(n, func, "n")
    if np.any(nn <= 0):
        raise bad_param(func, "n", "> 0", float(np.min(nn)))
    return s, nn


def crlb_paper_closed_form(sigma_m, n):
    """The paper's closed form ``6σ_M²/N`` (m², ``theorem:crlb``, ``eq:CRLBclosed41``).

    A valid lower bound for every geometry, but loose by a factor 1.5: the attainable bound is
    :func:`crlb_tight` (``9σ²/N``), see the module docstring.
    """
    s, nn = _closed_form_args("crlb_paper_closed_form", sigma_m, n)
    return 6.0 * s * s / nn


def crlb_tight(sigma_m, n):
    """``9σ_M²/N`` (m²): the AM–HM bound ``tr(I⁻¹) >= 9/tr(I)``, tight for isotropic anchors.

    Holds for every geometry of N links with the same σ (``tr I = N/σ²``); equality iff
    ``I ∝ identity``. 1.5 times the paper's ``6σ²/N``.
    """
    s, nn = _closed_form_args("crlb_tight", sigma_m, n)
    return 9.0 * s * s / nn


# ------------------------------------------------------------------------------------------
# non-uniform altitude spread (Sec. IV-C)
# ------------------------------------------------------------------------------------------
def scale_matrix(r_z_m, d_max_m: float = 50.0) -> np.ndarray:
    """Scale matrix S of ``eq:scalemat``.

    ``s = √(2(d_max² − R_z²))/(2R_z) = R_x/R_z`` and ``S = v vᵀ`` with ``v = [1, 1, s]``, so
    ``I_s = I ∘ S = D I D`` with ``D = diag(1, 1, s)`` and
    ``tr(I_s⁻¹) = [I⁻¹]_xx + [I⁻¹]_yy + [I⁻¹]_zz / s²``. ``s = 1`` at the isotropic
    ``R_z = d_max/√3``; ``s > 1`` (the paper's constraint ``R_z <= R_x``) below it, ``s < 1``
    above.

    Parameters
    ----------
    r_z_m : float or array_like, shape (...)
        Altitude range R_z (m), ``0 < R_z < d_max``.
    d_max_m : float
        Maximum anchor distance (m).

    Returns
    -------
    S : ndarray, shape (..., 3, 3)
    """
    func = "scale_matrix"
    check_positive(d_max_m, func, "d_max_m")
    rz = as_float_array(r_z_m, func, "r_z_m")
    if np.any(rz <= 0) or np.any(rz >= d_max_m):
        raise bad_param(func, "r_z_m", f"in (0, d_max_m={d_max_m})",
                        float(rz.flat[np.argmax((rz <= 0) | (rz >= d_max_m))]))
    # eq:scalemat
    s = np.sqrt(2.0 * (d_max_m**2 - rz**2)) / (2.0 * rz)
    v = np.stack([np.ones_like(s), np.ones_like(s), s], axis=-1)
    return v[..., :, None] * v[..., None, :]


#: readings of the scaled FIM of Sec. IV-C
SCALED_READINGS = ("printed", "stretched")


def fim_scaled(anchor_pos_m, target_m, sigma_m, r_z_m, d_max_m: float = 50.0, mask=None, *,
               reading: str = "printed"):
    """Scaled FIM of Sec. IV-C, shape (..., 3, 3).

    Parameters
    ----------
    anchor_pos_m, target_m, sigma_m, mask
        As for :func:`fim`.
    r_z_m : float or array_like
        Altitude range R_z (m), broadcast against the batch axes.
    d_max_m : float
        Maximum anchor distance (m).
    reading : {"printed", "stretched"}
        ``"printed"`` (default): ``I_s = I ∘ S`` with S of ``eq:scalemat`` as printed —
        only the numerators of ``eq:fim3D`` that contain z-differences are scaled (by s
        and s²). This bound can fall below 9σ²/N, the floor every geometry of N links obeys
        (tr(I⁻¹) >= 9/tr(I)), so it cannot equal the spherical benchmark it is meant to
        match: a paper inconsistency. ``"stretched"``: s is applied to the altitude
        differences *everywhere* they enter ``eq:fim3D`` ("where this feature is
        involved", Sec. IV-C), including inside d²_kn — the FIM of the geometry stretched
        to (x, y, s z).
    """
    func = "fim_scaled"
    if reading not in SCALED_READINGS:
        raise bad_param(func, "reading", f"one of {SCALED_READINGS}", repr(reading))
    S = scale_matrix(r_z_m, d_max_m)
    if reading == "printed":
        f = _fim_checked(func, anchor_pos_m, target_m, sigma_m, mask)
        try:
            np.broadcast_shapes(S.shape[:-2], f.shape[:-2])
        except ValueError:
            raise bad_param(func, "r_z_m", f"a scalar or an array broadcastable against "
                            f"the batch shape {f.shape[:-2]}",
                            f"shape {S.shape[:-2]}") from None
        return f * S
    a = as_float_array(anchor_pos_m, func, "anchor_pos_m", ndim_min=2, last=3)
    t = as_float_array(target_m, func, "target_m", ndim_min=1, last=3)
    s = np.sqrt(S[..., 2, 2])
    diff = a - t[..., None, :]
    try:
        sz = np.broadcast_to(s[..., None], diff.shape[:-1])
    except ValueError:
        raise bad_param(func, "r_z_m", f"a scalar or an array broadcastable against the "
                        f"batch shape {diff.shape[:-2]}", f"shape {s.shape}") from None
    diff = np.concatenate([diff[..., :2], (diff[..., 2] * sz)[..., None]], axis=-1)
    return _fim_checked(func, diff, np.zeros(3), sigma_m, mask)


def crlb_scaled(anchor_pos_m, target_m, sigma_m, r_z_m, d_max_m: float = 50.0, mask=None, *,
                singular_rtol: float = 1e-10, reading: str = "printed"):
    """``tr(I_s⁻¹)`` (m²) of the scaled FIM (:func:`fim_scaled`, ``reading``); ``inf``
    where singular."""
    return crlb_from_fim(fim_scaled(anchor_pos_m, target_m, sigma_m, r_z_m, d_max_m, mask,
                                    reading=reading), singular_rtol=singular_rtol)


# ------------------------------------------------------------------------------------------
# bounds under attack (Sec. VI-C) and with detection (Sec. VI-D)
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AttackBound:
    """CRLB-1 and CRLB-2 of an attack mode (m², shape of the batch).

    Attributes
    ----------
    crlb1_m2 : ndarray
        CRLB-1, the bound without falsified information (reading ``crlb1_reading``).
    crlb2_m2 : ndarray
        CRLB-2, the bound of an estimator without detection (mixture FIM
        ``eq:fimofattk``, plus ``bias2_m2`` for the bias mode).
    bias2_m2 : ndarray
        The bias term added for the bias mode (zeros for the others).
    """

    crlb1_m2: np.ndarray
    crlb2_m2: np.ndarray
    bias2_m2: np.ndarray


def falsified_sigma_m(mode: str, sigma_m, params: AttackConfig = SEC_VI_C, *,
                      variance_reading: str = "power"):
    """σ'_M (m) of a falsified link (the second term of ``eq:fasifiedPDF``).

    Jamming and manipulation add zero-mean errors whose variance is the attack parameter
    A_t (σ̃_J² = 8 or σ̃_M² = 400); the bias mode keeps σ (its effect is a bias).

    * ``variance_reading="power"`` (default): ``σ'² = σ² + A_t`` — the attack's power is
      added to the link's distance-error variance as a whole.
    * ``"los"``: ``σ'² = σ² + A_t/3`` — A_t is a 3-D position-error power (like σ_p²,
      spread over three axes as ``p̃ ~ N(0, A_t/3 I3)``), of which one third lies on the line
      of sight.
    """
    func = "falsified_sigma_m"
    check_choice(mode, ATTACK_MODES, func, "mode")
    check_choice(variance_reading, ("power", "los"), func, "variance_reading")
    _check_attack_params(func, params)
    s = as_float_array(sigma_m, func, "sigma_m", finite=False)
    if mode == "bias":
        return s
    a = params.sigma_j2 if mode == "jamming" else params.sigma_m2
    if variance_reading == "los":
        a = a / 3.0
    return np.sqrt(s * s + a)


def _check_attack_params(func, params):
    check_type(params, AttackConfig, func, "params", "an AttackConfig (trustloc.attacks)")


def _p_a(func, p_a, batch=None):
    p = as_float_array(p_a, func, "p_a")
    if np.any(p < 0) or np.any(p > 1):
        raise bad_param(func, "p_a", "in [0, 1]", float(p.flat[np.argmax((p < 0) | (p > 1))]))
    if batch is not None:
        try:
            np.broadcast_shapes(p.shape, batch)
        except ValueError:
            raise bad_param(func, "p_a", f"a scalar or an array broadcastable against the "
                            f"batch shape {batch} of 'anchor_pos_m'/'target_m' (e.g. "
                            f"p_a[:, None] for a sweep)", f"shape {p.shape}") from None
    return p


def fim_under_attack(anchor_pos_m, target_m, sigma_m, p_a, *, mode: str = "manipulation",
                     params: AttackConfig = SEC_VI_C, sigma_falsified_m=None,
                     mask=None, variance_reading: str = "power"):
    """Mixture FIM ``Ĩ = (1 − p_a) I + p_a I′`` (``eq:fimofattk``), shape (..., 3, 3).

    Each link is falsified with probability ``p_a``; ``I`` is the FIM of the links with
    their honest σ_M and ``I′`` the FIM of the same links with the falsified σ'_M
    (:func:`falsified_sigma_m`, or ``sigma_falsified_m`` when given). ``p_a`` (scalar or array)
    broadcasts against the batch axes.
    """
    func = "fim_under_attack"
    check_choice(mode, ATTACK_MODES, func, "mode")
    _check_attack_params(func, params)
    p = _p_a(func, p_a)
    f_honest = _fim_checked(func, anchor_pos_m, target_m, sigma_m, mask)
    p = _p_a(func, p, f_honest.shape[:-2])
    sf = (falsified_sigma_m(mode, sigma_m, params, variance_reading=variance_reading)
          if sigma_falsified_m is None else sigma_falsified_m)
    f_false = _fim_checked(func, anchor_pos_m, target_m, sf, mask)
    p = p[..., None, None]
    # eq:fimofattk
    return (1.0 - p) * f_honest + p * f_false


def crlb_under_attack(mode: str, p_a, anchor_pos_m, target_m, sigma_m, *,
                      params: AttackConfig = SEC_VI_C, mask=None,
                      crlb1_reading: str = "attack_free", variance_reading: str = "power",
                      bias_reading: str = "linear") -> AttackBound:
    """CRLB-1 and CRLB-2 under an attack mode (Sec. VI-C, ``fig:crlb_eva``).

    Parameters
    ----------
    mode : {"jamming", "bias", "manipulation"}
    p_a : float or array_like
        Probability that a link's information is falsified, in [0, 1]; broadcast against
        the batch axes (pass ``p_a[:, None]`` with a batch of B geometries for a sweep).
    anchor_pos_m, target_m, sigma_m, mask
        As in :func:`fim`; ``sigma_m`` is the honest σ_M.
    params : trustloc.attacks.AttackConfig
        Read: ``sigma_j2``, ``sigma_m2`` and ``bias_vector_m``; default
        :data:`trustloc.attacks.SEC_VI_C` (σ̃_J² = 8, σ̃_M² = 400, B̃ = [3, 3, 3]).
    crlb1_reading : {"attack_free", "honest_only"}
        CRLB-1, "no falsified information involved". ``"attack_free"`` (default): every link
        honest, ``tr(I⁻¹)``, which is then a lower bound of CRLB-2 as the paper's "lower /
        upper bound case" wording requires. ``"honest_only"``: the falsified links are
        discarded, ``tr(((1 − p_a) I)⁻¹)`` — the bound of a perfect detector
        (``eq:atkeffectivesness2`` with P_d = 1, P_f = 0); for the zero-mean modes it
        *exceeds* CRLB-2, because the mixture FIM still counts the noisy links as
        information.
    variance_reading : {"power", "los"}
        See :func:`falsified_sigma_m`.
    bias_reading : {"linear", "estimator"}
        Bias term of the bias mode. ``"linear"`` (default; the paper: "the sum of CRLB-1
        and a linearly varied bias"): ``p_a · mean_n (B̃ · u_n)²``, the mean squared
        projection of the bias on the lines of sight weighted by the falsification
        probability (``p_a ‖B̃‖²/3`` for isotropic anchors). ``"estimator"``: the squared
        bias ``‖δ‖²`` of the linearised efficient estimator, ``δ = p_a Ĩ⁻¹ I B̃`` (= ``p_a B̃``),
        quadratic in ``p_a``.

    Returns
    -------
    AttackBound
        For jamming/manipulation ``crlb2 = tr(Ĩ⁻¹)``; for bias (σ unchanged, Ĩ = I)
        ``crlb2 = tr(Ĩ⁻¹) + bias2``, which equals CRLB-1 + bias2 under the default
        ``crlb1_reading``.
    """
    func = "crlb_under_attack"
    check_choice(mode, ATTACK_MODES, func, "mode")
    check_choice(crlb1_reading, ("attack_free", "honest_only"), func, "crlb1_reading")
    check_choice(bias_reading, ("linear", "estimator"), func, "bias_reading")
    _check_attack_params(func, params)
    p = _p_a(func, p_a)
    u, m, batch, n = _geometry(func, anchor_pos_m, target_m, mask)
    _p_a(func, p, batch)
    f_honest = _fim_from_u(u, _inv_var(func, sigma_m, batch + (n,), m))
    sf = falsified_sigma_m(mode, sigma_m, params, variance_reading=variance_reading)
    wf = _inv_var(func, sf, batch + (n,), m)
    f_false = _fim_from_u(u, wf)
    pp = p[..., None, None]
    f_mix = (1.0 - pp) * f_honest + pp * f_false             # eq:fimofattk
    if crlb1_reading == "attack_free":
        c1 = crlb_from_fim(f_honest)
    else:
        c1 = crlb_from_fim((1.0 - pp) * f_honest)
    c2 = crlb_from_fim(f_mix)
    bias2 = np.zeros(np.broadcast_shapes(p.shape, batch))
    if mode == "bias":
        b = params.bias_vector_m
        if bias_reading == "linear":
            proj2 = np.einsum("...ni,i->...n", u, b) ** 2
            n_links = np.maximum(np.sum(m, axis=-1), 1)
            bias2 = p * (np.sum(proj2 * m, axis=-1) / n_links)
        else:
            g = np.einsum("...ij,j->...i", f_honest, b)      # I B̃
            lam_ok = np.isfinite(crlb_from_fim(f_mix))
            safe = np.where(lam_ok[..., None, None], f_mix, np.eye(3))
            delta = p[..., None] * np.linalg.solve(safe, np.broadcast_to(
                g, safe.shape[:-1])[..., None])[..., 0]
            bias2 = np.where(lam_ok, np.sum(delta * delta, axis=-1), np.inf)
        c2 = c2 + bias2
    return AttackBound(np.asarray(c1), np.asarray(c2), np.asarray(bias2))


def crlb_reduced(sigma_m, n, p_a, p_d, p_f, *, closed_form: str = "tight"):
    """Lower bound with detection, ``CRLB(N(1 − p_a P_d − P_f))`` (``eq:atkeffectivesness2``).

    The links left after a detector removes the detected falsified ones (a fraction
    ``p_a P_d``) and the false alarms (``P_f``).

    Parameters
    ----------
    sigma_m : float or array_like
        σ_M of the remaining links (m).
    n : float or array_like
        Number of links N before detection.
    p_a, p_d, p_f : float or array_like, each in [0, 1]
        Falsification probability, detection rate and false-alarm rate.
    closed_form : {"tight", "paper"}
        ``9σ²/N_eff`` (default, attainable) or the paper's ``6σ²/N_eff``.

    Returns
    -------
    crlb_m2 : ndarray
        ``inf`` where fewer than 3 effective links remain (the FIM is singular).
    """
    func = "crlb_reduced"
    check_choice(closed_form, ("tight", "paper"), func, "closed_form")
    vals = []
    for name, v in (("p_a", p_a), ("p_d", p_d), ("p_f", p_f)):
        a = as_float_array(v, func, name)
        if np.any(a < 0) or np.any(a > 1):
            raise bad_param(func, name, "in [0, 1]", float(a.flat[np.argmax((a < 0) | (a > 1))]))
        vals.append(a)
    s, nn = _closed_form_args(func, sigma_m, n)
    n_eff = nn * (1.0 - vals[0] * vals[1] - vals[2])
    k = 9.0 if closed_form == "tight" else 6.0
    ok = n_eff >= 3.0
    return np.where(ok, k * s * s / np.where(ok, n_eff, 1.0), np.inf)

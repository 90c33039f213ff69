"""Falsified-data attacks on cooperative localization (Sec. VI-A of the paper).

An attack has a *mode* (what a malicious anchor lies about) and a *strategy* (when and whom it
attacks). Modes, with p° the broadcast position, d° the measured range and σ_p the broadcast
position-error level of anchor u_n:

* ``jamming``      [p° + p̃, (d° + d̃)⁺, σ_p + σ̃_J],  p̃ ~ N(0, σ̃_J²/3 I3), d̃ ~ U(0, σ̃_J²)
* ``bias``         [p° + B̃, d°, σ_p]                  (one bias vector shared by all attackers)
* ``manipulation`` [p° + p̃, d°, 1/σ̃_M]               (a large position error claimed precise)

Strategies (``tab:setup2``: r_a = 0.7):

* ``random``       every malicious anchor falsifies each time step's message independently
                   with probability r_a ("global random attack");
* ``coordinated``  all malicious anchors of a run attack in the same time frames: each frame of
                   ``frame_steps`` steps is "on" with probability r_a (one draw per run and
                   frame, shared by every malicious anchor), so the falsified links come and
                   go together ("global coordinated attack");
* ``stalking``     the malicious anchors follow one victim (the simulation moves them) and
                   keep attacking it; the per-step draws are those of ``random``.

Malicious uploaders in reputation propagation falsify the reputations they upload
(:func:`falsify_reputations`).

The functions are batched: leading axes are independent runs, every random draw takes an
explicit ``numpy.random.Generator``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import as_float_array, check_choice, check_in_range, check_positive
from .config import Config, param
from .errors import ConfigError, InputError, bad_param
from .plugins import NameChoices, builtin, registry
from .types import Links

STRATEGIES = ("random", "coordinated", "stalking")
BIAS_READINGS = ("per_axis", "norm")
MANIPULATION_READINGS = ("zero_mean", "zero_mean_printed_width", "printed")
MANIPULATION_HOLDS = ("per_step", "per_frame")
JAMMING_READINGS = ("printed", "zero_mean")
REPUTATION_LIES = ("invert", "all_zero", "all_one")


# the built-in modes of Sec. VI-A, each registered where it is defined; ``falsify`` gets
# copies it may return, ``falsify_ranges`` (jamming only) the ranges each receiver measures
@builtin("attack", "none")
class _NoAttack:
    """No falsification (``mode="none"``)."""

    def falsify(self, config, pos, range_m, sig, act, rng, *, offsets_m=None):
        return pos, range_m, sig


@builtin("attack", "jamming")
class _Jamming:
    """Jamming: p° + p̃, p̃ ~ N(0, σ̃_J²/3 I3); d° + d̃ clipped at 0; σ_p + σ̃_J."""

    def falsify(self, config, pos, range_m, sig, act, rng, *, offsets_m=None):
        p_t = rng.normal(0.0, math.sqrt(config.sigma_j2 / 3.0), size=pos.shape)
        pos = np.where(act[..., None], pos + p_t, pos)
        if range_m is None:
            # the range offsets are drawn (and dropped) all the same: the random stream
            # does not depend on whether the ranges are falsified here or per receiver
            jamming_range_offsets(config, act.shape, rng)
        else:
            range_m = self.falsify_ranges(config, range_m, act, rng)
        return pos, range_m, np.where(act, sig + math.sqrt(config.sigma_j2), sig)

    def falsify_ranges(self, config, range_m, active, rng):
        d_t = jamming_range_offsets(config, np.shape(range_m), rng)
        return np.where(active, np.maximum(range_m + d_t, 0.0), range_m)


@builtin("attack", "bias")
class _Bias:
    """Bias: p° + b (``bias_vector_m``)."""

    def falsify(self, config, pos, range_m, sig, act, rng, *, offsets_m=None):
        return np.where(act[..., None], pos + config.bias_vector_m, pos), range_m, sig


@builtin("attack", "manipulation")
class _Manipulation:
    """Manipulation: p° + p̃ (``manipulation_reading``), claiming ``claimed_sigma_m``."""

    def falsify(self, config, pos, range_m, sig, act, rng, *, offsets_m=None):
        off = (manipulation_offsets(config, pos.shape, rng) if offsets_m is None
               else np.broadcast_to(np.asarray(offsets_m, dtype=float), pos.shape))
        return (np.where(act[..., None], pos + off, pos), range_m,
                np.where(act, config.claimed_sigma_m, sig))


@dataclass(frozen=True)
class AttackConfig(Config):
    """Parameters of one attack (defaults: ``tab:setup2`` and Sec. VI-A).

    The one attack-parameter type of the package: the simulations (:mod:`trustloc.sim`) and
    the bounds under attack (:mod:`trustloc.bounds`) both take it. The paper uses two sets of
    values, both named here so that no experiment relies on the defaults: :data:`TAB_SETUP2`
    (σ̃_M² = 600, B̃ = 6) and :data:`SEC_VI_C` (σ̃_M² = 400, B̃ = [3, 3, 3]).

    Attributes
    ----------
    mode : {"none", "jamming", "bias", "manipulation"} or a plug-in's mode
        A mode registered with :func:`trustloc.plugins.register_attack` falsifies through
        its own ``falsify`` (and ``falsify_ranges``); the strategies apply unchanged.
    strategy : {"random", "coordinated", "stalking"}
    rate : float
        Attack rate r_a in [0, 1]: probability that a malicious anchor falsifies a given time
        step's message (``random``/``stalking``) or that a time frame is attacked
        (``coordinated``). ``tab:setup2``: 0.7.
    bias_m : float
        Position bias B̃ (m). ``tab:setup2``: 6 (Sec. VI-C uses [3, 3, 3]).
    bias_reading : {"per_axis", "norm"}
        How the scalar B̃ becomes a vector: ``"per_axis"`` (default) B̃ = [b, b, b] — the form
        of Sec. VI-C's [3, 3, 3]; ``"norm"`` B̃ = b (1, 1, 1)/√3, i.e. ‖B̃‖ = b.
    sigma_j2 : float
        Jamming power σ̃_J² (m², Sec. VI-C: 8).
    sigma_m2 : float
        Manipulation index σ̃_M² (m², ``tab:setup2``: 600).
    manipulation_reading : {"zero_mean", "zero_mean_printed_width", "printed"}
        Draw of the manipulation offset p̃ per axis. The printed p̃ ~ U(0, σ̃_M²/3) has mean
        σ̃_M²/6 (100 m at 600), contradicting the text's "unbiased" (Sec. VI-C).
        ``"zero_mean"`` (default): U(−σ̃_M, σ̃_M), zero mean with per-axis variance σ̃_M²/3,
        i.e. the second argument read as a power as in N(0, σ²/3) elsewhere in the paper (total
        power σ̃_M²); ``"zero_mean_printed_width"``: U(−σ̃_M²/6, σ̃_M²/6), the printed interval
        centred; ``"printed"``: U(0, σ̃_M²/3) literally.
    frame_steps : int
        Length of a coordinated attack frame in time steps (``coordinated`` only; also the
        hold length of ``manipulation_hold="per_frame"``). The paper gives no value;
        default 10 (1 s at the security simulation's Δt = 0.1 s).
    manipulation_hold : {"per_step", "per_frame"}
        Whether each attacker's manipulation offset p̃ is redrawn every time step
        (``"per_step"``, default) or drawn once per frame of ``frame_steps`` steps and held
        (``"per_frame"``: a manipulated position that stays put for a frame, as a hijacked
        UAV reporting a consistent fake position would). Sec. VI-A does not say.
    jamming_reading : {"printed", "zero_mean"}
        Law of the jamming range offset d̃. ``"printed"`` (default): d̃ ~ U(0, σ̃_J²) as
        printed in Sec. VI-A, mean σ̃_J²/2 (4 m at σ̃_J² = 8) — it lengthens every jammed
        range, acting as a bias, while the bound of Sec. VI-C treats jamming as unbiased.
        ``"zero_mean"``: U(−σ̃_J²/2, σ̃_J²/2), the same variance σ̃_J⁴/12 with zero mean.
    """

    mode: str = param("bias", choices=NameChoices("attack"),
                      doc="attack mode (a plug-in's registered mode too)")
    strategy: str = param("random", choices=STRATEGIES, doc="attack strategy")
    rate: float = param(0.7, ge=0.0, le=1.0,
                        doc="attack rate r_a: probability a malicious anchor falsifies a step")
    bias_m: float = param(6.0, ge=0.0, unit="m", doc="position bias B̃")
    bias_reading: str = param("per_axis", choices=BIAS_READINGS, reading=True,
                              doc="scalar B̃ as [b, b, b] (per_axis) or with norm b")
    sigma_j2: float = param(8.0, ge=0.0, unit="m²", doc="jamming power σ̃_J²")
    sigma_m2: float = param(600.0, gt=0.0, unit="m²", doc="manipulation index σ̃_M²")
    manipulation_reading: str = param("zero_mean", choices=MANIPULATION_READINGS, reading=True,
                                      doc="draw of the manipulation offset p̃ per axis")
    frame_steps: int = param(10, gt=0, reading=True,
                             doc="length of a coordinated attack frame in time steps")
    manipulation_hold: str = param("per_step", choices=MANIPULATION_HOLDS, reading=True,
                                   doc="manipulation offset p̃ redrawn per step or held "
                                       "for a frame of frame_steps steps")
    jamming_reading: str = param("printed", choices=JAMMING_READINGS, reading=True,
                                 doc="jamming range offset d̃: U(0, σ̃_J²) as printed, or "
                                     "zero-mean with the same variance")

    @property
    def bias_vector_m(self) -> np.ndarray:
        """The bias B̃ as a vector, shape (3,), m."""
        if self.bias_reading == "per_axis":
            return np.full(3, float(self.bias_m))
        return np.full(3, float(self.bias_m) / math.sqrt(3.0))

    @property
    def claimed_sigma_m(self) -> float:
        """The position-error level a manipulating anchor claims, 1/σ̃_M (m)."""
        return 1.0 / math.sqrt(self.sigma_m2)


#: The attack parameters of the security simulation (``tab:setup2``, Sec. VII): r_a = 0.7,
#: σ̃_J² = 8, σ̃_M² = 600, B̃ = 6 per axis. Experiments on that scenario start from it.
TAB_SETUP2 = AttackConfig(mode="bias", strategy="random", rate=0.7, sigma_j2=8.0,
                          sigma_m2=600.0, bias_m=6.0, bias_reading="per_axis")

#: The attack parameters of the bound analysis (Sec. VI-C, ``fig:crlb_eva``): σ̃_J² = 8,
#: σ̃_M² = 400, B̃ = [3, 3, 3]. The bounds read only ``sigma_j2``, ``sigma_m2`` and
#: :attr:`AttackConfig.bias_vector_m` (p_a, not the rate, sets how often a link lies).
SEC_VI_C = AttackConfig(mode="bias", strategy="random", rate=0.7, sigma_j2=8.0,
                        sigma_m2=400.0, bias_m=3.0, bias_reading="per_axis")


def falsified_link_rate(malicious_share: float, rate: float) -> float:
    """The paper's p_a read as the expected fraction of falsified links.

    p_a = (share of malicious anchors among the links) x (attack rate r_a); e.g. 33 of 100
    anchors at r_a = 0.7 give p_a ≈ 0.23.
    """
    check_in_range(malicious_share, 0.0, 1.0, "falsified_link_rate", "malicious_share")
    check_in_range(rate, 0.0, 1.0, "falsified_link_rate", "rate")
    return float(malicious_share) * float(rate)


def attack_schedule(config: AttackConfig, malicious, n_steps: int,
                    rng: np.random.Generator) -> np.ndarray:
    """Which anchors falsify their message at which time step.

    Parameters
    ----------
    config : AttackConfig
    malicious : (B, n_ids) bool
        Malicious anchors of each run.
    n_steps : int
        Number of time steps T.
    rng : numpy.random.Generator

    Returns
    -------
    active : (T, B, n_ids) bool
        True where anchor ``n`` of run ``b`` sends falsified data at step ``t``. All False for
        mode ``"none"`` or rate 0. ``coordinated``: within a run every malicious anchor is
        active in exactly the same steps (frames of ``config.frame_steps`` steps, each on with
        probability ``config.rate``).
    """
    f = "attack_schedule"
    mal = np.asarray(malicious)
    if mal.ndim != 2 or mal.dtype != bool:
        raise bad_param(f, "malicious", "a (B, n_ids) boolean array",
                        f"an array of shape {mal.shape} and dtype {mal.dtype}")
    check_positive(n_steps, f, "n_steps", integer=True)
    B, n_ids = mal.shape
    if config.mode == "none" or config.rate == 0.0:
        # consume nothing: the no-attack run shares every other draw with the attacked runs
        return np.zeros((n_steps, B, n_ids), dtype=bool)
    if config.strategy == "coordinated":
        n_frames = -(-n_steps // config.frame_steps)
        on = rng.random((n_frames, B)) < config.rate
        on_t = np.repeat(on, config.frame_steps, axis=0)[:n_steps]
        return on_t[:, :, None] & mal[None]
    # random and stalking: independent per anchor and step
    return (rng.random((n_steps, B, n_ids)) < config.rate) & mal[None]


def falsify(config: AttackConfig, anchor_pos_m, range_m, sigma_p_m, active,
            rng: np.random.Generator, *, offsets_m=None):
    """Falsify messages where ``active`` (broadcast-level, any leading shape).

    Parameters
    ----------
    config : AttackConfig
    anchor_pos_m : (..., 3) broadcast positions p° (m)
    range_m : (...) measured ranges d° (m), or None (modes that do not touch the range)
    sigma_p_m : (...) broadcast position-error levels σ_p (m)
    active : (...) bool, messages to falsify
    rng : numpy.random.Generator
        Draws are made for every element (then selected with ``active``) so that the random
        stream does not depend on which messages are attacked.
    offsets_m : (..., 3), optional
        Manipulation offsets p̃ to use instead of drawing them (a caller holding offsets
        over a frame, ``manipulation_hold="per_frame"``; see
        :class:`ManipulationOffsets`). Manipulation mode only.

    Returns
    -------
    pos_m : (..., 3), range_m : (...) or None, sigma_p_m : (...)
        New arrays (inputs are not modified).
    """
    f = "falsify"
    pos = as_float_array(anchor_pos_m, f, "anchor_pos_m", ndim_min=1, last=3)
    sig = as_float_array(sigma_p_m, f, "sigma_p_m", nonneg=True)
    act = np.asarray(active, dtype=bool)
    shape = pos.shape[:-1]
    if act.shape != shape or sig.shape != shape:
        raise InputError(f"The 'active' and 'sigma_p_m' parameters of {f} must have shape "
                         f"{shape} to match 'anchor_pos_m'. Got {act.shape} and {sig.shape} "
                         f"instead.")
    rng_ = None if range_m is None else as_float_array(range_m, f, "range_m")
    if rng_ is not None and rng_.shape != shape:
        raise InputError(f"The 'range_m' parameter of {f} must have shape {shape}. "
                         f"Got {rng_.shape} instead.")
    pos = pos.copy()
    sig = sig.copy()
    rng_ = None if rng_ is None else rng_.copy()
    mode = registry("attack").entry(config.mode)
    if not mode.builtin:
        return _plugin_falsify(mode, config, pos, rng_, sig, act, rng)
    return mode.obj.falsify(config, pos, rng_, sig, act, rng, offsets_m=offsets_m)


def _plugin_falsify(mode, config, pos, range_m, sig, act, rng):
    """A plug-in mode's ``falsify`` (:func:`trustloc.plugins.register_attack`), checked."""
    out = mode.obj.falsify(config, pos, range_m, sig, act, rng)
    try:
        p2, r2, s2 = out
        p2 = np.asarray(p2, dtype=float)
        s2 = np.asarray(s2, dtype=float)
        r2 = None if r2 is None else np.asarray(r2, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"Attack mode {config.mode!r} ({mode.origin}): falsify must return "
                          f"(pos_m, range_m or None, sigma_p_m). Got {type(out).__name__} "
                          f"instead.") from None
    if p2.shape != pos.shape or s2.shape != sig.shape or (
            (r2 is None) != (range_m is None)) or (r2 is not None and r2.shape != range_m.shape):
        raise ConfigError(f"Attack mode {config.mode!r} ({mode.origin}): falsify must return "
                          f"arrays of the input shapes {pos.shape}, {sig.shape} (and a range "
                          f"array exactly when one was given). Got {p2.shape}, {s2.shape}.")
    return p2, r2, s2


def jamming_range_offsets(config: AttackConfig, shape, rng: np.random.Generator) -> np.ndarray:
    """Draw the jamming range offsets d̃ (m) of ``shape`` (Sec. VI-A): U(0, σ̃_J²) as
    printed, or U(−σ̃_J²/2, σ̃_J²/2) under ``jamming_reading="zero_mean"``."""
    if config.jamming_reading == "zero_mean":
        h = 0.5 * config.sigma_j2
        return rng.uniform(-h, h, size=shape)
    return rng.uniform(0.0, config.sigma_j2, size=shape)


def jam_ranges(config: AttackConfig, range_m, active, rng: np.random.Generator) -> np.ndarray:
    """The range part of the jamming law, (d° + d̃)⁺ where ``active`` (Sec. VI-A).

    The one implementation of jamming's effect on a range: :func:`falsify` uses it for
    broadcast-level messages and the simulations for the ranges each receiver measures
    (a jammer's range offset is drawn per link, after the broadcast is falsified).

    Parameters
    ----------
    config : AttackConfig
        Modes other than ``"jamming"`` return ``range_m`` unchanged and draw nothing, except
        a plug-in mode with a ``falsify_ranges`` hook, which is applied.
    range_m : (...) float
        Measured ranges d° (m).
    active : (...) bool
        Links whose range is jammed.
    rng : numpy.random.Generator
        d̃ is drawn for every element (then selected with ``active``).

    Returns
    -------
    (...) float, a new array (``range_m`` itself for the other modes).
    """
    hook = getattr(registry("attack").get(config.mode), "falsify_ranges", None)
    if hook is None:
        return range_m
    return np.asarray(hook(config, np.asarray(range_m, dtype=float),
                           np.asarray(active, dtype=bool), rng), dtype=float)


def manipulation_offsets(config: AttackConfig, shape, rng: np.random.Generator) -> np.ndarray:
    """Draw manipulation offsets p̃ of ``shape`` (last axis 3) per ``manipulation_reading``."""
    s2 = config.sigma_m2
    if config.manipulation_reading == "zero_mean":
        h = math.sqrt(s2)               # U(-h, h): variance h²/3 = σ̃_M²/3 per axis
        return rng.uniform(-h, h, size=shape)
    if config.manipulation_reading == "zero_mean_printed_width":
        h = s2 / 6.0
        return rng.uniform(-h, h, size=shape)
    return rng.uniform(0.0, s2 / 3.0, size=shape)


class ManipulationOffsets:
    """Manipulation offsets p̃ over time, per ``config.manipulation_hold``.

    ``offsets(t, shape, rng)`` returns None under ``"per_step"`` (let :func:`falsify` draw
    fresh ones, the default random stream) and, under ``"per_frame"``, the offsets drawn at
    the first step of the current frame of ``frame_steps`` steps, held until the next one.
    Call it once per step, in order.
    """

    def __init__(self, config: AttackConfig):
        self.config = config
        self._held = None
        self._frame = -1

    def offsets(self, t: int, shape, rng: np.random.Generator):
        c = self.config
        if c.mode != "manipulation" or c.manipulation_hold == "per_step":
            return None
        frame = int(t) // int(c.frame_steps)
        if self._held is None or frame != self._frame or self._held.shape != tuple(shape):
            self._held = manipulation_offsets(c, shape, rng)
            self._frame = frame
        return self._held


def attack_links(links: Links, active, config: AttackConfig,
                 rng: np.random.Generator) -> tuple[Links, np.ndarray]:
    """Falsify the links a target receives.

    Parameters
    ----------
    links : Links, (B, N)
    active : (B, N) bool
        Links whose anchor attacks at this step (e.g. ``attack_schedule(...)[t]`` gathered by
        ``links.anchor_id``).
    config : AttackConfig
    rng : numpy.random.Generator

    Returns
    -------
    falsified : Links
        Same slots, ids and mask; falsified positions/ranges/σ_p where attacked.
    flags : (B, N) bool
        Ground truth: True for the links falsified at this step (``active & links.mask``,
        all False for mode ``"none"``).
    """
    act = np.asarray(active)
    if act.shape != links.mask.shape or act.dtype != bool:
        raise bad_param("attack_links", "active", f"a boolean array of shape "
                        f"{links.mask.shape}", f"shape {act.shape}, dtype {act.dtype}")
    flags = act & links.mask if config.mode != "none" else np.zeros_like(links.mask)
    pos, rng_m, sig = falsify(config, links.anchor_pos_m, links.range_m, links.sigma_p_m,
                              flags, rng)
    return Links(pos, rng_m, sig, links.mask.copy(), links.anchor_id.copy()), flags


def falsify_reputations(uploads, uploader_malicious, malicious, *, lie: str = "invert"):
    """Reputations uploaded to the cloud by malicious uploaders (RP, Sec. VI-B / VII).

    Parameters
    ----------
    uploads : (B, M, n_ids) float
        Honest local reputations r_mn each uploader m would upload.
    uploader_malicious : (B, M) bool
        Which uploaders are malicious.
    malicious : (B, n_ids) bool
        Ground-truth malicious anchors (the colluders know each other).
    lie : {"invert", "all_zero", "all_one"}
        ``"invert"`` (default): report honest anchors as 0 and malicious ones as 1 — the most
        damaging lie; ``"all_zero"`` / ``"all_one"``: report every anchor as 0 / 1.

    Returns
    -------
    (B, M, n_ids) float, a new array.
    """
    f = "falsify_reputations"
    check_choice(lie, REPUTATION_LIES, f, "lie")
    up = as_float_array(uploads, f, "uploads", ndim_min=3)
    um = np.asarray(uploader_malicious, dtype=bool)
    mal = np.asarray(malicious, dtype=bool)
    if um.shape != up.shape[:2] or mal.shape != (up.shape[0], up.shape[2]):
        raise InputError(f"The 'uploader_malicious' and 'malicious' parameters of {f} must "
                         f"have shapes {up.shape[:2]} and {(up.shape[0], up.shape[2])}. Got "
                         f"{um.shape} and {mal.shape} instead.")
    if lie == "invert":
        fake = np.broadcast_to(mal[:, None, :].astype(float), up.shape)
    elif lie == "all_zero":
        fake = np.zeros_like(up)
    else:
        fake = np.ones_like(up)
    return np.where(um[:, :, None], fake, up)


def parse_mode_strategy(name: str) -> tuple[str, str]:
    """``"coordinated_bias"`` -> ("bias", "coordinated"); ``"no_attack"`` -> ("none", "random")."""
    if name == "no_attack":
        return "none", "random"
    for s in STRATEGIES:
        pre = s + "_"
        if name.startswith(pre) and name[len(pre):] in NameChoices("attack"):
            return name[len(pre):], s
    modes = [m for m in registry("attack").names() if m != "none"]
    raise ConfigError(f"The 'attack' name must be 'no_attack' or '<strategy>_<mode>' with "
                      f"strategy in {list(STRATEGIES)} and mode in {modes}. "
                      f"Got {name!r} instead.")

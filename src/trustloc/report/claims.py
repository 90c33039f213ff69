"""The paper's claims, each checked against the numbers of an experiment's ``summary.json``.

A claim is a small function of one experiment's summary that returns a :class:`Verdict`:
``holds``, ``partly`` or ``does not hold``, with the reason computed from the numbers
(never a stored verdict). Where the summary lacks a number the claim needs, the verdict is
``not evaluated`` and the reason names the missing key. Each experiment also has a
paper-vs-ours table (:func:`comparisons`): the values the paper prints
(:mod:`trustloc.paper`) beside ours, with the deviation.

Register a claim for a new experiment with the :func:`claim` decorator::

    @claim("my-experiment", "fig:mine", "the error falls with N")
    def _falls(s):
        e = get(s, "error_by_n_m")
        ok = all(b < a for a, b in zip(e, e[1:]))
        return Verdict(HOLDS if ok else NOT_HOLD, f"errors {e[0]:.2f} … {e[-1]:.2f} m")

Tolerances are stated in each reason or in the claim's docstring; quick runs (fewer
repetitions) are noisier, so a verdict of a quick run may differ from that of a full run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from .. import paper

HOLDS = "holds"
PARTLY = "partly"
NOT_HOLD = "does not hold"
NOT_EVALUATED = "not evaluated"
STATUSES = (HOLDS, PARTLY, NOT_HOLD, NOT_EVALUATED)


class MissingNumber(KeyError):
    """A key a claim needs is absent from the summary."""


@dataclass(frozen=True)
class Verdict:
    """Outcome of one claim: ``status`` (one of :data:`STATUSES`) and the reason."""

    status: str
    reason: str

    def __post_init__(self):
        if self.status not in STATUSES:
            from ..errors import bad_param

            raise bad_param("Verdict", "status", f"one of {list(STATUSES)}", self.status)


@dataclass(frozen=True)
class Claim:
    """One claim of the paper about one experiment."""

    exp_id: str
    label: str
    text: str
    check: Callable[[dict], Verdict] = field(compare=False, repr=False)

    def evaluate(self, summary: dict) -> Verdict:
        """Run the check; a missing key or a non-finite number gives ``not evaluated``."""
        try:
            return self.check(summary)
        except MissingNumber as exc:
            return Verdict(NOT_EVALUATED, f"summary.json lacks {exc.args[0]!r}")
        except KeyError as exc:    # a run configured without a row/column the claim needs
            return Verdict(NOT_EVALUATED, f"this run has no {exc.args[0]!r} (configuration)")
        except (TypeError, ValueError, ZeroDivisionError, IndexError) as exc:
            return Verdict(NOT_EVALUATED, f"numbers unusable ({type(exc).__name__}: {exc})")


@dataclass(frozen=True)
class Comparison:
    """One row of a paper-vs-ours table.

    ``paper`` and ``ours`` are numbers, ``(low, high)`` ranges or text; :attr:`deviation`
    is the relative deviation of ours from the paper where both are numbers (``None``
    otherwise), and the distance outside the range where the paper prints a range.
    """

    quantity: str
    label: str
    paper: object
    ours: object
    unit: str = ""

    @property
    def deviation(self) -> str:
        p, o = self.paper, self.ours
        if _num(p) and _num(o):
            if p == 0:
                return f"{o - p:+.3g} {self.unit}".strip()
            return f"{100.0 * (o - p) / abs(p):+.0f} %"
        if isinstance(p, tuple) and len(p) == 2 and _num(o):
            lo, hi = p
            if lo <= o <= hi:
                return "inside"
            d = o - hi if o > hi else o - lo
            return f"outside by {d:+.3g} {self.unit}".strip()
        return "–"


CLAIMS: dict[str, list[Claim]] = {}
_COMPARISONS: dict[str, Callable[[dict], list[Comparison]]] = {}


def claim(exp_id: str, label: str, text: str):
    """Decorator registering ``check(summary) -> Verdict`` as a claim about ``exp_id``."""

    def deco(fn):
        CLAIMS.setdefault(exp_id, []).append(Claim(exp_id, label, text, fn))
        return fn

    return deco


def comparison_table(exp_id: str):
    """Decorator registering ``fn(summary) -> list[Comparison]`` for ``exp_id``."""

    def deco(fn):
        _COMPARISONS[exp_id] = fn
        return fn

    return deco


def get(summary: dict, path: str):
    """``summary["a"]["b"]`` for ``path="a.b"`` (dots inside keys: use ``|`` as separator).

    Raises :class:`MissingNumber` naming the path when a key is absent.
    """
    if isinstance(summary, dict) and path in summary:
        return summary[path]
    parts = path.split("|") if "|" in path else path.split(".")
    cur = summary
    for p in parts:
        if not isinstance(cur, dict) or p not in cur:
            raise MissingNumber(path)
        cur = cur[p]
    return cur


def _num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _f(x, nd=2) -> str:
    return f"{x:.{nd}f}" if _num(x) else str(x)


def _share_status(k: int, n: int) -> str:
    if n == 0:
        return NOT_EVALUATED
    return HOLDS if k == n else (NOT_HOLD if k == 0 else PARTLY)


def comparisons(exp_id: str, summary: dict) -> list[Comparison]:
    """The paper-vs-ours rows of ``exp_id`` (empty where none are registered or computable)."""
    fn = _COMPARISONS.get(exp_id)
    if fn is None:
        return []
    rows = []
    try:
        rows = fn(summary)
    except (MissingNumber, TypeError, ValueError, KeyError, IndexError):
        # the table shows what it can: fall back to nothing rather than a wrong number
        return []
    return rows


@dataclass(frozen=True)
class Assessment:
    """Every claim's verdict for one experiment, the overall verdict and the table."""

    exp_id: str
    results: list[tuple[Claim, Verdict]]
    comparisons: list[Comparison]

    @property
    def overall(self) -> Verdict:
        """``holds`` if every evaluated claim holds, ``does not hold`` if none does, else
        ``partly``; ``not evaluated`` if no claim could be evaluated (or none exists)."""
        ev = [v for _, v in self.results if v.status != NOT_EVALUATED]
        if not ev:
            why = ("no claim of the paper is registered for this experiment"
                   if not self.results else "; ".join(v.reason for _, v in self.results))
            return Verdict(NOT_EVALUATED, why)
        n_hold = sum(v.status == HOLDS for v in ev)
        n_not = sum(v.status == NOT_HOLD for v in ev)
        if n_hold == len(ev):
            status = HOLDS
        elif n_not == len(ev):
            status = NOT_HOLD
        else:
            status = PARTLY
        parts = []
        for c, v in self.results:
            if v.status != HOLDS:
                parts.append(f"{c.text}: {v.status} ({v.reason})")
        reason = (f"{n_hold} of {len(ev)} claims hold" + ("; " + "; ".join(parts)
                                                           if parts else ""))
        return Verdict(status, reason)


def assess(exp_id: str, summary: dict) -> Assessment:
    """Evaluate every claim registered for ``exp_id`` on its summary."""
    results = [(c, c.evaluate(summary)) for c in CLAIMS.get(exp_id, [])]
    return Assessment(exp_id, results, comparisons(exp_id, summary))


def key_numbers(exp_id: str, summary: dict, n: int = 3) -> list[Comparison]:
    """Up to ``n`` rows of the table with a number of ours, those the paper prints first."""
    rows = [c for c in comparisons(exp_id, summary) if _num(c.ours)]
    rows.sort(key=lambda c: not (_num(c.paper) or isinstance(c.paper, tuple)))
    return rows[:n]


# --------------------------------------------------------------------------------------
# ranging-error: fig:RSSImean2, fig:RSSI100
@claim("ranging-error", "fig:RSSI100", "the range error's spread grows with distance")
def _rng_std_grows(s):
    a, b, c = (get(s, k) for k in ("error_std_at_10m", "error_std_at_50m", "error_std_at_100m"))
    ok = a < b < c
    return Verdict(HOLDS if ok else NOT_HOLD,
                   f"std {a:.2f} / {b:.2f} / {c:.2f} m at 10 / 50 / 100 m")


@claim("ranging-error", "fig:RSSI100", "the range error is (nearly) zero-mean")
def _rng_zero_mean(s):
    """Holds when |mean| is below 10 % of the standard deviation (per metre of distance)."""
    mean, std = get(s, "error_mean_per_m"), get(s, "error_std_per_m")
    r = abs(mean) / std
    status = HOLDS if r < 0.1 else (PARTLY if r < 0.3 else NOT_HOLD)
    return Verdict(status, f"mean {100 * mean:+.2f} % of d against a std of {100 * std:.2f} % "
                           f"of d (|mean|/std = {r:.2f}; tolerance 0.1)")


@comparison_table("ranging-error")
def _rng_table(s):
    return [
        Comparison("range-error std per metre (paper column: the log-normal closed form of "
                   "eq:pathloss with tab:pathpara)", "eq:pathloss",
                   get(s, "closed_form_std_per_m"), get(s, "error_std_per_m")),
        Comparison("range-error mean per metre", "fig:RSSI100", 0.0, get(s, "error_mean_per_m")),
        Comparison("mean RSSI at 50 m (dBm)", "tab:pathpara", "not printed",
                   get(s, "rssi_mean_at_50m_dbm"), "dBm"),
    ]


# --------------------------------------------------------------------------------------
# error-model: fig:errconvert
@claim("error-model", "fig:coverteddist", "σ_M grows with the coverage (5–100 m)")
def _em_grows(s):
    v = get(s, "sigma_m_vs_coverage")
    k = sum(b > a for a, b in zip(v, v[1:]))
    return Verdict(_share_status(k, len(v) - 1),
                   f"σ_M rises at {k} of {len(v) - 1} coverage steps, {v[0]:.2f} → {v[-1]:.2f} m")


@claim("error-model", "fig:FittedG", "the combined error ε^M is close to a Gaussian")
def _em_gauss(s):
    """Holds when the largest bin-probability gap to the Gaussian fit is below 0.02 and the
    kurtosis within 3 ± 0.5; partly when only one of the two is met."""
    gap = get(s, "max_bin_prob_gap_combined_vs_gaussian")
    kurt = get(s, "combined_error_kurtosis_at_50m_mc")
    ok_gap, ok_k = gap < 0.02, abs(kurt - 3.0) <= 0.5
    status = HOLDS if ok_gap and ok_k else (PARTLY if ok_gap or ok_k else NOT_HOLD)
    return Verdict(status, f"largest bin-probability gap {gap:.3f} (tolerance 0.02), kurtosis "
                           f"{kurt:.2f} (Gaussian 3; tolerance ±0.5)")


@comparison_table("error-model")
def _em_table(s):
    cov, sig = get(s, "coverage_m"), get(s, "sigma_m_vs_coverage")
    rows = [Comparison(f"σ_M at coverage {c:g} m", "fig:coverteddist", "curve only", v, "m")
            for c, v in zip(cov, sig) if c in (5.0, 50.0, 100.0)]
    rows.append(Comparison("kurtosis of ε^M at 50 m (Gaussian: 3)", "fig:FittedG", 3.0,
                           get(s, "combined_error_kurtosis_at_50m_mc")))
    return rows


# --------------------------------------------------------------------------------------
# crlb-coverage: fig:CRLB3d, theorem:crlb
@claim("crlb-coverage", "theorem:crlb", "the CRLB is bounded below by 6σ²/N")
def _cc_bound(s):
    factor = paper.value("theorem:crlb.factor").value
    m = get(s, "min_ratio_crlb_to_tight") * 9.0 / factor
    return Verdict(HOLDS if m >= 1.0 else NOT_HOLD,
                   f"smallest CRLB / (6σ²/N) over every geometry = {m:.3f} (must be ≥ 1)")


@claim("crlb-coverage", "eq:CRLBclosed41", "6σ²/N approximates the mean CRLB")
def _cc_tight(s):
    """Holds within 20 % at N = 40; the tight closed form 9σ²/N is reported beside it."""
    r = get(s, "ratio_mean_crlb_to_paper_n40")
    rt = get(s, "ratio_mean_crlb_to_tight_n40")
    status = HOLDS if abs(r - 1) <= 0.2 else (PARTLY if r <= 2 else NOT_HOLD)
    return Verdict(status, f"mean CRLB / (6σ²/N) = {r:.2f} at N = 40 (tolerance 1 ± 0.2); "
                           f"mean CRLB / (9σ²/N) = {rt:.2f}")


@claim("crlb-coverage", "fig:CRLB3d", "the CRLB falls as the number of anchors grows")
def _cc_falls(s):
    v = get(s, "crlb_mean_at_50m_m2")
    k = sum(b < a for a, b in zip(v, v[1:]))
    return Verdict(_share_status(k, len(v) - 1),
                   f"falls at {k} of {len(v) - 1} steps of N (coverage 50 m), "
                   f"{v[0]:.2f} → {v[-1]:.3f} m²")


@comparison_table("crlb-coverage")
def _cc_table(s):
    factor = paper.value("theorem:crlb.factor").value
    return [
        Comparison("N·CRLB/σ² at N = 40 (closed-form factor)", "theorem:crlb", factor,
                   factor * get(s, "ratio_mean_crlb_to_paper_n40"), "σ²/N"),
        Comparison("N·CRLB/σ² at N = 20", "theorem:crlb", factor,
                   factor * get(s, "ratio_mean_crlb_to_paper_n20"), "σ²/N"),
        Comparison("smallest CRLB / (9σ²/N)", "appendix (E cos²θ)", 1.0,
                   get(s, "min_ratio_crlb_to_tight")),
    ]


# --------------------------------------------------------------------------------------
# crlb-altitude: fig:CRLB2subfigures
@claim("crlb-altitude", "fig:crlbnoscale", "without scaling the CRLB grows as R_z shrinks")
def _ca_unscaled(s):
    lo, hi = get(s, "unscaled_over_benchmark_rz3_n30"), get(s, "unscaled_over_benchmark_rz29_n30")
    ok = lo > 1.5 * hi
    return Verdict(HOLDS if ok else NOT_HOLD,
                   f"unscaled / benchmark = {lo:.1f} at R_z = 3 m, {hi:.2f} at 29 m (N = 30)")


@claim("crlb-altitude", "fig:crlbscale", "the scale matrix brings the CRLB to the benchmark")
def _ca_scaled(s):
    """Holds when scaled / benchmark lies within [0.8, 1.25] at R_z = 3 m and 29 m (N = 30)."""
    lo, hi = get(s, "scaled_over_benchmark_rz3_n30"), get(s, "scaled_over_benchmark_rz29_n30")
    ok = [0.8 <= v <= 1.25 for v in (lo, hi)]
    return Verdict(_share_status(sum(ok), 2),
                   f"scaled / benchmark = {lo:.2f} at R_z = 3 m, {hi:.2f} at 29 m "
                   f"(tolerance 0.8–1.25)")


@comparison_table("crlb-altitude")
def _ca_table(s):
    return [
        Comparison("unscaled CRLB / benchmark, R_z = 3 m, N = 30", "fig:crlbnoscale",
                   "> 1 (grows)", get(s, "unscaled_over_benchmark_rz3_n30")),
        Comparison("scaled CRLB / benchmark, R_z = 3 m, N = 30", "fig:crlbscale", 1.0,
                   get(s, "scaled_over_benchmark_rz3_n30")),
        Comparison("scaled CRLB / benchmark, R_z = 29 m, N = 30", "fig:crlbscale", 1.0,
                   get(s, "scaled_over_benchmark_rz29_n30")),
    ]


# --------------------------------------------------------------------------------------
# spatial-distribution: fig:errorsp
@claim("spatial-distribution", "fig:errorsp", "LS and WLS degrade as R_z shrinks")
def _sd_ls(s):
    d = get(s, "degradation_ratio")
    ok = [d[m] > 1.5 for m in ("ls", "wls")]
    return Verdict(_share_status(sum(ok), 2),
                   f"error at R_z = 3 m over 29 m: LS {d['ls']:.2f}, WLS {d['wls']:.2f} "
                   f"(degrades: > 1.5)")


@claim("spatial-distribution", "fig:errorsp", "LN-1 degrades less than LS and WLS")
def _sd_l1(s):
    d = get(s, "degradation_ratio")
    ok = [d["l1"] < d[m] for m in ("ls", "wls")]
    return Verdict(_share_status(sum(ok), 2),
                   f"ratio LN-1 {d['l1']:.2f} against LS {d['ls']:.2f}, WLS {d['wls']:.2f}")


@claim("spatial-distribution", "fig:errorsp", "GD hardly degrades")
def _sd_gd(s):
    d = get(s, "degradation_ratio")["gd"]
    status = HOLDS if d < 1.25 else (PARTLY if d < 2.0 else NOT_HOLD)
    return Verdict(status, f"GD ratio {d:.2f} (hardly: < 1.25)")


@claim("spatial-distribution", "eq:scalemat", "the scaled CRLB follows the errors' trend")
def _sd_crlb(s):
    d = get(s, "degradation_ratio")
    c = d["crlb_scaled"]
    meth = [d[m] for m in ("ls", "wls", "l1", "gd", "gn") if m in d]
    same = sum((c > 1) == (v > 1) for v in meth)
    return Verdict(_share_status(same, len(meth)),
                   f"scaled √CRLB ratio {c:.2f}; methods {min(meth):.2f}–{max(meth):.2f}: the "
                   f"same direction for {same} of {len(meth)}")


@comparison_table("spatial-distribution")
def _sd_table(s):
    d = get(s, "degradation_ratio")
    rows = [Comparison(f"error ratio R_z = 3 m / 29 m, {m.upper() if m != 'l1' else 'LN-1'}",
                       "fig:errorsp", "curve only", d[m]) for m in ("ls", "wls", "l1", "gd", "gn")
            if m in d]
    rows.append(Comparison("scaled √CRLB ratio R_z = 3 m / 29 m", "fig:errorsp", "curve only",
                           d["crlb_scaled"]))
    return rows


# --------------------------------------------------------------------------------------
# magd-step-size: tab:simuMAGD, fig:MAGDaccuracy
@claim("magd-step-size", "tab:simuMAGD", "MAGD is more accurate than the best fixed step")
def _mg_best(s):
    m, b = get(s, "magd_error_m"), get(s, "best_fixed_step")
    ok = m < b["error_m"]
    return Verdict(HOLDS if ok else NOT_HOLD,
                   f"MAGD {m:.2f} m, best fixed α0 = {b['alpha']:g}: {b['error_m']:.2f} m "
                   f"({100 * (1 - m / b['error_m']):+.1f} %; paper "
                   f"{100 * (1 - 1.47 / 1.63):+.1f} %)")


@claim("magd-step-size", "fig:MAGDaccuracy", "MAGD is better at every number of anchors")
def _mg_each_n(s):
    m, b = get(s, "magd_error_by_n_anchors_m"), get(s, "best_fixed_error_by_n_anchors_m")
    keys = [k for k in m if k in b]
    k = sum(m[n] < b[n] for n in keys)
    return Verdict(_share_status(k, len(keys)), f"MAGD below the best fixed step at {k} of "
                                                f"{len(keys)} values of n_a")


@claim("magd-step-size", "tab:simuMAGD", "a small fixed step (α0 = 0.1) is far worse")
def _mg_small(s):
    r = get(s, "alpha_0.1_over_best")
    p = paper.SIMUMAGD_FIXED_STEP_ERROR_M["0.1"] / paper.value(
        "tab:simuMAGD.best_fixed_error_m").value
    return Verdict(HOLDS if r > 2 else NOT_HOLD,
                   f"α0 = 0.1 gives {r:.1f}× the best fixed error (paper {p:.1f}×; far: > 2×)")


@claim("magd-step-size", "Sec. V-D", "fixed steps are reliable (flat) over α0 ∈ [1.4, 3]")
def _mg_flat(s):
    """Holds when the errors over α0 ∈ [1.4, 2.9] spread by less than 10 % of the best."""
    sp = get(s, "flat_region_1.4_2.9_m")["spread_over_best"]
    pts = [v for k, v in paper.SIMUMAGD_FIXED_STEP_ERROR_M.items() if 1.4 <= float(k) <= 2.9]
    ps = (max(pts) - min(pts)) / min(pts)
    return Verdict(HOLDS if sp < 0.10 else (PARTLY if sp < 0.25 else NOT_HOLD),
                   f"spread {100 * sp:.1f} % of the best (paper {100 * ps:.1f} %; flat: < 10 %)")


@claim("magd-step-size", "tab:simuMAGD", "MAGD's absolute error matches the paper's 1.47 m")
def _mg_level(s):
    """Holds within 15 % of the printed value, partly within 50 %."""
    m = get(s, "magd_error_m")
    p = paper.value("tab:simuMAGD.magd_error_m").value
    d = abs(m / p - 1)
    return Verdict(HOLDS if d <= 0.15 else (PARTLY if d <= 0.5 else NOT_HOLD),
                   f"ours {m:.2f} m, paper {p:.2f} m ({100 * (m / p - 1):+.0f} %; tolerance 15 %)")


@claim("magd-step-size", "tab:simuMAGD (real flight)",
       "MAGD beats the best fixed step on a real flight too (beyond the paper)")
def _mg_real(s):
    r = get(s, "real_trajectory")
    m, b = r["magd_error_m"], r["best_fixed_step"]["error_m"]
    return Verdict(HOLDS if m < b else NOT_HOLD, f"real flight: MAGD {m:.2f} m, best fixed "
                                                 f"{b:.2f} m")


@comparison_table("magd-step-size")
def _mg_table(s):
    b = get(s, "best_fixed_step")
    rows = [
        Comparison("MAGD mean error", "tab:simuMAGD",
                   paper.value("tab:simuMAGD.magd_error_m").value, get(s, "magd_error_m"), "m"),
        Comparison("best fixed step, mean error", "tab:simuMAGD",
                   paper.value("tab:simuMAGD.best_fixed_error_m").value, b["error_m"], "m"),
        Comparison("best fixed step α0", "tab:simuMAGD",
                   paper.value("tab:simuMAGD.best_fixed_alpha").value, b["alpha"], "m"),
    ]
    ours = get(s, "fixed_step_error_m")
    for k in ("0.1", "0.5", "1.0", "1.5", "2.0", "2.5"):
        if k in ours:
            rows.append(Comparison(f"fixed α0 = {k}", "tab:simuMAGD",
                                   paper.SIMUMAGD_FIXED_STEP_ERROR_M[k], ours[k], "m"))
    r = s.get("real_trajectory") or {}
    if "magd_error_m" in r:
        rows.append(Comparison("MAGD, real flight (UZH-FPV)", "beyond the paper", "–",
                               r["magd_error_m"], "m"))
    return rows


# --------------------------------------------------------------------------------------
# crlb-attacks: fig:CRLB4mode
@claim("crlb-attacks", "fig:crlb_eva", "the bias CRLB-2 is linear in p_a")
def _cra_lin(s):
    """True by construction: Sec. VI-C *defines* the bias CRLB-2 as CRLB-1 plus a linearly
    varied bias, so a straight line is no evidence; not counted as reproduced."""
    r2 = get(s, "claims.bias_crlb2_linear_r2")
    return Verdict(NOT_EVALUATED, f"true by construction of Sec. VI-C's linear reading "
                                  f"(CRLB-2 = CRLB-1 + p_a-linear bias; R² = {r2:.3f}); "
                                  f"not counted as reproduced")


@claim("crlb-attacks", "fig:crlb_eva", "the manipulation CRLB-2 rises steeply beyond 55 %")
def _cra_knee(s):
    """Holds when the knee of the curve — the p_a farthest below the chord between its
    ends, on the CRLB in m² (eq:CRLB) — lies within 0.05 of 0.55; partly within 0.1."""
    r = get(s, "claims|manipulation_slope_ratio_above_below_0.55")
    k = get(s, "claims.manipulation_knee_p_a")
    d = abs(k - 0.55)
    return Verdict(HOLDS if d <= 0.05 + 1e-9 else (PARTLY if d <= 0.1 + 1e-9 else NOT_HOLD),
                   f"knee (farthest below the chord) at p_a = {k:.2f}; slope above 0.55 is "
                   f"{r:.1f}× the slope below (qualitative: the curve steepens throughout)")


@claim("crlb-attacks", "fig:bias_eva", "a coordinated strategy is more effective than random")
def _cra_coord(s):
    sh = get(s, "claims.coordinated_more_effective_share")
    mean = sum(sh.values()) / len(sh)
    status = HOLDS if mean >= 0.75 else (PARTLY if mean >= 0.5 else NOT_HOLD)
    return Verdict(status, "share of rates where coordinated > random: "
                   + ", ".join(f"{k} {v:.2f}" for k, v in sh.items())
                   + " (holds: mean ≥ 0.75)")


@claim("crlb-attacks", "fig:mani_eva", "simulated bias and manipulation align with CRLB-2")
def _cra_align(s):
    """Aligned: simulated RMSE / √CRLB-2 within [0.8, 1.25] at a rate."""
    k = n = 0
    parts = []
    for mode in ("bias", "manipulation"):
        v = get(s, f"claims.{mode}_sim_over_crlb2")
        ok = sum(0.8 <= x <= 1.25 for x in v)
        k, n = k + ok, n + len(v)
        parts.append(f"{mode} {min(v):.2f}–{max(v):.2f}")
    return Verdict(_share_status(k, n), f"RMSE / √CRLB-2 within 0.8–1.25 at {k} of {n} rates ("
                                        + ", ".join(parts) + ")")


@claim("crlb-attacks", "fig:jam_eva", "simulated jamming stays below CRLB-2")
def _cra_jam(s):
    below = get(s, "claims.jamming_sim_below_crlb2")
    v = get(s, "claims.jamming_sim_over_crlb2")
    return Verdict(HOLDS if below else NOT_HOLD,
                   f"jamming RMSE / √CRLB-2 = {min(v):.2f}–{max(v):.2f}")


@comparison_table("crlb-attacks")
def _cra_table(s):
    return [
        Comparison("R² of the bias CRLB-2 against p_a", "fig:crlb_eva", "linear",
                   get(s, "claims.bias_crlb2_linear_r2")),
        Comparison("manipulation slope ratio above / below p_a = 0.55", "fig:crlb_eva",
                   "steep beyond 0.55",
                   get(s, "claims|manipulation_slope_ratio_above_below_0.55")),
        Comparison("√CRLB-1 (m)", "fig:crlb_eva", "curve only",
                   get(s, "bounds_rmse_m.bias.crlb1")[0], "m"),
    ]


# --------------------------------------------------------------------------------------
# detector-comparison: tab:performAD
_ATTACK_ROWS = ("coordinated_manipulation", "random_manipulation", "coordinated_bias",
                "random_bias")


@claim("detector-comparison", "tab:performAD", "TAD is the best detector under every attack")
def _dc_best(s):
    e = get(s, "error_m")
    best = {a: min(paper.PERFORMAD_CLAIMED_RANKING, key=lambda d: e[a].get(d, math.inf))
            for a in _ATTACK_ROWS}
    k = sum(b == "tad" for b in best.values())
    worst = [f"{a.replace('_', ' ')}: {paper.DETECTOR_LABELS[b]}" for a, b in best.items()
             if b != "tad"]
    return Verdict(_share_status(k, len(best)), f"TAD lowest in {k} of {len(best)} attack rows"
                   + (f" (best instead: {'; '.join(worst)})" if worst else ""))


@claim("detector-comparison", "tab:performAD", "ranking TAD > Recursive > WDOC > TWDOC")
def _dc_rank(s):
    e = get(s, "error_m")
    rank = paper.PERFORMAD_CLAIMED_RANKING
    pairs = [(a, b) for i, a in enumerate(rank) for b in rank[i + 1:]]
    k = n = 0
    for row in _ATTACK_ROWS:
        for a, b in pairs:
            if a in e[row] and b in e[row]:
                n += 1
                k += e[row][a] < e[row][b]
    return Verdict(HOLDS if k == n else (NOT_HOLD if k <= n / 2 else PARTLY),
                   f"{k} of {n} ordered pairs (4 attack rows × 6 pairs) in the paper's order")


@claim("detector-comparison", "tab:performAD", "TAD lowers the error under every attack")
def _dc_helps(s):
    e = get(s, "error_m")
    k = sum(e[a]["tad"] < e[a]["none"] for a in _ATTACK_ROWS)
    return Verdict(_share_status(k, 4), f"TAD below no detection in {k} of 4 attack rows")


@claim("detector-comparison", "tab:performAD", "the no-attack error matches the paper's 1.99 m")
def _dc_level(s):
    """Holds within 15 % of the printed value, partly within 50 %."""
    o = get(s, "error_m.no_attack.none")
    p = paper.PERFORMAD_ERROR_M["no_attack"]["none"]
    d = abs(o / p - 1)
    return Verdict(HOLDS if d <= 0.15 else (PARTLY if d <= 0.5 else NOT_HOLD),
                   f"ours {o:.2f} m, paper {p:.2f} m ({100 * (o / p - 1):+.0f} %)")


@comparison_table("detector-comparison")
def _dc_table(s):
    e = get(s, "error_m")
    rows = []
    for a, cols in paper.PERFORMAD_ERROR_M.items():
        for d, p in cols.items():
            if d in e.get(a, {}):
                rows.append(Comparison(f"{paper.ATTACK_ROW_LABELS[a]}, "
                                       f"{paper.DETECTOR_LABELS[d]}", "tab:performAD", p,
                                       e[a][d], "m"))
    # TAD rows first, so the terminal's few key numbers are the headline ones
    rows.sort(key=lambda c: (not (c.quantity.endswith("TAD") or "no attack" in c.quantity)))
    return rows


# --------------------------------------------------------------------------------------
# tad-sensitivity: fig:sensi_test
def _pairs(s, q, mode, vary):
    """Pairs (value at the lower, at the higher setting of ``vary``) over the other axes."""
    d = get(s, f"{q}.{mode}")
    out = []
    pks = sorted(d, key=float)
    if vary == "p_a":
        lo, hi = d[pks[0]], d[pks[-1]]
        for ak in lo:
            for th in lo[ak]:
                out.append((lo[ak][th], hi[ak][th]))
    else:
        for pk in pks:
            aks = sorted(d[pk], key=float)
            lo, hi = d[pk][aks[0]], d[pk][aks[-1]]
            for th in lo:
                out.append((lo[th], hi[th]))
    return out


@claim("tad-sensitivity", "fig:sensi_test", "P_d rises with the attack parameter A_t")
def _ts_at(s):
    pr = _pairs(s, "P_d", "bias", "a_t") + _pairs(s, "P_d", "manipulation", "a_t")
    k = sum(b > a for a, b in pr)
    return Verdict(HOLDS if k == len(pr) else (PARTLY if k > len(pr) / 2 else NOT_HOLD),
                   f"P_d higher at the larger A_t at {k} of {len(pr)} points")


@claim("tad-sensitivity", "fig:sensi_test", "P_d falls as the malicious rate p_a grows")
def _ts_pa(s):
    pr = _pairs(s, "P_d", "bias", "p_a") + _pairs(s, "P_d", "manipulation", "p_a")
    k = sum(b < a for a, b in pr)
    return Verdict(HOLDS if k == len(pr) else (PARTLY if k > len(pr) / 2 else NOT_HOLD),
                   f"P_d lower at the larger p_a at {k} of {len(pr)} points")


@claim("tad-sensitivity", "fig:sensi_test", "P_f rises as the threshold ε^t falls")
def _ts_pf(s):
    k = n = 0
    for mode in ("bias", "manipulation"):
        for byat in get(s, f"P_f.{mode}").values():
            for curve in byat.values():
                v = [curve[t] for t in sorted(curve, key=float)]
                n += 1
                k += all(b < a for a, b in zip(v, v[1:]))
    return Verdict(_share_status(k, n), f"P_f falls monotonically with ε^t on {k} of {n} "
                                        f"curves")


@comparison_table("tad-sensitivity")
def _ts_table(s):
    rows = []
    for mode in ("bias", "manipulation"):
        d = get(s, f"P_d.{mode}")
        pk = sorted(d, key=float)[-1]
        ak = sorted(d[pk], key=float)[-1]
        th = sorted(d[pk][ak], key=float)
        mid = th[len(th) // 2]
        rows.append(Comparison(f"P_d, {mode}, p_a = {pk}, A_t = {ak}, ε^t = {mid}",
                               "fig:sensi_test", "curve only", d[pk][ak][mid]))
        f = get(s, f"P_f.{mode}")[pk][ak]
        rows.append(Comparison(f"P_f, {mode}, p_a = {pk}, A_t = {ak}, ε^t = {mid}",
                               "fig:sensi_test", "curve only", f[mid]))
    return rows


# --------------------------------------------------------------------------------------
# attack-effectiveness: fig:attkeffi
@claim("attack-effectiveness", "fig:attkeffi", "TAD lowers the attack effectiveness")
def _ae_lower(s):
    k = sum(bool(get(s, f"{m}.e_d_below_e_at_max")) for m in ("bias", "manipulation"))
    parts = []
    for m in ("bias", "manipulation"):
        e, ed = get(s, f"{m}.e_no_detection_m")[-1], get(s, f"{m}.e_d_tad_m")[-1]
        parts.append(f"{m}: E {e:.2f} m, E_d {ed:.2f} m at the largest A_t")
    return Verdict(_share_status(k, 2), "; ".join(parts))


@claim("attack-effectiveness", "fig:biaspara", "E_d converges as the attack parameter grows")
def _ae_conv(s):
    k = 0
    parts = []
    for m in ("bias", "manipulation"):
        ok = bool(get(s, f"{m}.e_d_converging"))
        k += ok
        g = get(s, f"{m}.e_d_relative_growth_last_step")
        parts.append(f"{m}: relative growth of E_d over the last step {g:+.2f}"
                     + (" (converging)" if ok else ""))
    return Verdict(_share_status(k, 2), "; ".join(parts))


@claim("attack-effectiveness", "eq:atkeffectivesness1",
       "E_d = E (1 − P_d) describes the simulated E_d")
def _ae_model(s):
    """The model from the measured E (no detection) and TAD's P_d (evaluated steps) against
    the simulated E_d: holds when within a factor 2 at every A_t, partly at half or more."""
    k = n = 0
    parts = []
    for m in ("bias", "manipulation"):
        sim = get(s, f"{m}.e_d_tad_m")[1:]
        mod = get(s, f"{m}.e_d_model_m")[1:]
        for a, b in zip(sim, mod):
            if _num(a) and _num(b) and a > 0:
                n += 1
                k += 0.5 <= b / a <= 2.0
        parts.append(f"{m}: model/simulated "
                     + ", ".join(f"{b / a:.2f}" for a, b in zip(sim, mod)
                                 if _num(a) and _num(b) and a > 0))
    st = HOLDS if n and k == n else (PARTLY if n and k >= n / 2 else NOT_HOLD)
    return Verdict(st if n else NOT_EVALUATED, "; ".join(parts) + f" ({k} of {n} within 2×)")


@comparison_table("attack-effectiveness")
def _ae_table(s):
    rows = []
    for m in ("bias", "manipulation"):
        rows.append(Comparison(f"E_d under TAD, {m}, largest A_t", "fig:attkeffi",
                               "converges", get(s, f"{m}.e_d_tad_m")[-1], "m"))
        rows.append(Comparison(f"E without detection, {m}, largest A_t", "fig:attkeffi",
                               "grows", get(s, f"{m}.e_no_detection_m")[-1], "m"))
    return rows


# --------------------------------------------------------------------------------------
# threshold-sweep: fig:ERRinopt_ep
@claim("threshold-sweep", "fig:ERRinopt_ep", "the optimal ε^t lies in [0.89, 0.95]")
def _th_opt(s):
    lo, hi = paper.value("fig:ERRinopt_ep.optimal_threshold").value
    o = get(s, "optimal_threshold")
    k = sum(lo <= v <= hi for v in o.values())
    grid = [float(t) for t in get(s, "error_m.bias")]
    edge = [m for m, v in o.items() if v >= max(grid)]
    return Verdict(_share_status(k, len(o)), ", ".join(f"{m} {v:.2f}" for m, v in o.items())
                   + f" (paper [{lo:g}, {hi:g}])"
                   + (f"; at the end of the swept grid: {', '.join(edge)}" if edge else ""))


@claim("threshold-sweep", "fig:ERRinopt_ep", "TAD at its optimum beats no TAD")
def _th_gain(s):
    base = get(s, "baseline_error_m")
    k = 0
    parts = []
    for mode in ("bias", "manipulation"):
        best = min(get(s, f"error_m.{mode}").values())
        k += best < base[f"no_tad_{mode}"]
        parts.append(f"{mode}: {best:.2f} m vs {base[f'no_tad_{mode}']:.2f} m")
    return Verdict(_share_status(k, 2), "; ".join(parts))


@comparison_table("threshold-sweep")
def _th_table(s):
    rng = paper.value("fig:ERRinopt_ep.optimal_threshold").value
    return [Comparison(f"optimal ε^t, {m}", "fig:ERRinopt_ep", rng, v)
            for m, v in get(s, "optimal_threshold").items()]


# --------------------------------------------------------------------------------------
# reputation-propagation: tab:performTP
def _diff_verdict(s, a: str, b: str, label_a: str, label_b: str):
    """Row ``a`` of ``error_m`` below row ``b`` by more than 2 standard errors (rows of
    ``error_se_m``): holds; within: partly; else: does not."""
    e, e_se = get(s, "error_m"), get(s, "error_se_m")
    what = f"{label_a} {e[a]:.2f} m vs {label_b} {e[b]:.2f} m"
    se = math.hypot(e_se[a], e_se[b])
    d = e[b] - e[a]
    if d > 2 * se:
        st = HOLDS
    elif d > -2 * se:
        st = PARTLY
    else:
        st = NOT_HOLD
    return Verdict(st, f"{what}: difference {d:+.2f} ± {se:.2f} m (SE; holds: > 2 SE)")


@claim("reputation-propagation", "tab:performTP", "TAD cuts the stalking error")
def _rp_tad(s):
    return _diff_verdict(s, "tad", "no_detection", "TAD", "no detection")


@claim("reputation-propagation", "tab:performTP", "TAD + RP is better than TAD alone")
def _rp_rp(s):
    return _diff_verdict(s, "tad_rp", "tad", "TAD + RP", "TAD")


@claim("reputation-propagation", "tab:performTP", "RP resists falsified reputations")
def _rp_false(s):
    """Resists: under falsified reputations TAD + RP is still not worse than TAD alone."""
    return _diff_verdict(s, "tad_rp_falsified_reputation", "tad", "falsified", "TAD")


@comparison_table("reputation-propagation")
def _rp_table(s):
    e = get(s, "error_m")
    rows = [Comparison(paper.PERFORMTP_ROW_LABELS[k], "tab:performTP", p, e[k], "m")
            for k, p in paper.PERFORMTP_ERROR_M.items() if k in e]
    rows.append(Comparison("no detection / no attack", "tab:performTP",
                           paper.PERFORMTP_ERROR_M["no_detection"]
                           / paper.PERFORMTP_ERROR_M["no_attack"],
                           get(s, "no_detection_over_no_attack")))
    return rows


# --------------------------------------------------------------------------------------
# optimal-attack: Sec. VI-D (beyond the paper's figures)
@claim("optimal-attack", "Sec. VI-D", "the attacker's optimum lies where P_d = 1/2")
def _oa_half(s):
    """Holds for a case when P_d at the found optimum lies within 0.5 ± 0.15."""
    k = n = 0
    parts = []
    for mode in ("bias", "manipulation"):
        for pk, d in get(s, mode).items():
            n += 1
            pd = d["p_d_at_optimum"]
            k += abs(pd - 0.5) <= 0.15
            parts.append(f"{mode} p_a = {pk}: P_d = {pd:.2f}"
                         + (" (edge of the search)" if d.get("at_domain_edge") else ""))
    return Verdict(_share_status(k, n), "; ".join(parts))


@claim("optimal-attack", "eq:atkeffectivesness1",
       "the paper's own model E (1 − P_d) peaks where P_d = 1/2")
def _oa_model(s):
    """The derivation of Sec. VI-D applied to the paper's model itself, with the measured
    E (no detection) and TAD's P_d: holds for a case when the model's argmax has
    P_d within 0.5 ± 0.15. (The step that fails: dividing P'_d ∫E' by E' gives ∫P'_d only
    if E/E' = P_d/P'_d, i.e. P_d ∝ E.)"""
    k = n = 0
    parts = []
    for mode in ("bias", "manipulation"):
        for pk, d in get(s, mode).items():
            n += 1
            pd = get(d, "model_p_d_at_optimum")
            k += abs(pd - 0.5) <= 0.15
            parts.append(f"{mode} p_a = {pk}: model argmax A_t = "
                         f"{get(d, 'model_optimal_attack_parameter'):.3g}, P_d = {pd:.2f}")
    return Verdict(_share_status(k, n), "; ".join(parts))


@comparison_table("optimal-attack")
def _oa_table(s):
    rows = []
    for mode in ("bias", "manipulation"):
        for pk, d in get(s, mode).items():
            rows.append(Comparison(f"P_d at the optimum, {mode}, p_a = {pk}", "Sec. VI-D",
                                   paper.value("fig:concave.optimal_p_d").value,
                                   d["p_d_at_optimum"]))
    return rows


def summary_lines(exp_id: str, summary: dict, n: int = 3) -> list[str]:
    """A few lines for the terminal: key numbers beside the paper's, and the verdict.

    Where no paper-vs-ours row is registered for ``exp_id``, the first ``n`` scalar numbers
    of the summary are shown instead.
    """
    from .html import _fmt

    lines = []
    rows = key_numbers(exp_id, summary, n)
    for c in rows:
        unit = f" {c.unit}" if c.unit else ""
        paper_part = ("no paper value" if c.paper == "not in the paper"
                      else f"paper {_fmt(c.paper)}")
        lines.append(f"{c.quantity}: {paper_part}, ours {_fmt(c.ours)}{unit}"
                     + (f" ({c.deviation})" if c.deviation != "–" else ""))
    if not rows:
        for k, v in summary.items():
            if k.startswith("_") or k == "effective_config":
                continue
            if _num(v):
                lines.append(f"{k}: {_fmt(v)}")
            if len(lines) >= n:
                break
    a = assess(exp_id, summary)
    if a.results:
        ov = a.overall
        n_ev = sum(v.status != NOT_EVALUATED for _, v in a.results)
        n_hold = sum(v.status == HOLDS for _, v in a.results)
        lines.append(f"verdict: {ov.status} ({n_hold} of {n_ev} claims of the paper hold)")
    return lines


# --------------------------------------------------------------------------------------
# real-uwb: the real-data study (Hanyang outdoor UWB; beyond the paper's own data)
def _real_attack_pairs(s):
    """``[(case, "method:mode:strategy", none_rmse, {detector: rmse})]`` of the replay."""
    out = []
    for case, tab in get(s, "attack").items():
        groups: dict = {}
        for key, v in tab.items():
            parts = key.split(":")
            if len(parts) == 4:   # one entry per detector: method:mode:strategy:detector
                groups.setdefault(":".join(parts[:3]), {})[parts[3]] = v.get("rmse_attack_m")
            else:                 # method:mode:strategy with the TAD numbers beside
                g = groups.setdefault(key, {})
                g["none"] = v.get("rmse_attack_m")
                for k, x in v.items():
                    if k.startswith("rmse_attack_") and k.endswith("_m") and \
                            k != "rmse_attack_range_m" and "range" not in k:
                        g[k[len("rmse_attack_"):-2]] = x
        for g, dets in groups.items():
            base = dets.get("none")
            others = {d: e for d, e in dets.items() if d != "none" and _num(e)}
            if _num(base) and others:
                out.append((case, g, base, others))
    return out


@claim("real-uwb", "tab:performAD (real data)",
       "TAD lowers the error under attacks replayed on real UWB data")
def _ru_tad(s):
    pairs = _real_attack_pairs(s)
    n = k = 0
    worst = []
    for case, g, base, others in pairs:
        for d, e in others.items():
            if not d.startswith("tad"):
                continue
            n += 1
            k += e < base
            if e >= base:
                worst.append(f"{case} {g} {d}: {e:.2f} vs {base:.2f} m")
    return Verdict(_share_status(k, n), f"TAD below no detection in {k} of {n} replayed "
                                        f"attacks" + (f" (not: {'; '.join(worst[:3])})"
                                                      if worst else ""))


@comparison_table("real-uwb")
def _ru_table(s):
    """The paper has no real-data number; the dataset authors' own result is named in the
    quantity instead (never put in the paper column)."""
    rows = []
    for case, tab in get(s, "methods").items():
        ours = {k: v["rmse_3d_m"] for k, v in tab.items()
                if not k.startswith("authors") and _num(v.get("rmse_3d_m"))}
        ref = {k: tab[k]["rmse_3d_m"] for k in ("authors-LS", "authors-ESKF")
               if k in tab and _num(tab[k].get("rmse_3d_m"))}
        if ours:
            best = min(ours, key=ours.get)
            note = ", ".join(f"{k} {v:.2f} m" for k, v in ref.items()) or "none given"
            rows.append(Comparison(f"RMSE 3-D, {case}, best of ours ({best}); dataset "
                                   f"authors: {note}", "real data", "not in the paper",
                                   ours[best], "m"))
    return rows


# --------------------------------------------------------------------------------------
# rp-gain-map: where RP helps (beyond the paper: the settings tab:performTP leaves open)
@claim("rp-gain-map", "tab:performTP",
       "TAD + RP improves on TAD alone (over the settings the paper leaves open)")
def _rg_helps(s):
    """Counted per setting: helps when the gain exceeds 2 standard errors."""
    k, h, n = get(s, "n_helps"), get(s, "n_hurts"), get(s, "n_entries")
    return Verdict(_share_status(k, n), f"RP helps (gain > 2 SE) in {k} of {n} settings and "
                                        f"hurts (< −2 SE) in {h}")


@comparison_table("rp-gain-map")
def _rg_table(s):
    paper_gain = paper.PERFORMTP_ERROR_M["tad"] - paper.PERFORMTP_ERROR_M["tad_rp"]
    rows = []
    for v, g in get(s, "best_gain_m").items():
        if _num(g):
            at = get(s, "best_gain_at").get(v, {})
            where = ", ".join(f"{k} {x:g}" for k, x in at.items() if _num(x))
            rows.append(Comparison(f"largest RP gain over TAD, uploads {v} ({where})",
                                   "tab:performTP", round(paper_gain, 2), g, "m"))
    return rows

"""The values Fang, Han & Schotten (IEEE TVT 2025) print, as data, each with its LaTeX label.

These are transcribed from the paper's tables and text (not from any trustloc run); the
report's paper-vs-ours tables, the claims beside each experiment (``*_claims.py``) and the
figures' "paper" marks read them from here. ``tests/test_report.py`` checks them against the
independent transcriptions in ``tests/data/paper_*.json``.

Each value is a :class:`PaperValue`; :data:`VALUES` lists them all, and :func:`value`
looks one up by key.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperValue:
    """One number (or range) the paper prints.

    Attributes
    ----------
    key : str
        Stable dotted key, e.g. ``"tab:simuMAGD.magd_error_m"``.
    label : str
        LaTeX label of the table, figure, equation or section that prints it.
    value : float or tuple of float
        The printed value (a ``(low, high)`` tuple for a printed range).
    unit : str
        Unit (``"m"``, ``"m²"``, ``""`` for a ratio or share).
    text : str
        What the value is, in words.
    """

    key: str
    label: str
    value: float | tuple[float, float]
    unit: str
    text: str


#: tab:simuMAGD, fixed initial step sizes α0 = 0.1 … 2.9 (m): mean error over n_a = 5..40 (m)
SIMUMAGD_FIXED_STEP_ERROR_M: dict[str, float] = {
    "0.1": 16.44, "0.2": 6.68, "0.3": 5.29, "0.4": 3.49, "0.5": 2.99, "0.6": 2.40,
    "0.7": 2.21, "0.8": 2.00, "0.9": 1.72, "1.0": 1.78, "1.1": 1.68, "1.2": 1.69,
    "1.3": 1.72, "1.4": 1.68, "1.5": 1.63, "1.6": 1.72, "1.7": 1.68, "1.8": 1.73,
    "1.9": 1.70, "2.0": 1.70, "2.1": 1.71, "2.2": 1.68, "2.3": 1.72, "2.4": 1.67,
    "2.5": 1.67, "2.6": 1.73, "2.7": 1.72, "2.8": 1.66, "2.9": 1.72,
}

#: tab:performAD: mean localization error (m) per attack row and detector column
PERFORMAD_ERROR_M: dict[str, dict[str, float]] = {
    "no_attack": {"none": 1.99},
    "coordinated_manipulation": {"none": 2.76, "recursive": 2.62, "tad": 2.61, "wdoc": 2.66,
                                 "twdoc": 2.76},
    "random_manipulation": {"none": 3.06, "recursive": 2.79, "tad": 2.83, "wdoc": 2.93,
                            "twdoc": 3.07},
    "coordinated_bias": {"none": 4.12, "recursive": 3.63, "tad": 3.00, "wdoc": 4.44,
                         "twdoc": 4.38},
    "random_bias": {"none": 3.28, "recursive": 3.17, "tad": 2.96, "wdoc": 3.46, "twdoc": 3.49},
}
#: the ranking of the detectors the paper's text claims for tab:performAD (best first)
PERFORMAD_CLAIMED_RANKING: tuple[str, ...] = ("tad", "recursive", "wdoc", "twdoc")
#: column names of tab:performAD
DETECTOR_LABELS: dict[str, str] = {"none": "No AD", "recursive": "Recursive", "tad": "TAD",
                                   "wdoc": "WDOC", "twdoc": "TWDOC", "raim": "RAIM",
                                   "huber": "Huber", "ransac": "RANSAC"}

#: tab:performTP: stalking, bias mode, 30 % malicious, mean error over 100 steps (m)
PERFORMTP_ERROR_M: dict[str, float] = {
    "no_attack": 1.60, "no_detection": 9.42, "tad": 2.12, "tad_rp": 1.82,
    "tad_rp_falsified_reputation": 1.78,
}
PERFORMTP_ROW_LABELS: dict[str, str] = {
    "no_attack": "No attacks", "no_detection": "Without TAD under attacks",
    "tad": "TAD under attacks", "tad_rp": "TAD and RP",
    "tad_rp_falsified_reputation": "TAD and RP while under falsified reputations",
}

ATTACK_ROW_LABELS: dict[str, str] = {
    "no_attack": "no attack", "coordinated_manipulation": "coordinated manipulation",
    "random_manipulation": "random manipulation", "coordinated_bias": "coordinated bias",
    "random_bias": "random bias",
}

#: tab:performTP: what each row of :data:`PERFORMTP_ERROR_M` is, in words (for :data:`VALUES`)
_PERFORMTP_TEXT: dict[str, str] = {
    "no_attack": "stalking scenario, no attacks", "no_detection": "stalking, without TAD",
    "tad": "stalking, TAD", "tad_rp": "stalking, TAD and RP",
    "tad_rp_falsified_reputation": "stalking, TAD and RP under falsified reputations",
}

#: what :data:`VALUES` is made of: ``(label, unit, rows)`` with rows of ``(key, value, text)``;
#: the values the tables above already hold are taken from them, not written again
_PRINTED: tuple[tuple[str, str, tuple[tuple[str, float | tuple[float, float], str], ...]], ...] = (
    ("tab:simuMAGD", "m", (
        ("tab:simuMAGD.magd_error_m", 1.47, "MAGD mean localization error, tab:setup1 scenario"),
        ("tab:simuMAGD.best_fixed_error_m", SIMUMAGD_FIXED_STEP_ERROR_M["1.5"],
         "best fixed step size (α0 = 1.5) mean error"),
        ("tab:simuMAGD.best_fixed_alpha", 1.5, "best fixed initial step size α0"),
        ("tab:simuMAGD.alpha_0.1_error_m", SIMUMAGD_FIXED_STEP_ERROR_M["0.1"],
         "mean error with the smallest fixed step α0 = 0.1"),
    )),
    ("Sec. V-D", "m", (
        ("tab:simuMAGD.reliable_range", (1.4, 3.0), "range of α0 the text calls reliable"),
    )),
    ("tab:performAD", "m", (
        ("tab:performAD.no_attack_m", PERFORMAD_ERROR_M["no_attack"]["none"],
         "mean error without attack, tab:setup2 scenario"),
    )),
    ("tab:performTP", "m", tuple((f"tab:performTP.{k}_m", v, _PERFORMTP_TEXT[k])
                                 for k, v in PERFORMTP_ERROR_M.items())),
    ("fig:ERRinopt_ep", "", (
        ("fig:ERRinopt_ep.optimal_threshold", (0.89, 0.95),
         "range of the optimal TAD confidence threshold ε^t"),
    )),
    ("theorem:crlb", "σ²/N", (
        ("theorem:crlb.factor", 6.0, "closed-form lower bound CRLB ≥ 6σ²/N (eq:CRLBclosed41)"),
    )),
    ("fig:crlb_eva", "", (
        ("fig:crlb_eva.manipulation_knee_p_a", 0.55,
         "rate above which the manipulation CRLB-2 rises steeply (Sec. VI-C)"),
    )),
    ("Sec. VI-D", "", (
        ("fig:concave.optimal_p_d", 0.5, "detection rate at the attacker's optimum (P_d = 1/2)"),
    )),
    ("fig:coverteddist", "m", (
        ("fig:coverteddist.coverage_range", (5.0, 100.0), "coverage range over which σ_M is shown"),
    )),
    ("tab:simuMAGD", "m", tuple((f"tab:simuMAGD.fixed_step_error_m.{k}", v, f"fixed step α0 = {k}")
                                for k, v in SIMUMAGD_FIXED_STEP_ERROR_M.items())),
    ("tab:performAD", "m", tuple((f"tab:performAD.{a}.{d}", v,
                                  f"{ATTACK_ROW_LABELS[a]}, {DETECTOR_LABELS[d]}")
                                 for a, cols in PERFORMAD_ERROR_M.items()
                                 for d, v in cols.items())),
)

VALUES: tuple[PaperValue, ...] = tuple(PaperValue(key, label, v, unit, text)
                                       for label, unit, rows in _PRINTED
                                       for key, v, text in rows)

_BY_KEY = {v.key: v for v in VALUES}


def value(key: str) -> PaperValue:
    """The :class:`PaperValue` with this key (``KeyError`` naming the close keys if absent)."""
    try:
        return _BY_KEY[key]
    except KeyError:
        import difflib

        near = difflib.get_close_matches(key, list(_BY_KEY), n=3)
        raise KeyError(f"no paper value {key!r}; close: {near}") from None


def labels() -> list[str]:
    """Every LaTeX label a value is printed under, sorted."""
    return sorted({v.label for v in VALUES})

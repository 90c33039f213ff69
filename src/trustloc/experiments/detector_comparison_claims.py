"""The paper's claims about ``detector-comparison`` (tab:performAD, fig:taddemo), decided on
the per-run rows (see :mod:`trustloc.experiments._claims`)."""

from __future__ import annotations

from .. import paper
from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "detector-comparison"
ATTACK_ROWS = ("coordinated_manipulation", "random_manipulation", "coordinated_bias",
               "random_bias")


def _runs(ev, attack, detector):
    return ev.series("error_m", attack=attack, detector=detector, noise="paper")


def _label(a):
    return paper.ATTACK_ROW_LABELS.get(a, a.replace("_", " "))


@claim(EXP, "tad-best-detector")
def _dc_best(ev):
    parts = []
    for a in ATTACK_ROWS:
        tad = _runs(ev, a, "tad")
        vs = [(d, difference_verdict(_runs(ev, a, d), tad, f"{paper.DETECTOR_LABELS[d]} − TAD"))
              for d in paper.PERFORMAD_CLAIMED_RANKING if d != "tad"]
        d, v = min(vs, key=lambda kv: kv[1].estimate / kv[1].se if kv[1].se else 0.0)
        parts.append((_label(a), v))
    return combine(parts, "attack rows")


@claim(EXP, "ranking-tad-recursive-wdoc-twdoc")
def _dc_rank(ev):
    rank = paper.PERFORMAD_CLAIMED_RANKING
    series = {(a, d): _runs(ev, a, d) for a in ATTACK_ROWS for d in rank}
    keys, m = run_matrix(series)
    col = {k: i for i, k in enumerate(keys)}
    pairs = [(col[(a, x)], col[(a, y)]) for a in ATTACK_ROWS
             for i, x in enumerate(rank) for y in rank[i + 1:]]

    def count(x):
        mu = x.mean(axis=0)
        return float(sum(mu[i] < mu[j] for i, j in pairs))

    est, lo, hi = bootstrap(m, count)
    n = len(pairs)
    st = decide(holds=lo >= n, fails=hi <= n / 2)
    return Verdict(st, f"{est:.0f} of {n} ordered pairs in the paper's order, 95 % interval "
                       f"[{lo:.0f}, {hi:.0f}]", est, None, (lo, hi), m.shape[0])


@claim(EXP, "tad-lowers-error-every-attack")
def _dc_helps(ev):
    return paired_rows(((_label(a), _runs(ev, a, "none"), _runs(ev, a, "tad"),
                         "no detection − TAD") for a in ATTACK_ROWS), "attack rows")


@claim(EXP, "doc-increases-error-under-bias")
def _dc_doc_bias(ev):
    doc = paper.DETECTOR_LABELS
    return paired_rows(((f"{_label(a)}, {doc[d]}", _runs(ev, a, d), _runs(ev, a, "none"),
                         f"{doc[d]} − no detection")
                        for a in ("coordinated_bias", "random_bias") for d in ("wdoc", "twdoc")),
                       "bias rows × DOC methods")


@claim(EXP, "twdoc-exclusion-counterproductive-under-manipulation")
def _dc_twdoc(ev):
    def rows():
        for a in ("coordinated_manipulation", "random_manipulation"):
            e = get(ev.summary, "all_error_m")[a]
            yield (_label(a), _runs(ev, a, "twdoc"), _runs(ev, a, "wdoc"),
                   f"TWDOC ({e['twdoc']:.2f} m) − WDOC ({e['wdoc']:.2f} m); no detection "
                   f"{e['none']:.2f} m")
    return paired_rows(rows(), "manipulation rows")


@claim(EXP, "no-attack-error-level-matches-paper")
def _dc_level(ev):
    m, se, n = mean_se(_runs(ev, "no_attack", "none"))
    return level_verdict(m, se, paper.PERFORMAD_ERROR_M["no_attack"]["none"], n)


@comparison_table(EXP)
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

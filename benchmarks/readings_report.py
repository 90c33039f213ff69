"""Markdown tables of the readings study (``benchmarks/readings_study.py --docs``).

Writes ``docs/repro/readings.md`` (generated: do not edit by hand) and replaces the block
between ``<!-- readings-study:begin -->`` and ``<!-- readings-study:end -->`` in
``docs/reproduction.md``.
"""

from __future__ import annotations

import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- readings-study:begin -->", "<!-- readings-study:end -->"
IBEGIN, IEND = "<!-- readings-items:begin -->", "<!-- readings-items:end -->"
SHORT = {"holds": "✓", "partly": "½", "does not hold": "✗", "not evaluated": "–"}


def _f(x, nd=2):
    if isinstance(x, bool) or x is None:
        return "–" if x is None else str(x)
    if isinstance(x, (int, float)):
        return "–" if not math.isfinite(x) else f"{x:.{nd}f}"
    return str(x)


def _paper():
    from trustloc import paper

    return paper


def performad_cells(summary: dict) -> dict:
    """{"row|column": ours} for every cell the paper prints in tab:performAD."""
    p = _paper().PERFORMAD_ERROR_M
    e = summary.get("error_m", {})
    return {f"{a}|{d}": e[a][d] for a, cols in p.items() for d in cols
            if d in e.get(a, {})}


def performtp_cells(summary: dict) -> dict:
    p = _paper().PERFORMTP_ERROR_M
    e = summary.get("error_m", {})
    return {k: e[k] for k in p if k in e}


def simumagd_cells(summary: dict) -> dict:
    p = _paper().SIMUMAGD_FIXED_STEP_ERROR_M
    ours = summary.get("fixed_step_error_m", {})
    out = {f"alpha={k}": ours[k] for k in p if k in ours}
    if "magd_error_m" in summary:
        out["magd"] = summary["magd_error_m"]
    return out


def paper_values(table: str) -> dict:
    p = _paper()
    if table == "tab:performAD":
        return {f"{a}|{d}": v for a, cols in p.PERFORMAD_ERROR_M.items()
                for d, v in cols.items()}
    if table == "tab:performTP":
        return dict(p.PERFORMTP_ERROR_M)
    out = {f"alpha={k}": v for k, v in p.SIMUMAGD_FIXED_STEP_ERROR_M.items()}
    out["magd"] = p.value("tab:simuMAGD.magd_error_m").value
    return out


TABLES = {"tab:simuMAGD": ("magd-step-size", simumagd_cells),
          "tab:performAD": ("detector-comparison", performad_cells),
          "tab:performTP": ("reputation-propagation", performtp_cells)}


def mad(ours: dict, paper: dict) -> float:
    d = [abs(ours[k] - paper[k]) for k in paper if k in ours
         and isinstance(ours[k], (int, float)) and math.isfinite(ours[k])]
    return float(sum(d) / len(d)) if d else float("nan")


class _Tables:
    """The table helpers under the names the page code uses."""

    TABLES = TABLES
    paper_values = staticmethod(paper_values)
    mad = staticmethod(mad)


_UNAFFECTED: dict = {}


def run_for(runs: dict, exp_id: str, reading: str):
    """The run of ``exp_id`` under ``reading`` and whether it ran under it; where the
    reading leaves the experiment's configuration unchanged (``unaffected``), the defaults'
    run (the same configuration); otherwise none — never another reading's value."""
    r = runs.get(f"{exp_id}|{reading}")
    if r is not None:
        return r, True
    if reading == "defaults" or exp_id in _UNAFFECTED.get(reading, ()):
        return runs.get(f"{exp_id}|defaults"), False
    return None, False


def claim_counts(runs: dict, reading: str, exps) -> dict:
    c = {"holds": 0, "partly": 0, "does not hold": 0, "not evaluated": 0}
    for e in exps:
        r, _ = run_for(runs, e, reading)
        for cl in (r or {}).get("claims", []):
            c[cl["status"]] += 1
    return c


class _PaperAD(dict):
    """tab:performAD as the paper prints it (read when first used)."""

    def __missing__(self, key):
        self.update(_paper().PERFORMAD_ERROR_M)
        return dict.__getitem__(self, key)


PAD = _PaperAD()


def _closest(st: dict) -> dict:
    """The strength-study entry closest to the paper's no-detection manipulation rows."""
    c, r = PAD["coordinated_manipulation"]["none"], PAD["random_manipulation"]["none"]
    return min(st.values(), key=lambda v: abs(v["coordinated_manipulation"] - c)
               + abs(v["random_manipulation"] - r))


def write_docs(store: dict, readings, *, quick: bool = False,
               source: str = "benchmarks/results/readings_study.json",
               write: bool = True, root: Path = ROOT) -> dict:
    """Render ``docs/repro/readings.md`` and the two blocks of ``docs/reproduction.md`` from
    the study's ``store``; write them unless ``write=False``. Returns ``{relative path:
    text}`` (``tests/test_docblocks.py`` compares them with the pages)."""
    rs = _Tables
    runs = store["runs"]
    _UNAFFECTED.clear()
    _UNAFFECTED.update(store.get("unaffected", {}))
    exps = sorted({k.split("|")[0] for k in runs})
    names = ["defaults"] + [r.name for r in readings
                            if any(k.endswith(f"|{r.name}") for k in runs)]
    docs = {r.name: r.doc for r in readings}
    lines = ["# Readings study: every claim under each reading (generated)", "",
             "Generated by `python benchmarks/readings_study.py --docs` from "
             f"`{source}`; do not edit by hand. "
             + ("**Quick run (few repetitions): numbers are noisy.**" if quick else
                "Monte-Carlo counts: each experiment's own (paper-scale) defaults except the "
                "overrides listed under \"Runs\" at the end (fewer runs for the costliest "
                "experiments and for the alternative readings)."),
             "", "Each reading changes only the fields it names and is run on every "
             "experiment whose configuration it changes; an experiment whose configuration "
             "it leaves as it is has the defaults' result (the same configuration), and a "
             "cell no run measured is shown as –: no value is carried over from another "
             "reading. Verdicts are each run's claims.json (the claims declared beside each "
             "experiment, decided by their rules on the per-run rows): ✓ holds, "
             "½ partly, ✗ does not hold, – not evaluated.", ""]
    # --- readings -----------------------------------------------------------------------
    lines += ["## The readings", "", "| reading | what it changes |", "|---|---|",
              "| defaults | the package defaults (MAGD `gradient=\"l1\"`, TAD "
              "`cdf_reading=\"two_sided\"`, ADMM `stopping=\"residuals\"`, everything else "
              "as documented in docs/reproduction.md) |"]
    for n in names[1:]:
        lines.append(f"| {n} | {docs.get(n, '')} |")
    lines.append("")
    # --- overview -----------------------------------------------------------------------
    pv = {t: rs.paper_values(t) for t in rs.TABLES}
    lines += ["## Overview: claims holding and deviation from the paper's tables", "",
              "| reading | claims ✓ | ½ | ✗ | – | MAD tab:simuMAGD (m) | MAD tab:performAD (m) "
              "| MAD tab:performTP (m) |", "|---|---|---|---|---|---|---|---|"]
    for n in names:
        c = claim_counts(runs, n, exps)
        mads = []
        for t, (eid, _) in rs.TABLES.items():
            r, _ = run_for(runs, eid, n)
            cells = ((r or {}).get("table") or {}).get("cells", {})
            mads.append(_f(rs.mad(cells, pv[t])))
        lines.append(f"| {n} | {c['holds']} | {c['partly']} | {c['does not hold']} | "
                     f"{c['not evaluated']} | " + " | ".join(mads) + " |")
    lines.append("")
    # --- paper tables --------------------------------------------------------------------
    for t, (eid, _) in rs.TABLES.items():
        cols = [n for n in names if run_for(runs, eid, n)[1] or n == "defaults"]
        lines += [f"## `{t}` ({eid}): paper beside ours per reading", "",
                  "| cell | paper | " + " | ".join(cols) + " |",
                  "|---|---|" + "---|" * len(cols)]
        for k, p in pv[t].items():
            row = [k.replace("|", " / "), _f(p)]
            for n in cols:
                r, _ = run_for(runs, eid, n)
                row.append(_f(((r or {}).get("table") or {}).get("cells", {}).get(k)))
            lines.append("| " + " | ".join(row) + " |")
        row = ["**mean absolute deviation**", ""]
        for n in cols:
            r, _ = run_for(runs, eid, n)
            row.append(_f(rs.mad(((r or {}).get("table") or {}).get("cells", {}), pv[t])))
        lines += ["| " + " | ".join(row) + " |", ""]
    # --- claims per experiment -------------------------------------------------------------
    lines += ["## Every claim per reading", "",
              "Columns: the readings that change the experiment (the others equal the "
              "defaults). The reason under the defaults is the registry's own text.", ""]
    for e in exps:
        r0 = runs.get(f"{e}|defaults") or {}
        cls = r0.get("claims", [])
        if not cls:
            continue
        cols = ["defaults"] + [n for n in names[1:] if f"{e}|{n}" in runs]
        lines += [f"### {e}", "", "| claim (label) | " + " | ".join(cols)
                  + " | reason (defaults) |", "|---|" + "---|" * (len(cols) + 1)]
        for i, c in enumerate(cls):
            row = [f"{c['text']} (`{c['label']}`)"]
            for n in cols:
                rr = runs[f"{e}|{n}"].get("claims", [])
                row.append(SHORT.get(rr[i]["status"], "?") if i < len(rr) else "?")
            row.append(c["reason"].replace("|", "/"))
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    # --- item-specific numbers -----------------------------------------------------------
    lines += _specific(runs, names)
    st = store.get("strength")
    if st:
        lines += ["## Manipulation law and strength, no detection (tab:performAD rows)", "",
                  f"Paper: coordinated {_f(PAD['coordinated_manipulation']['none'])} m, random "
                  f"{_f(PAD['random_manipulation']['none'])} m, no attack "
                  f"{_f(PAD['no_attack']['none'])} m. "
                  "`zero_mean`: p̃ ~ U(−σ̃_M, σ̃_M) per axis; `zero_mean_printed_width`: "
                  "U(−σ̃²_M/6, σ̃²_M/6); hold: offset redrawn per step or held per 10-step "
                  "frame. Two blocks of runs each (half of the defaults').", "",
                  "| law | hold | σ̃²_M (m²) | coordinated (m) | random (m) | no attack (m) |",
                  "|---|---|---|---|---|---|"]
        for v in st.values():
            lines.append(f"| {v['law']} | {v['hold']} | {v['sigma_m2']:g} | "
                         f"{_f(v['coordinated_manipulation'])} | "
                         f"{_f(v['random_manipulation'])} | {_f(v['no_attack'])} |")
        best = _closest(st)
        lines += ["", f"Closest to the paper's {_f(PAD['coordinated_manipulation']['none'])} / "
                  f"{_f(PAD['random_manipulation']['none'])} m: `{best['law']}`, "
                  f"`{best['hold']}`, σ̃²_M = {best['sigma_m2']:g} m² "
                  f"({_f(best['coordinated_manipulation'])} / "
                  f"{_f(best['random_manipulation'])} m).", ""]
    lines += ["## Runs: the overrides of each (experiment, reading)", "",
              "Everything not listed is the experiment's default configuration (`trustloc "
              "config show ID`); root seed 0 for every run.", "",
              "| experiment | reading | overrides |", "|---|---|---|"]
    for k in sorted(runs):
        e, n = k.split("|")
        sets = runs[k].get("sets", {})
        txt = ", ".join(f"`{a}={b}`" for a, b in sets.items()) or "–"
        lines.append(f"| {e} | {n} | {txt} |")
    lines.append("")
    secs = sum(x for x in [r.get("seconds", 0) for r in runs.values()]
               + [v.get("seconds", 0) for v in (st or {}).values()]
               if isinstance(x, (int, float)) and math.isfinite(x))
    lines += [f"Wall time of the runs whose time was recorded (one study process, one worker, "
              f"on the shared 2-core machine with other work beside it; runs collected from "
              f"disk or resumed from stored cells count only what they ran): "
              f"{secs / 60:.0f} min.", ""]
    out = {"docs/repro/readings.md": "\n".join(lines)}
    best = _closest(st) if st else None
    block = _write_block(runs, names, exps, pv, rs, best, root=root)
    if block is not None:
        out["docs/reproduction.md"] = block
    if write:
        for rel, text in out.items():
            (root / rel).write_text(text)
    return out


def _specific(runs, names) -> list[str]:
    out = ["## Numbers behind items 2–6", ""]
    rows = []
    for n in names:
        r = runs.get(f"threshold-sweep|{n}")
        if r:
            o = r["summary_keys"].get("optimal_threshold", {})
            b = r["summary_keys"].get("baseline_error_m", {})
            rows.append(f"| {n} | {_f(o.get('bias'))} | {_f(o.get('manipulation'))} | "
                        f"{_f(b.get('no_tad_bias'))} | {_f(b.get('no_tad_manipulation'))} |")
    if rows:
        lo, hi = _paper().value("fig:ERRinopt_ep.optimal_threshold").value
        out += [f"Optimal ε^t (`threshold-sweep`, paper [{lo:g}, {hi:g}]):", "",
                "| reading | bias | manipulation | no TAD, bias (m) | no TAD, manip. (m) |",
                "|---|---|---|---|---|", *rows, ""]
    rows = []
    for n in names:
        r = runs.get(f"attack-effectiveness|{n}")
        if not r:
            continue
        for m in ("bias", "manipulation"):
            d = r["summary_keys"].get(m, {})
            if not d:
                continue
            rows.append(f"| {n} | {m} | " + ", ".join(_f(v) for v in d.get("a_t", [])[1:])
                        + " | " + ", ".join(_f(v) for v in d.get("e_no_detection_m", [])[1:])
                        + " | " + ", ".join(_f(v) for v in d.get("e_d_tad_m", [])[1:])
                        + " | " + ", ".join(_f(v) for v in d.get("e_d_model_m", [])[1:])
                        + " | " + ", ".join(_f(v) for v in d.get("p_d_tad_evaluated", [])[1:])
                        + " |")
    if rows:
        out += ["E, E_d and the paper's model E(1 − P_d) (`attack-effectiveness`, p_a = 0.14; "
                "P_d over the evaluated steps):", "",
                "| reading | mode | A_t | E (m) | E_d simulated (m) | E(1 − P_d) (m) | P_d |",
                "|---|---|---|---|---|---|---|", *rows, ""]
    rows = []
    for n in names:
        r = runs.get(f"optimal-attack|{n}")
        if not r:
            continue
        for m in ("bias", "manipulation"):
            for pk, d in r["summary_keys"].get(m, {}).items():
                rows.append(f"| {n} | {m} | {pk} | {_f(d.get('optimal_attack_parameter'), 1)}"
                            f" | {_f(d.get('p_d_at_optimum'))} | "
                            f"{_f(d.get('model_optimal_attack_parameter'), 1)} | "
                            f"{_f(d.get('model_p_d_at_optimum'))} |")
    if rows:
        out += ["Attacker's optimum (`optimal-attack`): argmax of the simulated E_d beside the "
                "argmax of the paper's model E(1 − P_d):", "",
                "| reading | mode | p_a | A_t* simulated | P_d there | A_t* of the model | "
                "P_d there |", "|---|---|---|---|---|---|---|", *rows, ""]
    rows = []
    for n in names:
        r = runs.get(f"crlb-attacks|{n}")
        if r:
            c = r["summary_keys"].get("claims", {})
            j = c.get("jamming_sim_over_crlb2") or []
            rows.append(f"| {n} | {', '.join(_f(v) for v in j)} | "
                        f"{_f(c.get('manipulation_knee_p_a'))} | "
                        f"{_f(c.get('bias_crlb2_linear_r2'), 3)} |")
    if rows:
        out += ["`crlb-attacks`: simulated jamming RMSE / √CRLB-2 per p_a (0.15 … 0.65), the "
                "manipulation knee (p_a farthest below the chord, m²), bias R²:", "",
                "| reading | jamming / CRLB-2 | knee p_a | bias R² |", "|---|---|---|---|",
                *rows, ""]
    rows = []
    for n in names:
        r = runs.get(f"crlb-altitude|{n}")
        if r:
            for k, v in r["summary_keys"].get("scaled_by_reading", {}).items():
                rows.append(f"| {n} | {k} | {_f(v['range_over_benchmark_n30'][0], 3)}–"
                            f"{_f(v['range_over_benchmark_n30'][1], 3)} | "
                            f"{v['below_9sigma2_over_n']} |")
            break
    if rows:
        out += ["`crlb-altitude`: scaled CRLB / benchmark at N = 30 over R_z = 3 … 29 m, and "
                "the number of (R_z, N) cells below the 9σ²/N floor:", "",
                "| run | scaled reading | ratio range | cells below 9σ²/N |", "|---|---|---|---|",
                *rows, ""]
    rows = []
    for n in names:
        r = runs.get(f"spatial-distribution|{n}")
        if r:
            d = r["summary_keys"].get("degradation_ratio", {})
            rows.append(f"| {n} | " + " | ".join(_f(d.get(k)) for k in
                                                 ("ls", "wls", "l1", "gd", "gn", "crlb",
                                                  "crlb_printed", "crlb_stretched")) + " |")
    if rows:
        out += ["`spatial-distribution` (fig:errorsp): error at R_z = 3 m over R_z = 29 m:", "",
                "| reading | LS | WLS | LN-1 | GD | GN | √CRLB | scaled, printed | "
                "scaled, stretched |", "|---|---|---|---|---|---|---|---|---|", *rows, ""]
    return out


def _write_block(runs, names, exps, pv, rs, strength_best=None, root: Path = ROOT):
    path = root / "docs" / "reproduction.md"
    text = path.read_text()
    if BEGIN not in text or END not in text:
        return None
    b = [BEGIN, "",
         "| reading | claims hold | partly | do not hold | MAD tab:simuMAGD | "
         "MAD tab:performAD | MAD tab:performTP |", "|---|---|---|---|---|---|---|"]
    for n in names:
        c = claim_counts(runs, n, exps)
        mads = []
        for t, (eid, _) in rs.TABLES.items():
            r, _ = run_for(runs, eid, n)
            mads.append(_f(rs.mad(((r or {}).get("table") or {}).get("cells", {}), pv[t])))
        b.append(f"| {n} | {c['holds']} | {c['partly']} | {c['does not hold']} | "
                 + " | ".join(mads) + " |")
    b += ["", "MAD: mean absolute deviation from the values the paper prints, over the cells "
          "of the table (m). Claim counts over every registered claim of every experiment "
          "(a claim true by construction is not counted).", ""]
    # claims per experiment: before → now
    b += ["### Every claim: before this study → now", "",
          "| experiment | claim (label) | before | now | why (now) |", "|---|---|---|---|---|"]
    for e in exps:
        now = (runs.get(f"{e}|defaults") or {}).get("claims", [])
        bef, _ = run_for(runs, e, "before")
        bef = (bef or {}).get("claims", [])
        for i, c in enumerate(now):
            bs = SHORT.get(bef[i]["status"], "?") if i < len(bef) else "?"
            b.append(f"| {e} | {c['text']} (`{c['label']}`) | {bs} | "
                     f"{SHORT.get(c['status'], '?')} | {c['reason'].replace('|', '/')} |")
    b.append("")
    for t, (eid, _) in rs.TABLES.items():
        now, _ = run_for(runs, eid, "defaults")
        bef, _ = run_for(runs, eid, "before")
        cn = ((now or {}).get("table") or {}).get("cells", {})
        cb = ((bef or {}).get("table") or {}).get("cells", {})
        b += [f"### `{t}`: paper, before, now (m)", "", "| cell | paper | before | now |",
              "|---|---|---|---|"]
        for k, p in pv[t].items():
            if t == "tab:simuMAGD" and k not in ("alpha=0.1", "alpha=0.5", "alpha=1.0",
                                                 "alpha=1.5", "alpha=2.0", "alpha=2.5",
                                                 "magd"):
                continue     # every α is in repro/readings.md; the MAD covers all of them
            b.append(f"| {k.replace('|', ' / ').replace('_', ' ')} | {_f(p)} | "
                     f"{_f(cb.get(k))} | {_f(cn.get(k))} |")
        b += [f"| **mean absolute deviation** | | {_f(rs.mad(cb, pv[t]))} | "
              f"{_f(rs.mad(cn, pv[t]))} |", ""]
    b += ["(Generated by `benchmarks/readings_study.py --docs`; every cell, claim and "
          "reading in [`repro/readings.md`](repro/readings.md).)", "", END]
    i, j = text.index(BEGIN), text.index(END) + len(END)
    text = text[:i] + "\n".join(b) + text[j:]
    if IBEGIN in text and IEND in text:
        i, j = text.index(IBEGIN), text.index(IEND) + len(IEND)
        text = text[:i] + "\n".join([IBEGIN, ""] + _items(runs, strength_best) + ["", IEND]) \
            + text[j:]
    return text


def _get(runs, key, *path):
    r = runs.get(key)
    cur = r
    for p in path:
        if not isinstance(cur, dict) or p not in cur:
            return None
        cur = cur[p]
    return cur


def _cells(runs, key):
    return _get(runs, key, "table", "cells") or {}


def _items(runs, strength_best=None) -> list[str]:
    """One bullet per issue-10 item, its numbers read from the recorded runs."""
    rs = _Tables
    out = []
    pv = {t: rs.paper_values(t) for t in rs.TABLES}
    # 1 gradient
    m1, m2 = _cells(runs, "magd-step-size|defaults"), _cells(runs, "magd-step-size|gradient=l2")
    bf1 = _get(runs, "magd-step-size|defaults", "summary_keys", "best_fixed_step") or {}
    n1 = _get(runs, "magd-step-size|defaults", "summary_keys", "magd_error_by_n_anchors_m") or {}
    b1 = _get(runs, "magd-step-size|defaults", "summary_keys",
              "best_fixed_error_by_n_anchors_m") or {}
    worse = [k for k in n1 if k in b1 and n1[k] >= b1[k]]
    bf2 = _get(runs, "magd-step-size|gradient=l2", "summary_keys", "best_fixed_step") or {}
    a1, a2 = _cells(runs, "detector-comparison|defaults"), _cells(runs,
                                                                  "detector-comparison|gradient=l2")
    out.append(
        "1. **MAGD's descent direction** (`MAGDParams.gradient`). The text states the loss "
        "three times — the MLE of `eq:optimize`, the GD of Sec. V-A (g = −∇f of that cost) "
        "and \"the primary object of GD is to minimize the loss function f = Σ|‖p°_n − p_k‖ − "
        "d°_kn|\" (Sec. V-C) — and Step 2 reduces the step when D̄, a weighted mean absolute "
        "residual, rises; only `alg:MAGD` / `eq:MAGDref` print the residual-weighted G, the "
        "gradient of an L2 loss. The default follows the text: `\"l1\"`. Its price and gain: "
        f"`tab:simuMAGD` MAGD {_f(m1.get('magd'))} m against the best fixed step "
        f"{_f(bf1.get('error_m'))} m (α0 = {_f(bf1.get('alpha'), 1)}) under `l1`, "
        f"{_f(m2.get('magd'))} against {_f(bf2.get('error_m'))} m under `l2` (paper "
        f"{_f(pv['tab:simuMAGD']['magd'])} against "
        f"{_f(_paper().value('tab:simuMAGD.best_fixed_error_m').value)} m); under `l1` MAGD "
        "is not below the best fixed step at n_a = "
        + (", ".join(sorted(worse, key=int)) or "none")
        + " (the paired verdicts: the claims table above); "
        "`tab:performAD` no-detection manipulation rows "
        f"{_f(a1.get('coordinated_manipulation|none'))} / "
        f"{_f(a1.get('random_manipulation|none'))} m under `l1`, "
        f"{_f(a2.get('coordinated_manipulation|none'))} / "
        f"{_f(a2.get('random_manipulation|none'))} m under `l2` (paper "
        f"{_f(PAD['coordinated_manipulation']['none'])} / "
        f"{_f(PAD['random_manipulation']['none'])} m), "
        f"mean absolute deviation over the 21 cells {_f(rs.mad(a1, pv['tab:performAD']))} "
        f"against {_f(rs.mad(a2, pv['tab:performAD']))} m; but `tab:performTP`'s TAD row "
        f"(stalking, paper {_f(pv['tab:performTP']['tad'])} m) is "
        f"{_f(_cells(runs, 'reputation-propagation|defaults').get('tad'))} m under `l1` against "
        f"{_f(_cells(runs, 'reputation-propagation|gradient=l2').get('tad'))} m under `l2` — "
        "with the stalkers around the victim the L1 direction follows their majority and TAD "
        "then distrusts the honest links; what decides `tab:performTP` is when the attacks "
        "start (item 3).")
    lo, hi = _paper().value("fig:ERRinopt_ep.optimal_threshold").value
    ts_runs = (_get(runs, "threshold-sweep|defaults", "sets") or {}).get("runs")
    # 2 CDF
    t1 = _get(runs, "threshold-sweep|defaults", "summary_keys", "optimal_threshold") or {}
    t2 = _get(runs, "threshold-sweep|cdf=one_sided", "summary_keys", "optimal_threshold") or {}
    a3 = _cells(runs, "detector-comparison|cdf=one_sided")
    out.append(
        "2. **TAD's CDF** (`TADParams.cdf_reading`). `alg:TDAD` evaluates the CDF of Ê, "
        "which it defines as an absolute value, so ξ is the CDF of a folded normal: "
        "`\"two_sided\"`, now the default, decided by the text. The threshold sweep "
        f"(`fig:ERRinopt_ep`, paper [{lo:g}, {hi:g}]; "
        + (f"`runs = {ts_runs}` here, fewer than the experiment's default" if ts_runs else
           "the experiment's default runs") + ") puts the optimum at "
        f"{_f(t1.get('bias'))} (bias) / {_f(t1.get('manipulation'))} (manipulation) "
        f"two-sided and at {_f(t2.get('bias'))} / {_f(t2.get('manipulation'))} one-sided — "
        "the error curves are flat near the optimum, so the sweep barely separates the "
        "readings; "
        "`tab:performAD` "
        f"MAD {_f(rs.mad(a1, pv['tab:performAD']))} m two-sided, "
        f"{_f(rs.mad(a3, pv['tab:performAD']))} m one-sided.")
    # 3 exclusion
    e0 = _get(runs, "attack-effectiveness|defaults", "summary_keys") or {}
    ex = _get(runs, "attack-effectiveness|exclusion", "summary_keys") or {}

    def ed(d, m):
        v = (d.get(m) or {}).get("e_d_tad_m") or []
        return ", ".join(_f(x) for x in v[1:]) if v else "–"

    def pde(d, m):
        v = (d.get(m) or {}).get("p_d_tad_evaluated") or []
        w = (d.get(m) or {}).get("p_d_tad") or []
        return (f"{_f(min(w[1:]) if w[1:] else None)}–{_f(max(w[1:]) if w[1:] else None)} "
                f"over all steps, {_f(min(v[1:]) if v[1:] else None)}–"
                f"{_f(max(v[1:]) if v[1:] else None)} over the evaluated ones")

    out.append(
        "3. **Detection as exclusion, and when the attacks start** "
        "(`TADParams.exclude_flagged`, "
        "`SecurityScenario.attack_start_step`). `eq:atkeffectivesness2` counts "
        "N(1 − p_a P_d − P_f) usable links, i.e. treats a detected link as excluded, while "
        "`alg:TDAD` only lowers its reputation; the defaults keep the algorithm as printed and "
        "attacks from the first step. E_d under TAD over the A_t grid (`attack-effectiveness`, "
        f"p_a = 0.14): bias {ed(e0, 'bias')} m by default, {ed(ex, 'bias')} m with flagged "
        f"links excluded and attacks after the first estimate; manipulation "
        f"{ed(e0, 'manipulation')} m against {ed(ex, 'manipulation')} m. TAD's P_d, bias: "
        f"{pde(e0, 'bias')} (the unevaluated first step caps the former). The paper's model "
        "E(1 − P_d) is reported beside the simulated curves (`e_d_model_m`). "
        "**`tab:performTP` is decided by `attack_start_step`, not by the exclusion.** TAD / "
        "TAD + RP / TAD + RP under falsified reputations: "
        + " / ".join(_f(_cells(runs, "reputation-propagation|attack_start=1").get(k)) for k in
                     ("tad", "tad_rp", "tad_rp_falsified_reputation"))
        + " m with `attack_start_step = 1` alone, "
        + " / ".join(_f(_cells(runs, "reputation-propagation|exclude_flagged").get(k)) for k in
                     ("tad", "tad_rp", "tad_rp_falsified_reputation"))
        + " m with the exclusion alone, "
        + " / ".join(_f(_cells(runs, "reputation-propagation|exclusion").get(k)) for k in
                     ("tad", "tad_rp", "tad_rp_falsified_reputation"))
        + " m with both (paper "
        + " / ".join(_f(pv["tab:performTP"].get(k)) for k in
                     ("tad", "tad_rp", "tad_rp_falsified_reputation"))
        + " m; defaults "
        + " / ".join(_f(_cells(runs, "reputation-propagation|defaults").get(k)) for k in
                     ("tad", "tad_rp", "tad_rp_falsified_reputation"))
        + " m). Why: under the defaults the attacks start at step 0, before TAD has an "
        "estimate to test the messages against, and the first estimate is captured and never "
        "recovers — the per-step curves of the recorded runs in the next section show it."
        " The default stays as `alg:TDAD` prints it: Sec. VII sets TAD apart from TWDOC "
        "precisely because TWDOC \"filters detected anomalies ... before applying them in "
        "localization\", and calls that practice counterproductive.")
    # 4 attack laws
    j0 = _get(runs, "crlb-attacks|defaults", "summary_keys", "claims",
              "jamming_sim_over_crlb2") or []
    j1 = _get(runs, "crlb-attacks|jamming=zero_mean", "summary_keys", "claims",
              "jamming_sim_over_crlb2") or []
    hf = _cells(runs, "detector-comparison|manipulation_hold=per_frame")
    out.append(
        "4. **Attack laws** (`AttackConfig.manipulation_hold`, `jamming_reading`). Jamming: "
        "the printed d̃ ~ U(0, σ̃²_J) has mean σ̃²_J/2 = 4 m and acts as a bias; simulated "
        "jamming RMSE / √CRLB-2 over p_a = 0.15 … 0.65 is "
        f"{_f(min(j0) if j0 else None)}–{_f(max(j0) if j0 else None)} as printed and "
        f"{_f(min(j1) if j1 else None)}–{_f(max(j1) if j1 else None)} with a zero-mean "
        "offset of the same variance (the paper: simulated jamming below CRLB-2). "
        "Manipulation held per 10-step frame: no-detection rows "
        f"{_f(hf.get('coordinated_manipulation|none'))} / "
        f"{_f(hf.get('random_manipulation|none'))} m (redrawn per step: "
        f"{_f(a1.get('coordinated_manipulation|none'))} / "
        f"{_f(a1.get('random_manipulation|none'))} m). "
        + (f"The paper's weak manipulation effect "
           f"({_f(PAD['coordinated_manipulation']['none'])} / "
           f"{_f(PAD['random_manipulation']['none'])} m without detection) is met "
           f"at σ̃²_M ≈ {strength_best['sigma_m2']:g} m² (`{strength_best['law']}`, "
           f"`{strength_best['hold']}`: {_f(strength_best['coordinated_manipulation'])} / "
           f"{_f(strength_best['random_manipulation'])} m), not at the printed 600 m²; "
           if strength_best else "")
        + "the strength scan is in [`repro/readings.md`](repro/readings.md). Both defaults "
        "stay as printed / per step.")
    # 5 scaled
    sb = _get(runs, "crlb-altitude|defaults", "summary_keys", "scaled_by_reading") or {}

    def rng_(k):
        v = (sb.get(k) or {}).get("range_over_benchmark_n30")
        return f"{_f(v[0], 3)}–{_f(v[1], 3)}" if v else "–"

    out.append(
        "5. **Scaled CRLB** (`bounds.fim_scaled(reading=)`). Scaled / benchmark at N = 30 over "
        f"R_z = 3 … 29 m: {rng_('printed')} with `eq:scalemat` as printed (below the 9σ²/N "
        f"floor in {(sb.get('printed') or {}).get('below_9sigma2_over_n', '–')} of the "
        "(R_z, N) cells — it cannot equal the benchmark), "
        f"{rng_('stretched')} with s applied to every altitude difference (below the floor in "
        f"{(sb.get('stretched') or {}).get('below_9sigma2_over_n', '–')}). `fig:crlbscale`'s "
        "claim holds under the stretched reading only; both are reported in `crlb-altitude` "
        "and `spatial-distribution`, the printed one stays the default (it is what the paper "
        "prints).")
    # 6 ADMM
    d0 = _get(runs, "spatial-distribution|defaults", "summary_keys", "degradation_ratio") or {}
    d1 = _get(runs, "spatial-distribution|admm=slack_change", "summary_keys",
              "degradation_ratio") or {}
    out.append(
        "6. **LN-1's ADMM** (`ADMMParams.stopping`). With the standard primal/dual-residual "
        "rule (tested against an LP solve at K_max = 300, ρ = 0.3, θ_LN = 1e-3) the error ratio "
        f"R_z = 3 m over 29 m (`fig:errorsp`) is LN-1 {_f(d0.get('l1'))}, WLS "
        f"{_f(d0.get('wls'))}, LS {_f(d0.get('ls'))}, GD {_f(d0.get('gd'))} "
        f"(former stopping: LN-1 {_f(d1.get('l1'))}): LN-1 is on par with WLS in absolute "
        "error with a slightly lower sensitivity ratio, clearly less sensitive than LS — the "
        "claim \"LN-1 exhibited lower sensitivity\" holds against LS, only marginally "
        "against WLS.")
    # 7 claims re-judged
    kn = _get(runs, "crlb-attacks|defaults", "summary_keys", "claims", "manipulation_knee_p_a")
    oa = _get(runs, "optimal-attack|defaults", "summary_keys") or {}
    parts = []
    for m in ("bias", "manipulation"):
        for pk, d in (oa.get(m) or {}).items():
            parts.append(f"{m} p_a = {pk}: search A_t* = {_f(d.get('optimal_attack_parameter'), 1)}"
                         f" (P_d {_f(d.get('p_d_at_optimum'))}), model "
                         f"{_f(d.get('model_optimal_attack_parameter'), 1)} "
                         f"(P_d {_f(d.get('model_p_d_at_optimum'))})")
    out.append(
        "7. **Claims re-judged.** The manipulation CRLB-2 knee holds qualitatively: the point "
        f"farthest below the chord is p_a = {_f(kn)} (paper: steep beyond 55 %). The bias "
        "CRLB-2's linearity is true by construction of Sec. VI-C's linear reading and is not "
        "counted as reproduced. The attacker's optimum: " + "; ".join(parts)
        + " — neither sits at P_d = 1/2; the derivation's failing step is given under "
        "\"Known deviations\" below.")
    return out

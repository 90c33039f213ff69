"""Generated blocks of the documentation, computed from a recorded full run.

The numbers the docs state about our results are never typed by hand: each sits in a
generated block whose text this module computes from the run recorded in the repository
(``docs/repro/full-run/<id>/{summary.json,claims.json}``, :data:`RECORDED`).
``benchmarks/refresh_docs.py`` rewrites every block in one command; ``tests/test_docblocks.py``
fails when a block differs from what the recorded run gives (a number edited by hand, or a
run recorded without refreshing the docs).

Two kinds of block, both HTML comments (invisible in the rendered page):

* a block of lines, for tables::

      <!-- gen:NAME ARG ... -->
      ...generated...
      <!-- /gen:NAME -->

  ``NAME`` is one of :data:`BLOCKS`: ``claims-table`` (every claim: paper's claim, ours
  ± SE, rule, verdict), ``claims EXP`` (one experiment's claims), ``headline`` (the README's
  table of key numbers beside the paper's), ``verdict-counts``, ``curve EXP CONFIG ...``
  (a recorded per-step curve, ``curves.json``), ``performad`` / ``performtp`` (the paper's
  security tables beside ours ± SE), ``simumagd``, ``errorsp``, ``bench``, ``soak``,
  ``series EXP LABEL=X LABEL=PATH ...`` (recorded curves against one grid), ``simulate``,
  ``realattack``, ``realrssi``, ``remoteid``, ``throughput`` (recorded runs of
  ``benchmarks/records/``);
* an inline value inside a sentence::

      MAGD's mean error is <!-- v:magd-step-size:magd_error_m:.2f -->1.71<!-- /v --> m

  ``v:EXP:PATH[:FORMAT]`` a number of the summary (``PATH`` dotted, ``|`` where a key holds a
  dot, an integer part indexes a list; ``FORMAT`` a Python format spec, default ``.2f``;
  ``v:@RECORD:PATH`` reads ``benchmarks/records/RECORD`` instead); ``c:EXP:CLAIM:FIELD`` a
  field of a claim (``verdict``, ``estimate``, ``se``, ``pm`` = estimate ± SE with the unit,
  ``interval``, ``n``); ``p:KEY[:FORMAT]`` a value the paper prints (:func:`trustloc.paper.value`).
"""

from __future__ import annotations

import json
import re
import statistics
from pathlib import Path

from .. import paper
from ..errors import InputError
from ..experiments._claims import STATUSES, get, is_num
from .text import estimate_text

#: where the recorded full run lives, relative to the repository root
RECORDED = Path("docs") / "repro" / "full-run"
#: the pages whose blocks are generated (relative to the repository root)
PAGES = ("README.md", "docs/*.md", "docs/repro/*.md", "docs/guide/*.md")

_BLOCK = re.compile(r"(<!-- gen:(?P<name>[a-z-]+)(?P<args>[^>]*?) -->\n)(?P<body>.*?)"
                    r"(<!-- /gen:(?P=name) -->)", re.S)
_INLINE = re.compile(r"(<!-- (?P<kind>[vcp]):(?P<spec>[^>]*?) -->)(?P<body>.*?)(<!-- /v -->)")


class Recorded:
    """The recorded run: every experiment's summary, claims and curves, read once."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise InputError(f"The recorded run {str(self.folder)!r} must be a folder with "
                             f"<id>/summary.json and <id>/claims.json. Got none.")
        self._cache: dict = {}

    def _load(self, exp_id: str, name: str):
        key = (exp_id, name)
        if key not in self._cache:
            p = self.folder / exp_id / name
            if not p.is_file():
                raise InputError(f"The recorded run lacks {exp_id}/{name} ({p}).")
            self._cache[key] = json.loads(p.read_text(encoding="utf-8"))
        return self._cache[key]

    def summary(self, exp_id: str) -> dict:
        return self._load(exp_id, "summary.json")

    def claims(self, exp_id: str) -> list[dict]:
        return self._load(exp_id, "claims.json")

    def curves(self, exp_id: str) -> dict:
        return self._load(exp_id, "curves.json")

    def experiments(self) -> list[str]:
        return sorted(p.parent.name for p in self.folder.glob("*/claims.json"))

    def bench(self, name: str) -> dict:
        """A benchmark record of the repository (``benchmarks/records/NAME``, the JSON that
        ``trustloc bench --json`` writes)."""
        key = ("<bench>", name)
        if key not in self._cache:
            root = self.folder.resolve().parents[2]       # docs/repro/full-run -> the root
            p = root / "benchmarks" / "records" / name
            if not p.is_file():
                raise InputError(f"The benchmark record {name!r} is not in "
                                 f"benchmarks/records ({p}).")
            self._cache[key] = json.loads(p.read_text(encoding="utf-8"))
        return self._cache[key]


# ------------------------------------------------------------------------------------------
# formatting
def _fmt(x, spec: str = ".2f") -> str:
    if is_num(x):
        return format(x, spec)
    return "–" if x is None else str(x)


def pm(c: dict) -> str:
    """A claim's estimate: ``+0.012 ± 0.045 m`` (a paired difference, signed),
    ``3.1 [2.5, 3.8]``, or ``–``."""
    return estimate_text(c, signed=c.get("statistic") == "paired_difference")


def _cell(text: str) -> str:
    return str(text).replace("|", "/").replace("\n", " ")


# ------------------------------------------------------------------------------------------
# blocks
def block_claims(rec: Recorded, exp_ids=None, *, reasons: bool = False) -> list[str]:
    """A table of claims: experiment, claim, label, ours (estimate ± SE), rule, verdict."""
    ids = list(exp_ids) if exp_ids else rec.experiments()
    head = ["| experiment | claim (`id`) | label | ours | rule | verdict |"
            + (" reason |" if reasons else ""),
            "|---|---|---|---|---|---|" + ("---|" if reasons else "")]
    rows = []
    for e in ids:
        for c in rec.claims(e):
            claim = c["text"].split(' (paper: "')[0]
            n = "" if c.get("n") is None else f" (n = {c['n']})"
            rows.append(f"| {e} | {_cell(claim)} (`{c['id']}`) | `{_cell(c['label'])}` | "
                        f"{_cell(pm(c))}{n} | {_cell(c['rule'])} | **{c['verdict']}** |"
                        + (f" {_cell(c['reason'])} |" if reasons else ""))
    return head + rows


def block_verdict_counts(rec: Recorded) -> list[str]:
    counts = {s: 0 for s in STATUSES}
    for e in rec.experiments():
        for c in rec.claims(e):
            counts[c["verdict"]] += 1
    total = sum(counts.values())
    plural = {"holds": "hold", "does not hold": "do not hold", "partly": "hold partly",
              "not evaluated": "not evaluated"}
    return [f"Of the {total} registered claims, "
            + ", ".join(f"{n} {plural.get(s, s)}" for s, n in counts.items()) + "."]


def _s(rec, exp, path, spec=".2f"):
    return _fmt(get(rec.summary(exp), path), spec)


def block_headline(rec: Recorded) -> list[str]:
    """The README's table of headline numbers: the paper's beside the recorded run's."""
    P = paper
    ad, tp = P.PERFORMAD_ERROR_M, P.PERFORMTP_ERROR_M
    mg = rec.summary("magd-step-size")
    best = mg["best_fixed_step"]
    dc = "detector-comparison"
    rp = "reputation-propagation"
    ts = rec.summary("threshold-sweep")["optimal_threshold"]
    lo, hi = P.value("fig:ERRinopt_ep.optimal_threshold").value
    cc = rec.summary("crlb-coverage")
    verdict = {c["id"]: c for e in rec.experiments() for c in rec.claims(e)}

    def v(cid):
        c = verdict.get(cid)
        return f"{c['verdict']} ({pm(c)})" if c else "–"

    rows = [
        ("MAGD mean error, `tab:simuMAGD`",
         f"{P.value('tab:simuMAGD.magd_error_m').value:.2f} m", f"{mg['magd_error_m']:.2f} m"),
        ("best fixed step size, `tab:simuMAGD`",
         f"{P.value('tab:simuMAGD.best_fixed_error_m').value:.2f} m "
         f"(α0 = {P.value('tab:simuMAGD.best_fixed_alpha').value:g})",
         f"{best['error_m']:.2f} m (α0 = {best['alpha']:g})"),
        ("MAGD beats the best fixed step (paired, best fixed − MAGD)",
         "holds", v("magd-beats-best-fixed-step")),
        ("no attack, `tab:performAD`", f"{ad['no_attack']['none']:.2f} m",
         f"{_s(rec, dc, 'error_m.no_attack.none')} m"),
        ("TAD under coordinated / random bias",
         f"{ad['coordinated_bias']['tad']:.2f} / {ad['random_bias']['tad']:.2f} m",
         f"{_s(rec, dc, 'error_m.coordinated_bias.tad')} / "
         f"{_s(rec, dc, 'error_m.random_bias.tad')} m"),
        ("TAD under coordinated / random manipulation",
         f"{ad['coordinated_manipulation']['tad']:.2f} / "
         f"{ad['random_manipulation']['tad']:.2f} m",
         f"{_s(rec, dc, 'error_m.coordinated_manipulation.tad')} / "
         f"{_s(rec, dc, 'error_m.random_manipulation.tad')} m"),
        ("stalking: no detection / TAD / TAD + RP, `tab:performTP`",
         f"{tp['no_detection']:.2f} / {tp['tad']:.2f} / {tp['tad_rp']:.2f} m",
         f"{_s(rec, rp, 'error_m.no_detection')} / {_s(rec, rp, 'error_m.tad')} / "
         f"{_s(rec, rp, 'error_m.tad_rp')} m"),
        ("TAD cuts the stalking error (paired, no detection − TAD)", "holds",
         v("tad-cuts-stalking-error")),
    ]
    start = "readings/attack-start-1/reputation-propagation"
    if (rec.folder / start / "summary.json").is_file():
        c = {x["id"]: x for x in rec.claims(start)}
        rows.append(("the same with the attacks starting after the first estimate "
                     "(`attack_start_step = 1`, the reading that decides `tab:performTP`)",
                     f"{tp['no_detection']:.2f} / {tp['tad']:.2f} / {tp['tad_rp']:.2f} m",
                     f"{_s(rec, start, 'error_m.no_detection')} / "
                     f"{_s(rec, start, 'error_m.tad')} / {_s(rec, start, 'error_m.tad_rp')} m;"
                     f" TAD cuts it: {c['tad-cuts-stalking-error']['verdict']} "
                     f"({pm(c['tad-cuts-stalking-error'])})"))
    rows += [
        ("optimal TAD threshold ε^t (bias / manipulation)", f"in [{lo:g}, {hi:g}]",
         f"{ts['bias']:.2f} / {ts['manipulation']:.2f}; "
         + v("optimal-threshold-in-range")),
        ("CRLB closed form: mean CRLB / (6σ²/N) at N = 40",
         f"{P.value('theorem:crlb.factor').value:g}σ²/N",
         f"{cc['ratio_mean_crlb_to_paper_n40']:.2f} (9σ²/N: "
         f"{cc['ratio_mean_crlb_to_tight_n40']:.2f})"),
    ]
    return (["| result | paper | trustloc |", "|---|---|---|"]
            + [f"| {a} | {b} | {_cell(c)} |" for a, b, c in rows])


def block_curve(rec: Recorded, exp_id: str, *configs: str) -> list[str]:
    """A recorded per-step curve (``curves.json``: ``{config: [error per step]}``), every
    tenth step, as a table."""
    cur = rec.curves(exp_id)
    configs = configs or tuple(cur)
    n = max(len(cur[c]) for c in configs)
    steps = sorted(set(range(0, n, 10)) | {1, n - 1})
    head = ["| step | " + " | ".join(f"`{c}` (m)" for c in configs) + " |",
            "|---|" + "---|" * len(configs)]
    return head + [f"| {t} | " + " | ".join(_fmt(cur[c][t] if t < len(cur[c]) else None)
                                            for c in configs) + " |" for t in steps]


def block_simumagd(rec: Recorded) -> list[str]:
    """``tab:simuMAGD``: every α0, the paper beside ours (synthetic target, real flight)."""
    s = rec.summary("magd-step-size")
    r = s.get("real_trajectory") or {}
    syn, real = s["fixed_step_error_m"], r.get("fixed_step_error_m", {})
    out = ["| α0 | paper (m) | ours, `tab:setup1` target (m) | ours, real flight (m) |",
           "|---:|---:|---:|---:|"]
    for k, p in paper.SIMUMAGD_FIXED_STEP_ERROR_M.items():
        out.append(f"| {k} | {p:.2f} | {_fmt(syn.get(k))} | {_fmt(real.get(k))} |")
    out.append(f"| **MAGD** | **{paper.value('tab:simuMAGD.magd_error_m').value:.2f}** | "
               f"**{_fmt(s['magd_error_m'])}** | **{_fmt(r.get('magd_error_m'))}** |")
    out += ["", "| n_a | MAGD (m) | best fixed step (m) |", "|---:|---:|---:|"]
    b = s["best_fixed_error_by_n_anchors_m"]
    for n, v in s["magd_error_by_n_anchors_m"].items():
        out.append(f"| {n} | {_fmt(v)} | {_fmt(b.get(n))} |")
    return out


def block_errorsp(rec: Recorded) -> list[str]:
    """``fig:errorsp``: mean error and RMSE against R_z per method, with the bounds."""
    s = rec.summary("spatial-distribution")
    rz = s["r_z_m"]
    names = {"ls": "LS", "wls": "WLS", "l1": "LN-1", "gd": "GD", "gn": "GN"}
    head = ["| R_z (m) | " + " | ".join(f"{z:g}" for z in rz) + " |",
            "|---|" + "---|" * len(rz)]
    out = ["Mean Euclidean error (m):", ""] + head
    out += [f"| {names.get(m, m)} | " + " | ".join(_fmt(v) for v in vals) + " |"
            for m, vals in s["mean_error_m"].items()]
    out += ["", "RMSE against the bounds (m):", ""] + head
    out += [f"| {names.get(m, m)} | " + " | ".join(_fmt(v) for v in vals) + " |"
            for m, vals in s["rmse_m"].items()]
    out.append("| √CRLB | " + " | ".join(_fmt(v) for v in s["crlb_rmse_m"]) + " |")
    out.append("| √CRLB scaled | " + " | ".join(_fmt(v) for v in s["crlb_scaled_rmse_m"])
               + " |")
    d = s["degradation_ratio"]
    out += ["", "Error ratio R_z smallest / largest (`degradation_ratio`): "
            + ", ".join(f"{names.get(k, k)} {_fmt(v)}" for k, v in d.items()
                        if k in names) + f"; √CRLB {_fmt(d['crlb'])}, √CRLB scaled "
            f"{_fmt(d['crlb_scaled'])}."]
    return out


def _bench_value(v, unit: str = "") -> str:
    if not is_num(v):
        return "–" if v is None else _cell(str(v))
    a = abs(float(v))
    txt = f"{v:.3g}" if a < 1000 else f"{v:,.0f}"
    return f"{txt} {unit}".strip()


def block_bench(rec: Recorded, record: str, *names: str) -> list[str]:
    """The rows of the benchmarks ``names`` (default all) of one ``trustloc bench`` record:
    figure, ours, baseline, ratio, target and whether it is met, then the record's machine,
    load and date."""
    d = rec.bench(record)
    out = ["| figure | ours | baseline | ratio | target |", "|---|---|---|---|---|"]
    for name, b in d["benchmarks"].items():
        if names and name not in names:
            continue
        for r in b.get("rows", []):
            met = r.get("meets_target")
            target = _cell(str(r.get("target") or "–"))
            if met is not None and r.get("target"):
                target += ": met" if met else ": **not met**"
            base = r.get("baseline") or "–"
            if is_num(r.get("baseline_value")):
                base = f"{base}: {_bench_value(r['baseline_value'], r.get('unit', ''))}"
            ratio = f"{r['ratio']:.2f}×" if is_num(r.get("ratio")) else "–"
            out.append(f"| {_cell(str(r.get('figure')))} | "
                       f"{_bench_value(r.get('value'), r.get('unit', ''))} | {_cell(str(base))}"
                       f" | {ratio} | {target} |")
    m = d.get("meta", {})
    load = m.get("load_average_at_start") or [None]
    out += ["", f"Record `benchmarks/records/{record}`: trustloc {m.get('trustloc')}, "
                f"{m.get('cpu', '?')}, {m.get('available_cores', '?')} cores, load average "
                f"{_fmt(load[0])} at the start, {m.get('date_utc', '?')}."]
    return out


def block_bench_spread(rec: Recorded, name: str, *records: str) -> list[str]:
    """One benchmark's rows over several ``trustloc bench`` records of one machine: per
    figure its lowest, median and highest value and in how many records it meets its
    target (a figure absent from a record is not counted there), then each record's load
    and date. The spread is the machine's, run to run; one record is one draw of it."""
    recs = [(r, rec.bench(r)) for r in records]
    figures: dict[str, list] = {}
    for _, d in recs:
        for r in d["benchmarks"].get(name, {}).get("rows", []):
            figures.setdefault(str(r.get("figure")), []).append(r)
    out = ["| figure | records | lowest | median | highest | target | met in |",
           "|---|---|---|---|---|---|---|"]
    for fig, rows in figures.items():
        v = sorted(float(r["value"]) for r in rows if is_num(r.get("value")))
        unit = rows[0].get("unit", "")
        met = [r.get("meets_target") for r in rows if r.get("meets_target") is not None]
        out.append(f"| {_cell(fig)} | {len(rows)} | {_bench_value(v[0], unit)} | "
                   f"{_bench_value(statistics.median(v), unit)} | "
                   f"{_bench_value(v[-1], unit)} | {_cell(str(rows[0].get('target') or '–'))}"
                   f" | {sum(met)} of {len(met)} |")
    out.append("")
    for r, d in recs:
        m = d.get("meta", {})
        load = m.get("load_average_at_start") or [None]
        out.append(f"- `benchmarks/records/{r}`: load average {_fmt(load[0])} at the start, "
                   f"{m.get('date_utc', '?')}")
    return out


def block_soak(rec: Recorded, record: str) -> list[str]:
    """A soak run (``benchmarks/soak_long.py``'s JSON lines): its setup, then the first and
    last window and the range over all windows of each figure."""
    root = rec.folder.resolve().parents[2]
    p = root / "benchmarks" / "records" / record
    if not p.is_file():
        raise InputError(f"The soak record {record!r} is not in benchmarks/records ({p}).")
    lines = [json.loads(x) for x in p.read_text(encoding="utf-8").splitlines() if x.strip()]
    head, wins = lines[0], [w for w in lines[1:] if "window" in w]
    if not wins:
        raise InputError(f"The soak record {record!r} has no window.")
    figs = [("median time per step", "median_step_s", "s"), ("resident memory", "rss_mb", "MB"),
            ("tracker + detector state", "state_bytes", "B"),
            ("objects tracked by the GC", "gc_objects", ""),
            ("usable fraction", "usable_fraction", "")]
    out = [f"{head.get('steps')} steps of {head.get('n_uav')} UAVs on {head.get('threads')} "
           f"thread(s), {len(wins)} windows (seed {head.get('seed')}, started "
           f"{head.get('start_utc')}; record `benchmarks/records/{record}`).", "",
           "| figure | first window | last window | all windows |", "|---|---|---|---|"]
    for label, key, unit in figs:
        vals = [w[key] for w in wins if is_num(w.get(key))]
        if not vals:
            continue
        out.append(f"| {label} | {_bench_value(vals[0], unit)} | {_bench_value(vals[-1], unit)}"
                   f" | {_bench_value(min(vals), unit)} – {_bench_value(max(vals), unit)} |")
    return out


#: the monitor benchmark's targets (issue 21): (row, record path, unit, bound, direction)
MONITOR_TARGETS = (
    ("ingest at `--speed 0` with screening, wall clock", "ingest.messages_per_s_wall",
     "msg/s", 5000.0, ">="),
    ("ingest, CPU time", "ingest.messages_per_s_cpu", "msg/s", None, None),
    ("other traffic (Beacons without Remote ID), wall clock",
     "foreign_traffic.frames_per_s_wall", "frames/s", 20000.0, ">="),
    ("API p99 during the replay, HTTP", "api_under_load.http.p99_ms", "ms", 100.0, "<="),
    ("API p99 during the replay, WebSocket ping", "api_under_load.ws.p99_ms", "ms", 100.0,
     "<="),
    ("API errors", "api_under_load.errors", "", 0.0, "<="),
)


def block_monitor_bench(rec: Recorded, record: str) -> list[str]:
    """The rows of a ``benchmarks/bench_monitor.py`` record against the monitor's targets,
    then the kill-and-restart comparison and the record's machine and load."""
    d = rec.bench(record)
    out = ["| row | measured | target |", "|---|---|---|"]
    for label, path, unit, bound, op in MONITOR_TARGETS:
        v = get(d, path)
        if bound is None:
            target = "–"
        else:
            met = v is not None and (v >= bound if op == ">=" else v <= bound)
            target = f"{op} {_bench_value(bound, unit)}: " + ("met" if met else "**not met**")
        out.append(f"| {label} | {_bench_value(v, unit)} | {target} |")
    cap, load = d.get("capture", {}), d.get("api_under_load", {})
    kr = d.get("kill_restart", {})
    if kr:
        kills = ", ".join(f"{k['after_frame']:,}" for k in kr.get("kills", []))
        dup = sum(k.get("duplicates", 0) for k in kr.get("kills", []))
        out.append(f"| SIGKILL after frames {kills} of "
                   f"{kr.get('capture', {}).get('frames', 0):,}, restart after each | "
                   f"{len(kr.get('differences', {}))} differences from the uninterrupted "
                   f"run, {dup} duplicates | equal: {'met' if kr.get('equal') else '**not met**'}"
                   " |")
    la, le = d.get("load_average_start") or [None], d.get("load_average_end") or [None]
    out += ["", f"Record `benchmarks/records/{record}` ({d.get('utc', '?')}, {d.get('cpus')} "
                f"cores, load average {_fmt(la[0])} at the start and {_fmt(le[0])} at the end): "
                f"ingest of {cap.get('messages', 0):,} messages in {cap.get('frames', 0):,} "
                f"frames from {cap.get('drones', '?')} drones; the API load is "
                f"{load.get('clients', {}).get('http', '?')} HTTP and "
                f"{load.get('clients', {}).get('websocket', '?')} WebSocket clients at 1 "
                f"request/s each for {_fmt(load.get('load_s'), '.0f')} s, counted while the "
                f"replay was still ingesting ({_fmt(load.get('replay_seconds_under_load'), '.0f')}"
                f" s of it)."]
    return out


def block_big_log(rec: Recorded, before: str, after: str) -> list[str]:
    """``benchmarks/big_log.py``'s records before and after, side by side (issue 22, item 7:
    3x the file size or less, 50 MB/s or more)."""
    b, a = rec.bench(before), rec.bench(after)
    rows = [("rows of the log", "rows", "", None),
            ("file size", "file_mb", "MiB", None),
            ("reader", "reader", "", None),
            ("`localize` wall time", "wall_s", "s", None),
            ("`localize` peak resident memory", "peak_rss_mb", "MB", None),
            ("peak of the same command on a 400-row log (its fixed cost)",
             "tiny_log_peak_rss_mb", "MB", None),
            ("peak above that fixed cost, over the file size", "peak_above_tiny_over_file",
             "×", ("<=", 3.0)),
            ("whole peak over the file size", "peak_over_file", "×", None),
            ("read rate inside `localize`", "read_mb_per_s", "MB/s", (">=", 50.0))]
    out = ["| figure | before | after | target |", "|---|---|---|---|"]
    for label, key, unit, target in rows:
        tv = "–"
        if target:
            op, bound = target
            v = a.get(key)
            met = is_num(v) and (v <= bound if op == "<=" else v >= bound)
            tv = f"{op} {bound:g} {unit}: " + ("met" if met else "**not met**")
        out.append(f"| {label} | {_bench_value(b.get(key), unit)} | "
                   f"{_bench_value(a.get(key), unit)} | {tv} |")
    out += ["", f"Records `benchmarks/records/{before}` (`--src` of the code before the change, "
                f"load average {_fmt(b.get('load_average_1min'))}) and "
                f"`benchmarks/records/{after}` (load average "
                f"{_fmt(a.get('load_average_1min'))}), {a.get('cpus')} cores, pyarrow "
                f"{a.get('pyarrow')}."]
    return out


def block_audit(rec: Recorded, record: str) -> list[str]:
    """The tally of ``benchmarks/audit_corpus.py --json``: tried / handled / failed per
    category and in all, then each failure."""
    d = rec.bench(record)
    out = ["| category | tried | handled | failed |", "|---|---|---|---|"]
    for cat, t in d["by_category"].items():
        out.append(f"| {cat} | {t['tried']} | {t['handled']} | {t['failed']} |")
    t = d["total"]
    out.append(f"| **all** | **{t['tried']}** | **{t['handled']}** | **{t['failed']}** |")
    out += [""] + [f"- failed: `{f['category']}/{f['case']}`: {_cell(f.get('why', ''))}"
                   for f in d.get("failures", [])]
    out.append(f"Record `benchmarks/records/{record}`.")
    return out


_DET = {"none": "No AD", "recursive": "Recursive", "tad": "TAD", "wdoc": "WDOC",
        "twdoc": "TWDOC", "raim": "RAIM*", "huber": "Huber*", "ransac": "RANSAC*"}


def block_performad(rec: Recorded, exp_id: str = "detector-comparison") -> list[str]:
    """``tab:performAD``: per attack row and detector, the paper / ours ± SE (m), then the
    P_d / P_f of each detector (robust baselines, not in the paper, starred)."""
    s = rec.summary(exp_id)
    err, se, det = s["all_error_m"], s.get("error_se_m", {}), s.get("detection", {})
    rows = list(paper.PERFORMAD_ERROR_M)
    cols = [d for d in _DET if any(d in err.get(r, {}) for r in rows)]
    out = ["| row | " + " | ".join(_DET[d] for d in cols) + " |",
           "|---|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for d in cols:
            p = paper.PERFORMAD_ERROR_M[r].get(d)
            v = err.get(r, {}).get(d)
            txt = "–" if v is None else f"{_fmt(v)} ± {_fmt(se.get(r, {}).get(d))}"
            cells.append(txt if d in ("raim", "huber", "ransac") else
                         f"{_fmt(p) if p is not None else '–'} / {txt}")
        out.append(f"| {r.replace('_', ' ')} | " + " | ".join(cells) + " |")
    out += ["", "P_d / P_f (pooled over links and steps):", "",
            "| row | " + " | ".join(_DET[d] for d in cols if d != "none") + " |",
            "|---|" + "---|" * (len(cols) - 1)]
    for r in rows:
        cells = []
        for d in cols:
            if d == "none":
                continue
            x = det.get(r, {}).get(d) or {}
            pd = "–" if r == "no_attack" else _fmt(x.get("P_d"))
            cells.append(f"{pd} / {_fmt(x.get('P_f'), '.3f')}")
        out.append(f"| {r.replace('_', ' ')} | " + " | ".join(cells) + " |")
    return out


def block_performtp(rec: Recorded, exp_id: str = "reputation-propagation") -> list[str]:
    """``tab:performTP``: per row the paper beside ours ± SE for each malicious share, and
    under the log10 sensitivity scenario (m)."""
    s = rec.summary(exp_id)
    by, se = s.get("error_m_by_share", {}), s.get("error_se_m_by_share", {})
    log10 = s.get("error_m_log10_pathloss", {})
    shares = sorted(by, key=float, reverse=True)
    names = {"no_attack": "no attack", "no_detection": "without TAD", "tad": "TAD",
             "tad_rp": "TAD + RP", "tad_rp_falsified_reputation":
             "TAD + RP, falsified reputations (`invert`)",
             "tad_rp_falsified_reputation:all_one": "… lie `all_one`",
             "tad_rp_falsified_reputation:all_zero": "… lie `all_zero`"}
    cols = " | ".join(f"ours, {float(x) * 100:.0f} % malicious" for x in shares)
    out = ["| row | paper | " + cols + " | ours, 30 %, log10 |",
           "|---|---|" + "---|" * (len(shares) + 1)]
    for k, name in names.items():
        if not any(k in by[x] for x in shares):
            continue
        p = paper.PERFORMTP_ERROR_M.get(k)
        cells = [f"{_fmt(by[x].get(k))} ± {_fmt(se.get(x, {}).get(k))}" if k in by[x]
                 else "–" for x in shares]
        out.append(f"| {name} | {_fmt(p) if p is not None else '–'} | " + " | ".join(cells)
                   + f" | {_fmt(log10.get(k)) if k in log10 else '–'} |")
    return out


def block_series(rec: Recorded, exp_id: str, x_spec: str, *rows: str) -> list[str]:
    """A table of recorded curves against one grid. ``x_spec`` is ``LABEL=PATH`` of the grid
    (a list of the summary), each of ``rows`` ``LABEL=PATH`` or ``LABEL=PATH±SE_PATH``, a
    ``:FORMAT`` after the paths (default ``.2f``); ``~`` in a label is a space."""
    s = rec.summary(exp_id)

    def parse(spec):
        label, _, path = spec.partition("=")
        path, _, fmt = path.partition(":")
        return label.replace("~", " "), path, fmt or ".2f"

    def cell(x, fmt):
        return _fmt(x, fmt) if is_num(x) or x is None else "–"

    xl, xp, xf = parse(x_spec)
    xs = get(s, xp)
    out = [f"| {xl} | " + " | ".join(cell(x, "g" if xf == ".2f" else xf) for x in xs)
           + " |", "|---|" + "---|" * len(xs)]
    for spec in rows:
        label, path, fmt = parse(spec)
        path, _, se_path = path.partition("±")
        ys = get(s, path)
        ses = get(s, se_path) if se_path else None
        cells = [cell(y, fmt) + (f" ± {cell(ses[i], fmt)}" if ses is not None and is_num(y)
                                 else "") for i, y in enumerate(ys)]
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    return out

def block_simulate(rec: Recorded, record: str) -> list[str]:
    """The points of a ``trustloc simulate`` run recorded as ``benchmarks/records/RECORD``
    (its ``summary.json``): per point and detector the mean ± SE, median and 95th percentile
    (m), P_d / P_f and the anchors in range; a stalking point has the paper's
    ``tab:performTP`` value beside it."""
    s = rec.bench(record)
    tp = {"no_attack": "no_attack", "none": "no_detection", "tad": "tad", "tad_rp": "tad_rp",
          "tad_rp_falsified_reputation": "tad_rp_falsified_reputation"}
    stalking = any(pt.get("kind") == "stalking" for pt in s["points"])
    head = "| point | detector | mean ± SE | median | p95 | P_d | P_f | anchors in range |"
    out = [head + (" paper |" if stalking else ""),
           "|---|---|---|---|---|---|---|---|" + ("---|" if stalking else "")]
    for pt in s["points"]:
        for d, v in pt["detectors"].items():
            row = (f"| {_cell(pt.get('label', ''))} | {d} | {_fmt(v.get('error_mean_m'))} ± "
                   f"{_fmt(v.get('error_mean_m_se'))} | {_fmt(v.get('error_median_m'))} | "
                   f"{_fmt(v.get('error_p95_m'))} | {_fmt(v.get('P_d')) if 'P_d' in v else ''}"
                   f" | {_fmt(v.get('P_f')) if 'P_f' in v else ''} | "
                   f"{_fmt(v.get('mean_links'), '.1f')} |")
            if stalking:
                pv = paper.PERFORMTP_ERROR_M.get(tp.get(d, ""))
                row += f" {_fmt(pv) if pv is not None else ''} |"
            out.append(row)
    m = s.get("_meta", {})
    runs = s.get("runs_per_point", "?")
    runs = ", ".join(map(str, runs)) if isinstance(runs, list) else runs
    out += ["", f"Record `benchmarks/records/{record}` (`summary.json` of `trustloc simulate "
                f"--seed {m.get('seed', '?')}`; {runs} runs per point)."]
    return out


def _case(name: str) -> str:
    return name.split("_")[0]


def block_realattack(rec: Recorded, exp_id: str = "real-uwb") -> list[str]:
    """``real-uwb``'s replayed attacks: per case, method, mode and strategy the RMSE without
    detection, with TAD and with TAD-x — the median over the draws, their range, and the
    share of draws whose RMSE exceeds twice the clean one (a bimodal outcome: never a mean)
    — and TAD's P_d / P_f (medians over the draws)."""
    s = rec.summary(exp_id)["attack"]
    out = ["| case | method | mode | strategy | draws | no AD median RMSE (min–max; > 2× "
           "clean) | TAD median RMSE (min–max; > 2× clean) | TAD P_d / P_f | TAD-x median "
           "RMSE (min–max; > 2× clean) | TAD-x P_d / P_f | clean RMSE |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]

    def rng(x):
        r = x.get("rmse_attack_range_m") or [None, None]
        med = x.get("rmse_attack_median_m", x.get("rmse_attack_m"))
        sh = x.get("share_over_2x_clean")
        share = f"{100 * sh:.0f} %" if is_num(sh) else "–"
        return f"{_fmt(med)} ({_fmt(r[0])}–{_fmt(r[1])}; {share})"

    for case, rows in s.items():
        keys = sorted({k.rsplit(":", 1)[0] for k in rows})
        for k in keys:
            method, mode, strategy = k.split(":")
            none, tad, tx = (rows.get(f"{k}:{d}", {}) for d in ("none", "tad", "tad-x"))
            out.append(f"| {_case(case)} | {method} | {mode} | {strategy} | "
                       f"{none.get('runs', '–')} | {rng(none)} | {rng(tad)} | "
                       f"{_fmt(tad.get('p_d'))} / {_fmt(tad.get('p_f'), '.3f')} | {rng(tx)} | "
                       f"{_fmt(tx.get('p_d'))} / {_fmt(tx.get('p_f'), '.3f')} | "
                       f"{_fmt(none.get('rmse_clean_m'))} |")
    return out


def block_realrssi(rec: Recorded, exp_id: str = "real-uwb") -> list[str]:
    """``real-uwb``'s RSSI ranging: the path-loss fit of the static set, the range errors
    and the RMSE of ``gn-h`` / ``ekf-h`` from UWB and from RSSI ranges, per case."""
    s = rec.summary(exp_id)
    out = ["| case | ranges | P_r(d0) (dBm) | n_p (log10) | σ_r (dB) | median abs range error "
           "(m) | RMS range error (m) | gn-h RMSE 3-D (m) | ekf-h RMSE 3-D (m) |",
           "|---|---|---|---|---|---|---|---|---|"]
    for case, r in s["ranging"].items():
        loc = s.get("rssi", {}).get(case, {})
        for kind, name in (("uwb", "UWB time of flight"), ("rssi", "RSSI, fitted model")):
            x = r.get(kind, {})
            out.append(f"| {_case(case)} | {name} | {_fmt(x.get('p0_dbm'))} | "
                       f"{_fmt(x.get('n_p'), '.3f')} | {_fmt(x.get('sigma_db'))} | "
                       f"{_fmt(x.get('median_abs_range_err_m'))} | "
                       f"{_fmt(x.get('rms_range_err_m'))} | "
                       f"{_fmt(loc.get(f'gn-h:{kind}', {}).get('rmse_3d_m'))} | "
                       f"{_fmt(loc.get(f'ekf-h:{kind}', {}).get('rmse_3d_m'))} |")
    return out


def block_remoteid(rec: Recorded, record: str, table: str) -> list[str]:
    """Tables of a recorded ``trustloc remoteid --synthetic-demo`` run
    (``benchmarks/records/RECORD``): ``captures`` (what each shared capture holds),
    ``epochs`` (the demo's receiver-mean reputation per epoch), ``receivers`` (per receiver)
    or ``calibration`` (the screener's P_r(d0) offset sweep, ghost scenario)."""
    d = rec.bench(record)
    if table == "captures":
        out = ["| capture, transport | frames read / with ODID | skipped | Basic ID | Location "
               "(with fix) | Self ID | System | Operator ID | RSSI over ODID frames (dBm) |",
               "|---|---|---|---|---|---|---|---|---|"]
        for name, c in d["captures"].items():
            per = c.get("messages_per_transport", {})
            for i, (tr, m) in enumerate(per.items()):
                r = c.get("rssi_dbm", {}).get(tr, {})
                skipped = ", ".join(f"{n} `{k}`" for k, n in c.get("frames_skipped", {}).items())
                loc = m.get("location", 0)
                lc = c["location"]
                fix = (loc if lc["with_fix"] == lc["messages"] else 0 if not lc["with_fix"]
                       else lc["with_fix"] if len(per) == 1 else "–")
                out.append(
                    f"| `{name}`, `{tr}` | "
                    + (f"{c['frames_read']} / {c['frames_with_odid']} | {skipped or 'none'}"
                       if i == 0 else " | ")
                    + f" | {m.get('basic_id', 0)} | {loc} ({fix}) | {m.get('self_id', 0)} | "
                    f"{m.get('system', 0)} | {m.get('operator_id', 0)} | "
                    f"{_fmt(r.get('min'), '.0f')} … {_fmt(r.get('max'), '.0f')}, median "
                    f"{_fmt(r.get('median'), '.0f')} (sd {_fmt(r.get('std'), '.1f')}) |")
        return out
    demo = d["synthetic_demo"]
    st = demo["statistics"]
    pairs = [(sc, who) for sc in ("ghost", "circle") for who in ("honest", "spoofer")]
    if table == "epochs":
        n = len(st["ghost"]["honest"]["sender_reputation_by_epoch"])
        out = ["| epoch (s) | " + " | ".join(str(i + 1) for i in range(n)) + " |",
               "|---|" + "---|" * n]
        for sc, who in pairs:
            out.append(f"| {sc}: {who} | " + " | ".join(
                _fmt(v) for v in st[sc][who]["sender_reputation_by_epoch"]) + " |")
        return out
    if table == "receivers":
        out = ["| scenario, sender | penalty rate per receiver | mean reputation per receiver "
               "| receiver-mean reputation: mean, final | runs with final receiver-mean < 0.5 "
               "| runs with final min over receivers < 0.5 |", "|---|---|---|---|---|---|"]
        for sc, who in pairs:
            x = st[sc][who]
            out.append(f"| {sc}, {who} | "
                       + " / ".join(_fmt(v, ".3f") for v in x["penalty_rate_per_receiver"])
                       + " | " + " / ".join(_fmt(v) for v in x["reputation_mean_per_receiver"])
                       + f" | {_fmt(x['sender_reputation_mean'])}, "
                       f"{_fmt(x['sender_reputation_final'])} | "
                       f"{_fmt(x['fraction_final_below_0.5'], '.1%')} | "
                       f"{_fmt(x['fraction_min_final_below_0.5'], '.0%')} |")
        return out
    if table == "calibration":
        sweep = demo["calibration_sweep"]
        keys = list(sweep)
        out = ["| Δ P_r(d0) (dB) | " + " | ".join(f"{float(k):+g}" for k in keys) + " |",
               "|---|" + "---|" * len(keys)]
        for who in ("honest", "spoofer"):
            cells = []
            for k in keys:
                x = sweep[k][who]
                pr = x["penalty_rate_per_receiver"]
                cells.append(f"{_fmt(x['sender_reputation_mean'])} "
                             f"({_fmt(sum(pr) / len(pr))})")
            out.append(f"| {who}: mean reputation (penalty rate) | " + " | ".join(cells) + " |")
        return out
    raise InputError(f"Unknown remoteid table {table!r}: captures, epochs, receivers or "
                     f"calibration.")


def block_throughput(rec: Recorded, record: str) -> list[str]:
    """``benchmarks/real_localize_throughput.py --json``'s record: per method the solve time,
    ranges per second and the multiple of the log's real-time rate."""
    d = rec.bench(record)
    out = ["| method | solve (s) | ranges/s | × real time |", "|---|---|---|---|"]
    for name, m in d["methods"].items():
        out.append(f"| {name} | {_fmt(m['solve_s'])} | {_fmt(m['ranges_per_s'], ',.0f')} | "
                   f"{_fmt(m['times_real_time'], ',.0f')} |")
    load = d.get("load_average_start") or [None]
    out += ["", f"Record `benchmarks/records/{record}`: {d.get('case')}, {d.get('messages')} "
                f"ranges over {_fmt(d.get('duration_s'), '.1f')} s, {d.get('cpus')} CPUs, load "
                f"average {_fmt(load[0], '.1f')} at the start, {d.get('utc')}."]
    return out


BLOCKS = {"claims-table": lambda rec, *a: block_claims(rec),
          "audit": lambda rec, record, *a: block_audit(rec, record),
          "big-log": lambda rec, before, after, *a: block_big_log(rec, before, after),
          "monitor-bench": lambda rec, record, *a: block_monitor_bench(rec, record),
          "soak": lambda rec, record, *a: block_soak(rec, record),
          "bench": lambda rec, record, *names: block_bench(rec, record, *names),
          "bench-spread": lambda rec, name, *records: block_bench_spread(rec, name, *records),
          "errorsp": lambda rec, *a: block_errorsp(rec),
          "simumagd": lambda rec, *a: block_simumagd(rec),
          "claims": lambda rec, *a: block_claims(rec, a, reasons=True),
          "headline": lambda rec, *a: block_headline(rec),
          "verdict-counts": lambda rec, *a: block_verdict_counts(rec),
          "curve": lambda rec, exp, *cfg: block_curve(rec, exp, *cfg),
          "performad": lambda rec, *a: block_performad(rec, *a),
          "performtp": lambda rec, *a: block_performtp(rec, *a),
          "series": lambda rec, exp, x, *rows: block_series(rec, exp, x, *rows),
          "simulate": lambda rec, record, *a: block_simulate(rec, record),
          "realattack": lambda rec, *a: block_realattack(rec, *a),
          "realrssi": lambda rec, *a: block_realrssi(rec, *a),
          "remoteid": lambda rec, record, table, *a: block_remoteid(rec, record, table),
          "throughput": lambda rec, record, *a: block_throughput(rec, record)}


def _value(summary: dict, path: str):
    """A number of a summary: ``path`` dotted (``|`` where a key holds a dot); an integer
    part indexes a list (``sigma_m_vs_coverage.9``)."""
    try:
        return get(summary, path)
    except KeyError:
        pass
    cur = summary
    for part in path.split("|") if "|" in path else path.split("."):
        if isinstance(cur, list) and re.fullmatch(r"-?\d+", part):
            cur = cur[int(part)]
        elif isinstance(cur, dict) and part in cur:
            cur = cur[part]
        else:
            return get(summary, path)          # raises MissingNumber naming the path
    return cur


def inline_value(rec: Recorded, kind: str, spec: str) -> str:
    """The text of one inline value (``v:``, ``c:`` or ``p:``)."""
    parts = spec.split(":")
    if kind == "p":       # the key holds a colon itself (tab:simuMAGD.magd_error_m)
        key, fmt = spec, "g"
        head, _, last = spec.rpartition(":")
        if head and re.fullmatch(r"\.?\d*[fgde%]", last):
            key, fmt = head, last
        v = paper.value(key).value
        if isinstance(v, tuple):
            return "[" + ", ".join(format(x, fmt) for x in v) + "]"
        return format(v, fmt)
    if kind == "v":
        exp, path = parts[0], parts[1]
        src = rec.bench(exp[1:]) if exp.startswith("@") else rec.summary(exp)
        return _fmt(_value(src, path), parts[2] if len(parts) > 2 else ".2f")
    exp, cid, field = parts[0], parts[1], parts[2]
    (c,) = [c for c in rec.claims(exp) if c["id"] == cid] or [None]
    if c is None:
        raise InputError(f"The recorded run has no claim {cid!r} of {exp!r}.")
    if field == "pm":
        return pm(c)
    if field == "interval":
        iv = c.get("interval") or [None, None]
        return f"[{_fmt(iv[0])}, {_fmt(iv[1])}]"
    if field in ("estimate", "se"):
        return _fmt(c.get(field), parts[3] if len(parts) > 3 else ".3f")
    return str(c.get(field))


def render(text: str, rec: Recorded) -> str:
    """``text`` with every generated block and inline value recomputed from ``rec``."""
    def block(m):
        args = m.group("args").split()
        fn = BLOCKS.get(m.group("name"))
        if fn is None:
            raise InputError(f"Unknown generated block {m.group('name')!r}; known: "
                             f"{sorted(BLOCKS)}.")
        return m.group(1) + "\n".join(fn(rec, *args)) + "\n" + m.group(5)

    def inline(m):
        return m.group(1) + inline_value(rec, m.group("kind"), m.group("spec")) + m.group(5)

    return _INLINE.sub(inline, _BLOCK.sub(block, text))


def pages(root: str | Path) -> list[Path]:
    """Every page of :data:`PAGES` under the repository ``root``."""
    root = Path(root)
    out = []
    for pat in PAGES:
        out += sorted(root.glob(pat))
    return out


def replace_marked(text: str, name: str, body: str, *, where: str = "the page") -> str:
    """``text`` with what stands between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->``
    replaced by ``body`` (with a blank line either side): the blocks a study script writes
    whole from its own record (``benchmarks/async_study.py --docs`` and the like).

    Raises
    ------
    InputError
        ``text`` has no such pair of markers.
    """
    b, e = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    if b not in text or e not in text:
        raise InputError(f"{where}: no {b} ... {e} block")
    pre, rest = text.split(b, 1)
    _, post = rest.split(e, 1)
    return pre + b + "\n\n" + body + "\n\n" + e + post


def stale(root: str | Path) -> dict[str, str]:
    """``{page: its text as the recorded run gives it}`` for every page whose generated
    blocks differ from the recorded run."""
    root = Path(root)
    rec = Recorded(root / RECORDED)
    out = {}
    for p in pages(root):
        text = p.read_text(encoding="utf-8")
        if "<!-- gen:" not in text and not _INLINE.search(text):
            continue
        new = render(text, rec)
        if new != text:
            out[str(p.relative_to(root))] = new
    return out


def refresh(root: str | Path) -> list[str]:
    """Rewrite every stale page under ``root``; return the pages rewritten."""
    root = Path(root)
    changed = stale(root)
    for rel, text in changed.items():
        (root / rel).write_text(text, encoding="utf-8")
    return sorted(changed)

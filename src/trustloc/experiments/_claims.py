"""The paper's claims as statistical statements, and the statistics that decide them.

The built-in claims are declared as data, one table per claim in ``claims.toml`` beside this
module (label, text, statistic, rule, quote, unit: :func:`declarations`); the claims module
of each experiment (``<module>_claims.py``) registers each claim's check with
``@claim(EXP, "claim-id")`` (and the values the paper prints beside ours with
:func:`comparison_table`). A plug-in gives the same metadata as keywords of :func:`claim`.
This module holds the shared machinery: the verdicts, the statistics over the per-run
rows (``kind = "run"`` of ``results.csv``: one row per Monte-Carlo run, the index ``run``
shared by every method evaluated on the same world), the rules, and :func:`evaluate_claims`,
which gives the list written to ``<out>/<id>/claims.json``.

A claim declares

* its ``statistic``: one of :data:`STATISTICS` (a paired difference over runs, a ratio, an
  optimum's location, a slope, a rank count, a share of rows, or a qualitative check);
* the ``rule`` that decides holds / partly / does not hold, in words;
* a check ``fn(evidence) -> Verdict`` that computes the estimate, its standard error or
  bootstrap interval and the number of runs ``n`` from the numbers, and applies the rule.

The first two, with its label, text, quote and unit, are its declaration (data:
``claims.toml``); the check is code (its claims module).

The default rule of a paired difference (:func:`difference_verdict`): holds when the paired
difference exceeds 2 SE in the paper's direction, does not hold when it exceeds 2 SE the
other way, partly otherwise; a claim over several rows holds when every row holds, does not
hold when every row does not, and is partly otherwise (:func:`combine`). A verdict resting on
fewer than :data:`MIN_RUNS` runs says so (``few_runs``).

The claims modules decide their rules with the helpers here — :func:`decide` (a band between
two conditions), :func:`ladder` (a looser second tier), :func:`share_status`,
:func:`interval_above` / :func:`interval_below`, :func:`all_or_none` — and build the verdicts
the modules share with :func:`paired_rows`, :func:`share_verdict`, :func:`ratio_verdict` and
:func:`level_verdict`; the words of those standard rules (:func:`paired_rule`,
:func:`combine_rule`, :func:`ratio_rule`, :func:`steps_rule`, :data:`LEVEL_RULE`) stand beside
them, so a claim's rule and its check come from the same piece: ``claims.toml`` names them
(``{paired_rule: E − E_d}``, :data:`RULE_WORDS`) rather than repeating their words.
"""

from __future__ import annotations

import functools
import math
import string
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from ..errors import ConfigError, bad_param

#: the vocabulary of the claims modules beside each experiment (``from ._claims import *``)
__all__ = [
    "Comparison",
    "HOLDS",
    "LEVEL_RULE",
    "NOT_EVALUATED",
    "NOT_HOLD",
    "N_BOOT",
    "PARTLY",
    "Verdict",
    "all_or_none",
    "bootstrap",
    "claim",
    "combine",
    "combine_rule",
    "comparison_table",
    "decide",
    "difference_status",
    "difference_verdict",
    "get",
    "interval_above",
    "interval_below",
    "interval_status",
    "is_num",
    "ladder",
    "level_verdict",
    "mean_se",
    "paired",
    "paired_rows",
    "paired_rule",
    "ratio_rule",
    "ratio_verdict",
    "run_matrix",
    "share_of_steps",
    "steps_verdict",
    "share_status",
    "share_verdict",
    "steps_rule",
    "stratified_verdict",
]


HOLDS = "holds"
PARTLY = "partly"
NOT_HOLD = "does not hold"
NOT_EVALUATED = "not evaluated"
STATUSES = (HOLDS, PARTLY, NOT_HOLD, NOT_EVALUATED)
STATISTICS = ("paired_difference", "ratio", "optimum", "slope", "rank", "share",
              "qualitative")
#: below this many runs a verdict is flagged as resting on too few runs
MIN_RUNS = 20
#: the multiple of the standard error a difference must exceed to count
Z = 2.0
#: bootstrap resamples of the runs (intervals of optima and ranks)
N_BOOT = 400
#: the metadata of a claim: the keys of its table in ``claims.toml`` and the keywords of
#: :func:`claim` (``unit`` and ``quote`` may be left out: none)
CLAIM_KEYS = ("label", "text", "statistic", "unit", "rule", "quote")
REQUIRED_KEYS = ("label", "text", "statistic", "rule")
#: the keys whose text in ``claims.toml`` may name shared words (``{name: ARG | ARG}``)
WORDED_KEYS = ("text", "rule", "quote")
#: the fields of one entry of ``claims.json``
FIELDS = ("id", "label", "text", "statistic", "verdict", "estimate", "se", "interval", "n",
          "unit", "rule", "reason", "few_runs")


class MissingNumber(KeyError):
    """A key a claim needs is absent from the summary."""


class NoRuns(KeyError):
    """The results hold no per-run rows (``kind = "run"``) a claim needs."""


@dataclass(frozen=True)
class Verdict:
    """The outcome of one claim.

    Attributes
    ----------
    status : str
        One of :data:`STATUSES`.
    reason : str
        Why, from the numbers.
    estimate, se : float, optional
        The statistic's estimate and its standard error (``None`` where it has none).
    interval : tuple of float, optional
        A bootstrap interval ``(low, high)`` (optima, ranks).
    n : int, optional
        The number of runs (or rows) the estimate rests on.
    """

    status: str
    reason: str
    estimate: float | None = None
    se: float | None = None
    interval: tuple[float, float] | None = None
    n: int | None = None

    def __post_init__(self):
        if self.status not in STATUSES:
            raise bad_param("Verdict", "status", f"one of {list(STATUSES)}", self.status)


@dataclass(frozen=True)
class Claim:
    """One claim of the paper about one experiment (see the module's docstring)."""

    exp_id: str
    id: str
    label: str
    text: str
    statistic: str
    rule: str
    check: Callable = field(compare=False, repr=False)
    unit: str = ""
    #: the sentence of the paper the claim comes from (quoted)
    quote: str = ""

    def __post_init__(self):
        if self.statistic not in STATISTICS:
            raise bad_param("Claim", "statistic", f"one of {list(STATISTICS)}",
                            self.statistic)

    def evaluate(self, summary: dict, rows: list | None = None) -> Verdict:
        """Run the check; a missing key, no per-run rows or unusable numbers give
        ``not evaluated`` with the reason."""
        return self._evaluate(Evidence(summary, rows))

    def _evaluate(self, ev: Evidence) -> Verdict:
        try:
            return self.check(ev)
        except NoRuns as exc:
            return Verdict(NOT_EVALUATED, f"results.csv has no per-run rows "
                                          f"(kind = 'run') {exc.args[0]}")
        except MissingNumber as exc:
            return Verdict(NOT_EVALUATED, f"summary.json lacks {exc.args[0]!r}")
        except KeyError as exc:    # a run configured without a row/column the claim needs
            return Verdict(NOT_EVALUATED, f"this run has no {exc.args[0]!r} (configuration)")
        except (TypeError, ValueError, ZeroDivisionError, IndexError) as exc:
            return Verdict(NOT_EVALUATED, f"numbers unusable ({type(exc).__name__}: {exc})")

    def entry(self, summary: dict, rows: list | None = None) -> dict:
        """The ``claims.json`` entry of this claim (see :data:`FIELDS`)."""
        ev = Evidence(summary, rows)
        v = self._evaluate(ev)
        # n counts runs only where the check read the per-run rows
        few = (ev.used_runs and v.n is not None and v.status != NOT_EVALUATED
               and v.n < MIN_RUNS)
        reason = v.reason
        if few:
            reason += (f" — too few runs for a firm verdict (n = {v.n} < {MIN_RUNS} runs, "
                       f"as in a quick run)")
        text = self.text + (f' (paper: "{self.quote}")' if self.quote else "")
        return {"id": self.id, "label": self.label, "text": text,
                "statistic": self.statistic, "verdict": v.status,
                "estimate": _clean(v.estimate), "se": _clean(v.se),
                "interval": None if v.interval is None else [_clean(x) for x in v.interval],
                "n": v.n, "unit": self.unit, "rule": self.rule, "reason": reason,
                "few_runs": few}


def _clean(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class Comparison:
    """One row of a paper-vs-ours table.

    ``paper`` and ``ours`` are numbers, ``(low, high)`` ranges or text; :attr:`deviation`
    is the relative deviation of ours from the paper where both are numbers, and the
    distance outside the range where the paper prints a range.
    """

    quantity: str
    label: str
    paper: object
    ours: object
    unit: str = ""

    @property
    def deviation(self) -> str:
        p, o = self.paper, self.ours
        if is_num(p) and is_num(o):
            if p == 0:
                return f"{o - p:+.3g} {self.unit}".strip()
            return f"{100.0 * (o - p) / abs(p):+.0f} %"
        if isinstance(p, tuple) and len(p) == 2 and is_num(o):
            lo, hi = p
            if lo <= o <= hi:
                return "inside"
            d = o - hi if o > hi else o - lo
            return f"outside by {d:+.3g} {self.unit}".strip()
        return "–"


CLAIMS: dict[str, list[Claim]] = {}
_COMPARISONS: dict[str, Callable[[dict], list[Comparison]]] = {}


def claim(exp_id: str, id: str, label: str | None = None, text: str | None = None, *,
          statistic: str | None = None, rule: str | None = None, unit: str | None = None,
          quote: str | None = None):
    """Decorator registering ``check(evidence) -> Verdict`` as the claim ``id`` about ``exp_id``.

    ``id`` is a stable slug (``magd-beats-best-fixed-step``). A built-in claim gives only
    ``exp_id`` and ``id``: its metadata is its table in ``claims.toml`` (:func:`declarations`).
    A plug-in gives the metadata as arguments: ``label`` (the paper's figure/table), ``text``,
    ``statistic`` (one of :data:`STATISTICS`), ``rule`` (the rule of the verdict in words),
    and optionally ``unit`` and ``quote`` (the sentence of the paper the claim comes from).
    """
    given = {k: v for k, v in (("label", label), ("text", text), ("statistic", statistic),
                               ("unit", unit), ("rule", rule), ("quote", quote))
             if v is not None}
    if given:
        where = f"claim({exp_id!r}, {id!r})"
        if id in declarations().get(exp_id, {}):
            raise ConfigError(f"{where}: the claim is declared in claims.toml "
                              f"[{exp_id}.{id}]; register its check with claim({exp_id!r}, "
                              f"{id!r}) alone.")
        meta = _checked(where, given)
    else:
        meta = declarations().get(exp_id, {}).get(id)
        if meta is None:
            raise ConfigError(f"claim({exp_id!r}, {id!r}): claims.toml has no table "
                              f"[{exp_id}.{id}]; declare the claim there (a built-in) or give "
                              f"its metadata as keywords of claim() (a plug-in).")

    def deco(fn):
        if given and fn.__module__.startswith(f"{__package__}."):
            raise ConfigError(f"claim({exp_id!r}, {id!r}) in {fn.__module__}: a built-in "
                              f"claim declares its metadata in claims.toml, not as keywords.")
        c = Claim(exp_id, id, meta["label"], meta["text"], meta["statistic"], meta["rule"], fn,
                  meta["unit"], meta["quote"])
        lst = CLAIMS.setdefault(exp_id, [])
        lst[:] = [x for x in lst if x.id != id] + [c]   # a re-import replaces, never doubles
        return fn

    return deco


def comparison_table(exp_id: str):
    """Decorator registering ``fn(summary) -> list[Comparison]`` for ``exp_id``."""

    def deco(fn):
        _COMPARISONS[exp_id] = fn
        return fn

    return deco


def _load() -> None:
    """Import every experiment module (the built-in claims modules register their checks)
    and check that every claim of ``claims.toml`` has its check."""
    from .catalog import all_experiments

    all_experiments(include_hidden=True)
    check_declarations()


# --------------------------------------------------------------------------------------
# the declarations of the built-in claims (claims.toml)
def _checked(where: str, meta: dict) -> dict:
    """``meta`` with every key of :data:`CLAIM_KEYS` (``unit``, ``quote``: ``""`` when left
    out), after checking its keys, their values and the statistic; errors name ``where``."""
    unknown = [k for k in meta if k not in CLAIM_KEYS]
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; the keys of a claim are "
                          f"{list(CLAIM_KEYS)}.")
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        raise ConfigError(f"{where}: missing key {missing[0]!r}; a claim needs "
                          f"{list(REQUIRED_KEYS)}.")
    for k, v in meta.items():
        if not isinstance(v, str):
            raise ConfigError(f"{where}: the key {k!r} must be a string. Got {v!r} instead.")
    if meta["statistic"] not in STATISTICS:
        raise ConfigError(f"{where}: the key 'statistic' must be one of {list(STATISTICS)}. "
                          f"Got {meta['statistic']!r} instead.")
    return {k: meta.get(k, "") for k in CLAIM_KEYS}


def _fields(text: str) -> list:
    """The ``(literal, name, arguments, conversion)`` pieces of ``text``: ``{name: ARG | ARG}``
    read as a format field (its format spec the arguments)."""
    return list(string.Formatter().parse(text))


def _expand(where: str, key: str, text: str, words: dict, used: set) -> str:
    """``text`` with every ``{name}`` / ``{name: ARG | ARG}`` replaced by its words: the
    experiment's own ``words`` (templates on ``{0}``, ``{1}``, …) or :data:`RULE_WORDS`."""
    try:
        pieces = _fields(text)
    except ValueError as exc:
        raise ConfigError(f"{where}: the key {key!r} has a stray brace ({exc}).") from None
    out = []
    for literal, name, spec, conv in pieces:
        out.append(literal)
        if name is None:
            continue
        ref = "{" + name + (f":{spec}" if spec else "") + "}"
        args = [a.strip() for a in spec.split("|")] if spec.strip() else []
        if conv:
            raise ConfigError(f"{where}: the key {key!r} names words as {ref!r} with a "
                              f"conversion (!{conv}); write {{name: ARG | ARG}}.")
        if name in words:
            n = len({f for _, f, _, _ in _fields(words[name]) if f is not None})
            if len(args) != n:
                raise ConfigError(f"{where}: the key {key!r} gives {ref} {len(args)} "
                                  f"argument(s); the words {name!r} take {n}.")
            out.append(words[name].format(*args))
            used.add(name)
        elif name in RULE_WORDS:
            try:
                out.append(RULE_WORDS[name](*args))
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"{where}: the key {key!r} names {ref}: {exc}.") from None
        else:
            raise ConfigError(f"{where}: the key {key!r} names unknown words {{{name}}}; "
                              f"known are the experiment's words {sorted(words)} and the "
                              f"standard rules {sorted(RULE_WORDS)}.")
    return "".join(out)


def _words(exp_id: str, table, source: str) -> dict[str, str]:
    where = f"{source} [{exp_id}.words]"
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: must be a table of words. Got {table!r} instead.")
    for name, v in table.items():
        if not isinstance(v, str):
            raise ConfigError(f"{where}: the words {name!r} must be a string. Got {v!r} "
                              f"instead.")
        if name in RULE_WORDS:
            raise ConfigError(f"{where}: the words {name!r} would hide the standard rule "
                              f"of that name; choose another name.")
        bad = [f for _, f, _, _ in _fields(v) if f is not None and not f.isdigit()]
        if bad:
            raise ConfigError(f"{where}: the words {name!r} may hold only {{0}}, {{1}}, … "
                              f"(its arguments). Got {{{bad[0]}}}.")
    return table


def read_declarations(text: str, source: str = "claims.toml") -> dict[str, dict[str, dict]]:
    """The claims declared in the TOML ``text``: ``{exp_id: {claim id: metadata}}``, in the
    file's order, each metadata with every key of :data:`CLAIM_KEYS` and its words expanded
    (the format: the header of ``claims.toml``). Raises :class:`~trustloc.errors.ConfigError`
    naming the claim and the key of an unknown or missing key, an unknown statistic, an
    unknown word, or words of ``[EXPERIMENT-ID.words]`` that no claim uses."""
    out: dict[str, dict[str, dict]] = {}
    for exp_id, table in tomllib.loads(text).items():
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: {exp_id!r} must be a table of claims "
                              f"([{exp_id}.CLAIM-ID]). Got {table!r} instead.")
        words = _words(exp_id, table.get("words", {}), source)
        used: set = set()
        entries = out.setdefault(exp_id, {})
        for cid, entry in table.items():
            if cid == "words":
                continue
            where = f"{source} [{exp_id}.{cid}]"
            if not isinstance(entry, dict):
                raise ConfigError(f"{where}: must be a table (label, text, statistic, rule, "
                                  f"quote). Got {entry!r} instead.")
            meta = _checked(where, entry)
            for k in WORDED_KEYS:
                meta[k] = _expand(where, k, meta[k], words, used)
            entries[cid] = meta
        unused = [w for w in words if w not in used]
        if unused:
            raise ConfigError(f"{source} [{exp_id}.words]: the words {unused[0]!r} are used "
                              f"by no claim of {exp_id}; remove them.")
    return out


@functools.cache
def declarations() -> dict[str, dict[str, dict]]:
    """The built-in claims' metadata, ``{exp_id: {claim id: {key: text}}}``: read once from
    ``claims.toml`` (package data of :mod:`trustloc.experiments`; :func:`read_declarations`)."""
    text = resources.files(__package__).joinpath("claims.toml").read_text(encoding="utf-8")
    return read_declarations(text)


def check_declarations() -> None:
    """Every claim of ``claims.toml`` has its check registered (run whenever the claims are
    read, :func:`claims_of`, once the built-in modules are imported)."""
    for exp_id, entries in declarations().items():
        have = {c.id for c in CLAIMS.get(exp_id, ())}
        for cid in entries:
            if cid not in have:
                module = exp_id.replace("-", "_") + "_claims.py"
                raise ConfigError(f"claims.toml [{exp_id}.{cid}]: no check is registered for "
                                  f"the claim; put @claim({exp_id!r}, {cid!r}) above its "
                                  f"check (in {module}) or remove the table.")


def claims_of(exp_id: str) -> list[Claim]:
    """The claims registered for ``exp_id`` (every experiment module imported first)."""
    _load()
    return list(CLAIMS.get(exp_id, []))


def comparisons(exp_id: str, summary: dict) -> list[Comparison]:
    """The paper-vs-ours rows of ``exp_id`` (empty where none are registered or computable)."""
    _load()
    fn = _COMPARISONS.get(exp_id)
    if fn is None:
        return []
    try:
        return fn(summary)
    except (MissingNumber, TypeError, ValueError, KeyError, IndexError):
        # the table shows what it can: nothing rather than a wrong number
        return []


def evaluate_claims(exp_id: str, summary: dict, rows: list | None = None) -> list[dict]:
    """Every claim of ``exp_id`` on this run: the list written to ``claims.json``."""
    return [c.entry(summary, rows) for c in claims_of(exp_id)]


def overall(entries: list[dict]) -> tuple[str, str]:
    """The verdict line of an experiment from its claims' entries: ``(status, text)``.

    ``holds`` if every evaluated claim holds, ``does not hold`` if every one does not,
    ``partly`` otherwise; ``not evaluated`` when none could be evaluated. The text counts
    the claims of each verdict.
    """
    ev = [e for e in entries if e["verdict"] != NOT_EVALUATED]
    if not ev:
        return NOT_EVALUATED, ("no claim of the paper is registered for this experiment"
                               if not entries else "no claim could be evaluated")
    counts = {s: sum(e["verdict"] == s for e in ev) for s in (HOLDS, PARTLY, NOT_HOLD)}
    if counts[HOLDS] == len(ev):
        status = HOLDS
    elif counts[NOT_HOLD] == len(ev):
        status = NOT_HOLD
    else:
        status = PARTLY
    parts = [f"{n} {s}" for s, n in counts.items() if n]
    n_ne = len(entries) - len(ev)
    text = f"of {len(ev)} claims: " + ", ".join(parts) + (
        f"; {n_ne} not evaluated" if n_ne else "")
    if any(e.get("few_runs") for e in ev):
        text += "; too few runs for firm verdicts (a quick run)"
    return status, text


# --------------------------------------------------------------------------------------
# reading the evidence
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


def is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


@dataclass
class Evidence:
    """What a claim is checked on: the run's summary and its rows (``results.csv``)."""

    summary: dict
    rows: list | None = None
    #: set once a check reads the per-run rows (then ``n`` of its verdict counts runs)
    used_runs: bool = False

    def get(self, path: str):
        return get(self.summary, path)

    def runs(self, value="error_m", by: str | tuple = (), **where) -> dict:
        """Per-run values of the rows ``kind = "run"`` matching ``where``.

        ``value`` is a column name or a function of the row (``None``: skipped).

        Returns ``{key: {run: value}}`` with ``key`` the values of the columns ``by`` (a
        tuple of them, or the value itself for one column; ``None`` without ``by``), and
        the runs identified by the row's ``run`` and the other columns that tell worlds
        apart (``block``, ``cell``).

        Raises :class:`NoRuns` when no such row exists.
        """
        self.used_runs = True
        single = isinstance(by, str)
        cols = (by,) if single else tuple(by)
        out: dict = {}
        for r in self.rows or ():
            if r.get("kind") != "run":
                continue
            if any(r.get(k) != v for k, v in where.items()):
                continue
            key = r.get(cols[0]) if single else (tuple(r.get(c) for c in cols) or None)
            x = value(r) if callable(value) else r.get(value)
            if x is None:
                continue
            out.setdefault(key, {})[(r.get("noise"), r.get("run"))] = float(x)
        if not out:
            what = ", ".join(f"{k} = {v!r}" for k, v in where.items())
            raise NoRuns(f"for {what or 'this claim'}")
        return out

    def series(self, value: str = "error_m", **where) -> dict:
        """``{run: value}`` of one selection (:meth:`runs` without ``by``)."""
        return self.runs(value, **where)[None]


# --------------------------------------------------------------------------------------
# statistics
def paired(a: dict, b: dict) -> tuple[float, float, int]:
    """Mean and standard error of ``a[run] − b[run]`` over the runs both hold (finite)."""
    keys = [k for k in a if k in b and math.isfinite(a[k]) and math.isfinite(b[k])]
    n = len(keys)
    if n == 0:
        raise ValueError("no run is common to both sides of the difference")
    d = np.array([a[k] - b[k] for k in keys])
    se = float(d.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    return float(d.mean()), se, n


def mean_se(a: dict) -> tuple[float, float, int]:
    """Mean and standard error of the finite values of ``{run: value}``."""
    x = np.array([v for v in a.values() if math.isfinite(v)])
    if x.size == 0:
        raise ValueError("no finite run")
    se = float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else float("nan")
    return float(x.mean()), se, int(x.size)


def difference_status(est: float, se: float, z: float = Z) -> str:
    """Holds when ``est`` (signed so that the paper's direction is positive) exceeds
    ``z`` SE, does not hold when it is below −``z`` SE, partly otherwise."""
    if not (math.isfinite(est) and math.isfinite(se)):
        return NOT_EVALUATED
    if est > z * se:
        return HOLDS
    if est < -z * se:
        return NOT_HOLD
    return PARTLY


def decide(*, holds: bool, fails: bool) -> str:
    """The status of a rule with a band between its two conditions: holds when ``holds``,
    does not hold when ``fails``, partly otherwise."""
    return HOLDS if holds else (NOT_HOLD if fails else PARTLY)


def ladder(*, holds: bool, partly: bool) -> str:
    """The status of a rule with a looser second tier: holds when ``holds``, partly when
    ``partly``, does not hold otherwise."""
    return HOLDS if holds else (PARTLY if partly else NOT_HOLD)


def all_or_none(statuses) -> str:
    """Holds when every status holds, does not hold when every one does not, partly
    otherwise."""
    sts = list(statuses)
    return decide(holds=all(s == HOLDS for s in sts), fails=all(s == NOT_HOLD for s in sts))


def interval_above(lo: float, hi: float, threshold: float) -> str:
    """An interval against a threshold the value should exceed: holds when the interval lies
    above it, does not hold when it lies below it, partly when it straddles it."""
    return decide(holds=lo > threshold, fails=hi < threshold)


def interval_below(lo: float, hi: float, threshold: float) -> str:
    """An interval against a threshold the value should stay under: holds when the interval
    lies below it, does not hold when it lies above it, partly when it straddles it."""
    return decide(holds=hi < threshold, fails=lo > threshold)


def paired_rule(diff: str) -> str:
    """The words of :func:`difference_verdict` on the paired difference ``diff``."""
    return (f"holds when {diff} exceeds 2 SE (paired over runs), does not hold when it is "
            f"below −2 SE, partly otherwise")


def combine_rule(rows: str) -> str:
    """The words of :func:`combine` over ``rows``: ``"both modes"`` or ``"every row"``."""
    if rows.startswith("both "):
        return f"holds when {rows} hold, does not hold when neither does, partly otherwise"
    return f"holds when {rows} holds, does not hold when none does, partly otherwise"


def difference_verdict(a: dict, b: dict, what: str, unit: str = "m") -> Verdict:
    """``a − b`` paired over runs, in the paper's direction (positive: the paper's claim),
    decided by :func:`difference_status`."""
    est, se, n = paired(a, b)
    st = difference_status(est, se)
    return Verdict(st, f"{what}: {est:+.3f} ± {se:.3f} {unit} (paired over {n} runs; "
                       f"{abs(est) / se if se else math.inf:.1f} SE)", est, se, None, n)


def combine(parts: list[tuple[str, Verdict]], what: str = "rows") -> Verdict:
    """One verdict over several rows: holds when every row holds, does not hold when every
    row does not, partly otherwise. The estimate is that of the row with the weakest case
    (the smallest estimate / SE)."""
    ev = [(k, v) for k, v in parts if v.status != NOT_EVALUATED]
    if not ev:
        return Verdict(NOT_EVALUATED, "; ".join(f"{k}: {v.reason}" for k, v in parts))
    sts = [v.status for _, v in ev]
    st = all_or_none(sts)
    k_hold = sum(s == HOLDS for s in sts)

    def z(v):
        if v.estimate is None or not v.se:
            return math.inf
        return v.estimate / v.se

    weakest = min(ev, key=lambda kv: z(kv[1]))[1]
    reason = (f"holds in {k_hold} of {len(ev)} {what}: "
              + "; ".join(f"{k}: {v.reason}" for k, v in ev))
    return Verdict(st, reason, weakest.estimate, weakest.se, weakest.interval,
                   min(v.n for _, v in ev if v.n is not None) if any(
                       v.n is not None for _, v in ev) else None)


def paired_rows(rows, what: str = "rows") -> Verdict:
    """One paired difference per row, combined (:func:`combine`): ``rows`` yields
    ``(label, a, b, what of a − b)`` for :func:`difference_verdict`, each decided before the
    next is read."""
    return combine([(label, difference_verdict(a, b, diff)) for label, a, b, diff in rows],
                   what)


def share_status(k: int, n: int, partly_from: float | None = None) -> str:
    """All of ``n``: holds; none: does not hold; some: partly (``n = 0``: not evaluated).
    With ``partly_from``, fewer than that share of ``n`` does not hold either."""
    if n == 0:
        return NOT_EVALUATED
    if k == n:
        return HOLDS
    if k == 0 or (partly_from is not None and k < partly_from * n):
        return NOT_HOLD
    return PARTLY


def share_verdict(k: int, n: int, reason: str, *, estimate: float | None = None,
                  partly_from: float | None = None) -> Verdict:
    """:func:`share_status` of ``k`` of ``n`` as a verdict on ``n`` rows; its estimate is
    ``k / n`` unless ``estimate`` is given."""
    if estimate is None:
        estimate = k / n if n else None
    return Verdict(share_status(k, n, partly_from), reason, estimate, None, None, n)


def share_of_steps(v, rising: bool) -> tuple[int, int]:
    """``(k, n)``: at how many of the ``n`` steps of the curve ``v`` it rises (``rising``)
    or falls."""
    k = sum((b > a) if rising else (b < a) for a, b in zip(v, v[1:]))
    return k, len(v) - 1


def steps_verdict(v, rising: bool, reason: str) -> Verdict:
    """:func:`share_verdict` of :func:`share_of_steps` of the curve ``v``; ``reason`` is a
    format string of ``k``, ``n``, ``first`` and ``last`` (the curve's ends)."""
    k, n = share_of_steps(v, rising)
    return share_verdict(k, n, reason.format(k=k, n=n, first=v[0], last=v[-1]))


def steps_rule(steps: str, curve: str, rising: bool) -> str:
    """The words of :func:`share_of_steps` decided by :func:`share_status`."""
    return (f"the share of {steps} at which {curve} {'rises' if rising else 'falls'}: holds "
            f"at every step, does not hold at none, partly otherwise")


#: the rule of :func:`level_verdict`
LEVEL_RULE = ("ours / paper − 1 with its standard error: holds when within ±15 % by more than "
              "2 SE, does not hold when outside ±50 % by more than 2 SE, partly otherwise")


def level_verdict(mean: float, se: float, paper: float, n: int) -> Verdict:
    """Our mean error (``mean ± se`` over ``n`` runs) against the paper's (:data:`LEVEL_RULE`)."""
    d, s = abs(mean / paper - 1), se / paper
    return Verdict(decide(holds=d + 2 * s <= 0.15, fails=d - 2 * s > 0.5),
                   f"ours {mean:.2f} ± {se:.2f} m, paper {paper:.2f} m "
                   f"({100 * (mean / paper - 1):+.0f} %; holds within 15 %)", mean, se, None, n)


def interval_status(lo: float, hi: float, target_lo: float, target_hi: float) -> str:
    """An interval against the paper's range: holds when it lies inside, does not hold
    when it lies wholly outside, partly when they overlap."""
    if target_lo <= lo and hi <= target_hi:
        return HOLDS
    if hi < target_lo or lo > target_hi:
        return NOT_HOLD
    return PARTLY


def bootstrap(matrix: np.ndarray, stat: Callable[[np.ndarray], float], *,
              n_boot: int = N_BOOT, seed: int = 0, level: float = 0.95) -> tuple:
    """A percentile bootstrap interval of ``stat(matrix)`` over its rows (the runs).

    ``matrix`` is (runs, ...) — every run's values on each setting, resampled whole (the
    pairing is kept). The resampling draws from its own fixed seed, so the interval is a
    function of the data. Returns ``(estimate, low, high)``.
    """
    m = np.asarray(matrix, float)
    rng = np.random.default_rng(seed)
    est = float(stat(m))
    idx = rng.integers(0, m.shape[0], size=(n_boot, m.shape[0]))
    vals = np.array([stat(m[i]) for i in idx], float)
    a = (1 - level) / 2
    return est, float(np.quantile(vals, a)), float(np.quantile(vals, 1 - a))


def run_matrix(series: dict) -> tuple[list, np.ndarray]:
    """``{setting: {run: value}}`` as (settings, (runs, settings) array) over the runs every
    setting holds."""
    keys = list(series)
    common = set.intersection(*(set(series[k]) for k in keys)) if keys else set()
    runs = sorted(common, key=str)
    if not runs:
        raise ValueError("no run is common to every setting")
    return keys, np.array([[series[k][r] for k in keys] for r in runs], float)


def ratio_rule(what: str, threshold: float) -> str:
    """The words of :func:`ratio_verdict` for the ratio ``what``."""
    return (f"ratio of the mean errors {what}, with a 95 % bootstrap interval over runs: holds "
            f"when the interval lies above {threshold:g}, does not hold when it lies below "
            f"{threshold:g}, partly otherwise")


def _rising(direction: str) -> bool:
    if direction not in ("rises", "falls"):
        raise ValueError(f"the direction must be 'rises' or 'falls', not {direction!r}")
    return direction == "rises"


#: the words of the standard rules by the names ``claims.toml`` gives them
#: (``{paired_rule: E − E_d}``, ``{ratio_rule: A / B | 2}``, ``{LEVEL_RULE}``), each called
#: with the arguments' words
RULE_WORDS: dict[str, Callable[..., str]] = {
    "paired_rule": paired_rule,
    "combine_rule": combine_rule,
    "ratio_rule": lambda what, threshold: ratio_rule(what, float(threshold)),
    "steps_rule": lambda steps, curve, direction: steps_rule(steps, curve, _rising(direction)),
    "LEVEL_RULE": lambda: LEVEL_RULE,
}


def ratio_verdict(a: dict, b: dict, threshold: float, describe: Callable) -> Verdict:
    """The ratio of the mean errors ``a`` / ``b`` over the runs both hold, with a bootstrap
    interval, decided by :func:`interval_above` ``threshold``; ``describe(est, lo, hi)``
    gives the reason."""
    _, m = run_matrix({"a": a, "b": b})
    est, lo, hi = bootstrap(m, lambda x: x[:, 0].mean() / x[:, 1].mean())
    return Verdict(interval_above(lo, hi, threshold), describe(est, lo, hi), est, None,
                   (lo, hi), m.shape[0])


def stratified_paired(a: dict, b: dict) -> tuple[float, float, int]:
    """``a − b`` paired over runs within each stratum (``{stratum: {run: value}}``), the
    estimate the unweighted mean of the strata's means (as a summary averaging over n_a
    does) and its standard error ``sqrt(Σ se_s²) / S``."""
    strata = [s for s in a if s in b]
    if not strata:
        raise ValueError("no stratum is common to both sides of the difference")
    parts = [paired(a[s], b[s]) for s in strata]
    est = float(np.mean([p[0] for p in parts]))
    se = float(math.sqrt(sum(p[1] ** 2 for p in parts)) / len(parts))
    return est, se, int(sum(p[2] for p in parts))


def stratified_verdict(a: dict, b: dict, what: str, unit: str = "m") -> Verdict:
    """:func:`stratified_paired` decided by :func:`difference_status`."""
    est, se, n = stratified_paired(a, b)
    return Verdict(difference_status(est, se),
                   f"{what}: {est:+.3f} ± {se:.3f} {unit} (paired over {n} runs; "
                   f"{abs(est) / se if se else math.inf:.1f} SE)", est, se, None, n)

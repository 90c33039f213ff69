"""The docs' generated blocks against the recorded full run (fast: reads JSON only)."""

from __future__ import annotations

from pathlib import Path

import pytest

from trustloc.experiments import _claims as claims
from trustloc.report import docblocks

ROOT = Path(__file__).resolve().parents[1]
RECORDED = ROOT / docblocks.RECORDED

needs_record = pytest.mark.skipif(not RECORDED.is_dir(),
                                  reason="no recorded full run in docs/repro/full-run")


@needs_record
def test_every_generated_block_matches_the_recorded_run():
    stale = docblocks.stale(ROOT)
    assert not stale, (f"generated blocks differ from the recorded run in {sorted(stale)}: "
                       f"run python benchmarks/refresh_docs.py (never edit them by hand)")


@needs_record
def test_a_number_edited_by_hand_is_caught():
    rec = docblocks.Recorded(RECORDED)
    page = ROOT / "README.md"
    text = page.read_text(encoding="utf-8")
    assert "<!-- gen:headline -->" in text
    good = docblocks.render(text, rec)
    assert good == text
    i = text.index("<!-- gen:headline -->")
    j = text.index("<!-- /gen:headline -->")
    body = text[i:j]
    k = next(n for n, ch in enumerate(body) if ch.isdigit() and n > len("<!-- gen:headline"))
    edited = text[:i] + body[:k] + str((int(body[k]) + 1) % 10) + body[k + 1:] + text[j:]
    assert docblocks.render(edited, rec) != edited
    # an inline value too
    s = "MAGD <!-- v:magd-step-size:magd_error_m -->9.99<!-- /v --> m"
    assert docblocks.render(s, rec) != s


@needs_record
def test_recorded_claims_follow_their_rules():
    """In every claims.json of the recorded run no paired difference reads "holds" with
    |estimate| < 2 SE, and every verdict is one of the four."""
    rec = docblocks.Recorded(RECORDED)
    ids = rec.experiments()
    assert len(ids) >= 14
    for e in ids:
        for c in rec.claims(e):
            assert set(c) == set(claims.FIELDS), (e, c["id"])
            assert c["verdict"] in claims.STATUSES
            if c["statistic"] == "paired_difference" and c["verdict"] == claims.HOLDS:
                assert abs(c["estimate"]) >= 2 * c["se"], (e, c["id"])
            assert not c["few_runs"], (e, c["id"])      # a full run


def test_render_rejects_an_unknown_block(tmp_path):
    from trustloc.errors import InputError

    (tmp_path / "x").mkdir()
    rec = docblocks.Recorded(tmp_path)
    with pytest.raises(InputError, match="Unknown generated block"):
        docblocks.render("<!-- gen:nope -->\n<!-- /gen:nope -->", rec)
    assert docblocks.pm({"estimate": 0.0123, "se": 0.0456, "unit": "m",
                         "statistic": "paired_difference"}) == "+0.012 ± 0.046 m"


# ------------------------------------------------------------------------------------------
# no hand-typed result in the docs' prose (issue 18, item 6)
#
# The rule, stated: in README.md and docs/**/*.md (not docs/reference/ nor the recorded run
# docs/repro/full-run/, and not docs/repro/readings.md, which benchmarks/readings_study.py
# writes whole), outside fenced code, inline code, HTML comments, generated blocks
# (``<!-- gen:NAME -->`` … ``<!-- /gen:NAME -->``, and the blocks other scripts write between
# ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->``: the readings study, the Hanyang and
# asynchronous-ranging tables) and inline values (``<!-- v:… -->…<!-- /v -->``), a
# *result-like number* is
#
# * a number with a fractional part followed by a unit of a result: m, m², cm, mm, %, s,
#   ms, µs, min, h, ×, dB, dBm, m/s, msg/s, ranges/s, steps/s (``1.71 m``, ``0.7 %``,
#   ``3.9 ms``, ``2.3×``); or
# * any number followed by ``±`` (``0.012 ± 0.045``), or a number with a fractional part
#   after it (``(± 0.06)``).
#
# Integers with a unit (``50 m``, ``600 m²``, ``15 s``) are mostly the paper's parameters and
# are not matched, nor is the value given to a named parameter (a field of a trustloc
# configuration class: ``\`epoch_s\` = 0.1 s``); a
# number with a fractional part that is an input is listed in TYPED_NUMBER_ALLOWED with its
# page, and nothing else may be. (The rule is narrow on purpose: integers and unit-less
# results are left to review.)
import re  # noqa: E402

_FENCE = re.compile(r"^(```|~~~)[^\n]*\n.*?^\1[ \t]*$", re.S | re.M)
_GENERATED = (re.compile(r"<!-- gen:(?P<n>[a-z-]+)[^>]*-->.*?<!-- /gen:(?P=n) -->", re.S),
              re.compile(r"<!-- ([a-z-]+):begin -->.*?<!-- \1:end -->", re.S),
              re.compile(r"<!-- [vcp]:[^>]*?-->.*?<!-- /v -->", re.S),
              re.compile(r"<!--.*?-->", re.S))
_INLINE_CODE = re.compile(r"``.*?``|`[^`\n]*`")
#: the value given to a named parameter, ``\`epoch_s\` = 0.1 s``: an input, not a result
_PARAMETER_VALUE = re.compile(r"(`([A-Za-z_][\w.]*)`\s*=\s*)[-+−]?\d+(?:\.\d+)?")


def _config_fields() -> frozenset:
    """The field names of every trustloc configuration class (the named parameters)."""
    import dataclasses

    from trustloc.config import Config
    from trustloc.experiments.catalog import all_experiments
    from trustloc.real import pipeline  # noqa: F401  (LocalizeConfig)

    all_experiments()

    def subs(c):
        for s in c.__subclasses__():
            yield s
            yield from subs(s)

    return frozenset(f.name for c in subs(Config) if dataclasses.is_dataclass(c)
                     for f in dataclasses.fields(c))


_FIELDS: list = []
_UNIT = r"(?:m/s²|m/s|msg/s|ranges/s|steps/s|m²|cm|mm|ms|µs|min|dBm|dB|m|%|s|h|×)"
RESULT_NUMBER = re.compile(r"(?<![\w.^/√−-])[-+−]?\d+\.\d+\s?" + _UNIT + r"(?![\w²³])"
                           r"|(?<![\w.])[-+−]?\d+(?:\.\d+)?\s?±|±\s?\d+\.\d+")
#: (page, the matched text): inputs, not results — each with why
TYPED_NUMBER_ALLOWED = {
    ("docs/reproduction.md", "0.316 m"),     # σ_p,min = √0.1 m, the paper's floor (tab:setup2)
    ("docs/reproduction.md", "28.9 m"),      # R_z where the ball's cube is a cube (√(50²/3))
    ("docs/reproduction.md", "0.1 s"),       # Δt of the security scenario (our choice)
    ("docs/repro/security.md", "0.1 s"),     # the same Δt
    ("docs/repro/models-bounds.md", "28.9 m"),  # R_z of the cube, as in reproduction.md
    ("docs/repro/estimators.md", "1.5 m"),     # α₀ of GDParams (Sec. V-B)
    ("docs/monitor.md", "0.25 s"),              # the read endpoints' answer cache (a setting)
}
_EXCLUDED_PAGES = ("docs/repro/readings.md",)


def prose(text: str) -> str:
    """``text`` with code, comments and generated parts blanked (line numbers kept)."""
    def blank(m):
        return "\n" * m.group(0).count("\n")

    text = _FENCE.sub(blank, text)
    for rx in _GENERATED:
        text = rx.sub(blank, text)
    if not _FIELDS:
        _FIELDS.append(_config_fields())
    text = _PARAMETER_VALUE.sub(
        lambda m: m.group(1) if m.group(2).rsplit(".", 1)[-1] in _FIELDS[0] else m.group(0),
        text)
    return _INLINE_CODE.sub(" ", text)


def typed_numbers(page: str, text: str) -> list[str]:
    """``"page:line: number"`` for every result-like number typed in ``text``'s prose."""
    out = []
    for i, line in enumerate(prose(text).splitlines(), 1):
        for m in RESULT_NUMBER.finditer(line):
            hit = m.group(0).strip()
            if (page, hit) not in TYPED_NUMBER_ALLOWED:
                out.append(f"{page}:{i}: {hit!r}")
    return out


def _doc_pages():
    pages = [ROOT / "README.md"] + sorted((ROOT / "docs").rglob("*.md"))
    for p in pages:
        rel = p.relative_to(ROOT).as_posix()
        if rel.startswith(("docs/reference/", "docs/repro/full-run/", "docs/_build/")) \
                or rel in _EXCLUDED_PAGES:
            continue
        yield rel, p.read_text(encoding="utf-8")


def test_no_result_number_typed_in_the_docs_prose():
    hits = [h for rel, text in _doc_pages() for h in typed_numbers(rel, text)]
    assert not hits, ("numbers typed by hand in the docs' prose (put them in a generated "
                      "block or an inline value of trustloc.report.docblocks, or remove "
                      f"them; {len(hits)}):\n" + "\n".join(hits))


def test_the_typed_number_rule_can_fail():
    """The rule catches a result typed into prose, in a table and beside ±, and ignores
    code, comments, generated blocks, inline values and the paper's integer parameters."""
    text = ("MAGD reaches 1.71 m here.\n| TAD | 5.09 m | 0.7 % |\nlead 0.012 ± 0.045\n"
            "`1.71 m` in code, <!-- 1.71 m --> in a comment, a 50 m range, 600 m², T = 15 s\n"
            "```\n1.71 m\n```\n<!-- gen:headline -->\n| 1.71 m |\n<!-- /gen:headline -->\n"
            "MAGD <!-- v:magd-step-size:magd_error_m -->1.71<!-- /v --> m; 3.9 ms, 2.3×\n"
            "its SE (± 0.06)\n")
    got = typed_numbers("docs/x.md", text)
    assert [g.split(": ", 1)[1] for g in got] == [
        "'1.71 m'", "'5.09 m'", "'0.7 %'", "'0.012 ±'", "'3.9 ms'", "'2.3×'", "'± 0.06'"], got
    assert [g.split(":")[1] for g in got] == ["1", "2", "2", "3", "11", "11", "12"]
    # a named parameter's value is an input
    assert typed_numbers("docs/x.md", "every `epoch_s` = 0.1 s, at most 0.3 s old") == [
        "docs/x.md:1: '0.3 s'"]
    assert typed_numbers("docs/x.md", "`magd_error_m` = 1.71 m") == [
        "docs/x.md:1: '1.71 m'"]                        # a summary key is no parameter
    # the allow-list is per page
    assert typed_numbers("docs/reproduction.md", "σ_p,min = 0.316 m") == []
    assert typed_numbers("docs/x.md", "σ_p,min = 0.316 m") == ["docs/x.md:1: '0.316 m'"]
    # an edited copy of a real page fails
    text = (ROOT / "docs" / "reproduction.md").read_text(encoding="utf-8")
    assert typed_numbers("docs/reproduction.md", text + "\nTAD gives 2.06 m.\n")


def test_readings_pages_match_the_recorded_study():
    """docs/repro/readings.md and reproduction.md's readings blocks are what the recorded
    readings study (benchmarks/records/readings-study-*.json) gives."""
    import json
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import readings_report
        import readings_study
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    record = readings_study.RECORD
    data = json.loads(record.read_text(encoding="utf-8"))
    pages = readings_report.write_docs(data["full"], readings_study.readings(), write=False,
                                       source=record.relative_to(ROOT).as_posix())
    for rel, text in pages.items():
        assert (ROOT / rel).read_text(encoding="utf-8") == text, (
            f"{rel} differs from the recorded readings study: run python "
            f"benchmarks/readings_study.py --docs --json {record.relative_to(ROOT)} "
            f"(never edit the generated tables by hand)")


def test_replace_marked_rewrites_only_its_block():
    from trustloc.errors import InputError

    text = "a\n<!-- s:begin -->\nold\n<!-- s:end -->\nb\n"
    assert docblocks.replace_marked(text, "s", "new") == \
        "a\n<!-- s:begin -->\n\nnew\n\n<!-- s:end -->\nb\n"
    with pytest.raises(InputError, match="no <!-- t:begin -->"):
        docblocks.replace_marked(text, "t", "new")


def test_bench_spread_counts_each_record_and_its_target(tmp_path):
    """The spread block over records: lowest / median / highest of each figure, and the
    records meeting its target counted (a figure missing from a record is not counted)."""
    import json

    run = tmp_path / "docs" / "repro" / "full-run"
    run.mkdir(parents=True)
    recs = tmp_path / "benchmarks" / "records"
    recs.mkdir(parents=True)
    for name, v, extra in (("a.json", 3.0, True), ("b.json", 1.0, False), ("c.json", 2.0, True)):
        rows = [{"figure": "f", "value": v, "unit": "x/s", "target": ">= 2 x/s",
                 "meets_target": v >= 2}]
        if extra:
            rows.append({"figure": "g", "value": 5.0, "unit": "x/s"})
        (recs / name).write_text(json.dumps({"meta": {"load_average_at_start": [0.5],
                                                      "date_utc": "d"},
                                             "benchmarks": {"b": {"rows": rows}}}))
    out = docblocks.block_bench_spread(docblocks.Recorded(run), "b", "a.json", "b.json",
                                       "c.json")
    assert out[2] == "| f | 3 | 1 x/s | 2 x/s | 3 x/s | >= 2 x/s | 2 of 3 |"
    assert out[3].startswith("| g | 2 | 5 x/s | 5 x/s | 5 x/s | – | 0 of 0 |")
    assert len([ln for ln in out if ln.startswith("- `benchmarks/records/")]) == 3

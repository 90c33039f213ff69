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

"""The declarations of the built-in claims (``trustloc/experiments/claims.toml``): read once,
checked strictly at load, every entry with its check; plug-ins keep declaring in Python."""

from __future__ import annotations

from pathlib import Path

import pytest

from trustloc.errors import ConfigError
from trustloc.experiments import _claims as claims
from trustloc.experiments import all_experiments, claims_of, evaluate_claims

ROOT = Path(__file__).resolve().parents[1]

GOOD = '''
[my-exp.words]
why = "the paper says so"
band = "holds within {0}, does not hold beyond {1}"

[my-exp.first]
label = "fig:x"
text = "x grows"
statistic = "share"
rule = "per row: {paired_rule: A − B}; {combine_rule: every row}"
quote = "{why}"

[my-exp."second-1.5"]
label = "fig:y"
text = "y is flat"
statistic = "ratio"
unit = "m"
rule = "{band: 10 % | 50 %}; {ratio_rule: A / B | 2}; {steps_rule: steps | y | falls}"
quote = "{why}"
'''


def _bad(text, *pieces):
    with pytest.raises(ConfigError) as exc:
        claims.read_declarations(text)
    for p in pieces:
        assert p in str(exc.value), str(exc.value)


def test_every_builtin_claim_is_its_table_in_claims_toml_and_every_table_has_a_check():
    exps = all_experiments(include_hidden=True)
    decl = claims.declarations()
    assert set(decl) <= set(exps)
    registered = {e: [c for c in claims_of(e) if c.check.__module__.startswith(
        "trustloc.experiments.")] for e in exps}
    for e, entries in decl.items():
        # the file's order is the order of the claims (claims.json, the report)
        assert [c.id for c in registered[e]] == list(entries), e
        for c in registered[e]:
            assert {k: getattr(c, k) for k in claims.CLAIM_KEYS} == entries[c.id], (e, c.id)
    assert not [c.id for e, cs in registered.items() if e not in decl for c in cs]
    assert sum(len(v) for v in decl.values()) == 53


def test_shared_words_are_named_not_repeated():
    """A rule built from the standard rules' words is those words exactly (their one home is
    beside the verdict helper), and an experiment's shared words are the same in each claim."""
    (c,) = [c for c in claims_of("detector-comparison")
            if c.id == "tad-lowers-error-every-attack"]
    assert c.rule == (f"per attack row: {claims.paired_rule('no detection − TAD')}; "
                      f"{claims.combine_rule('every row')}")
    (lvl,) = [c for c in claims_of("magd-step-size") if c.id == "magd-error-level-matches-paper"]
    assert lvl.rule == claims.LEVEL_RULE
    (st,) = [c for c in claims_of("error-model") if c.id == "sigma-m-grows-with-coverage"]
    assert st.rule == claims.steps_rule("coverage steps", "σ_M", rising=True)
    quotes = {c.id: c.quote for c in claims_of("tad-sensitivity")}
    assert quotes["p-d-rises-with-attack-parameter"] == quotes["p-d-falls-with-p-a"]
    text = (ROOT / "src/trustloc/experiments/claims.toml").read_text(encoding="utf-8")
    assert "{paired_rule:" in text and "exceeds 2 SE (paired over runs)" not in text


def test_a_good_file_reads_with_its_words_expanded_in_order():
    d = claims.read_declarations(GOOD)
    assert list(d["my-exp"]) == ["first", "second-1.5"]
    first, second = d["my-exp"].values()
    assert first["rule"] == (f"per row: {claims.paired_rule('A − B')}; "
                             f"{claims.combine_rule('every row')}")
    assert first["quote"] == second["quote"] == "the paper says so"
    assert (first["unit"], second["unit"]) == ("", "m")
    assert second["rule"] == ("holds within 10 %, does not hold beyond 50 %; "
                              f"{claims.ratio_rule('A / B', 2)}; "
                              f"{claims.steps_rule('steps', 'y', rising=False)}")
    assert list(first) == list(claims.CLAIM_KEYS)


@pytest.mark.parametrize("edit, pieces", [
    (('unit = "m"', 'units = "m"'), ["[my-exp.second-1.5]", "unknown key 'units'"]),
    (('label = "fig:x"\n', ""), ["[my-exp.first]", "missing key 'label'"]),
    (('statistic = "share"', 'statistic = "mean"'),
     ["[my-exp.first]", "'statistic'", "'mean'"]),
    (('statistic = "share"', "statistic = 3"), ["[my-exp.first]", "'statistic'", "string"]),
    (('quote = "{why}"\n\n', 'quote = "{whyy}"\n\n'),
     ["[my-exp.first]", "'quote'", "unknown words {whyy}"]),
    (("{band: 10 % | 50 %}", "{band: 10 %}"), ["[my-exp.second-1.5]", "'rule'", "{band"]),
    (("{steps_rule: steps | y | falls}", "{steps_rule: steps | y | sinks}"),
     ["[my-exp.second-1.5]", "'rule'", "steps_rule", "sinks"]),
    (("{paired_rule: A − B}", "{paired_rule}"), ["[my-exp.first]", "'rule'", "paired_rule"]),
    (('text = "x grows"', 'text = "x grows}"'), ["[my-exp.first]", "'text'", "brace"]),
    (('why = "the paper says so"', 'why = "the paper says so"\nspare = "never used"'),
     ["[my-exp.words]", "'spare'"]),
    (('why = "the paper', 'paired_rule = "x"\nwhy = "the paper'),
     ["[my-exp.words]", "'paired_rule'"]),
])
def test_a_bad_declaration_is_an_error_naming_the_claim_and_the_key(edit, pieces):
    old, new = edit
    assert old in GOOD
    _bad(GOOD.replace(old, new, 1), *pieces)


def test_a_check_without_a_table_is_an_error_naming_it():
    with pytest.raises(ConfigError, match=r"claims.toml has no table \[crlb-altitude.nope\]"):
        claims.claim("crlb-altitude", "nope")


def test_a_table_without_a_check_is_an_error_naming_it(monkeypatch):
    claims_of("crlb-altitude")           # the built-ins loaded
    decl = {**claims.declarations()}
    decl["crlb-altitude"] = {**decl["crlb-altitude"], "no-check-yet": {}}
    monkeypatch.setattr(claims, "declarations", lambda: decl)
    with pytest.raises(ConfigError, match=r"\[crlb-altitude.no-check-yet\]: no check"):
        claims.check_declarations()
    with pytest.raises(ConfigError, match="no-check-yet"):     # whenever claims are read
        evaluate_claims("crlb-altitude", {})


def test_a_plugin_declares_its_claims_as_keywords():
    """The keyword form of claim(...) (docs/guide/plugins.md): metadata given in Python."""
    try:
        @claims.claim("my-plugin-study", "mine-holds", "fig:mine", "mine holds",
                      statistic="share", rule="holds always", quote="we say so")
        def _mine(ev):
            return claims.Verdict(claims.HOLDS, "by construction", 1.0)

        (e,) = evaluate_claims("my-plugin-study", {})
        assert (e["id"], e["verdict"], e["unit"], e["rule"]) == ("mine-holds", claims.HOLDS,
                                                                "", "holds always")
        assert e["text"] == 'mine holds (paper: "we say so")'
        # braces in a plug-in's own words are its words (no expansion)
        claims.claim("my-plugin-study", "braces", "fig:b", "{x}", statistic="share",
                     rule="r")(_mine)
        assert claims.CLAIMS["my-plugin-study"][-1].text == "{x}"
        with pytest.raises(ConfigError, match=r"claim\('my-plugin-study', 'half'\): missing "
                                              r"key 'text'"):
            claims.claim("my-plugin-study", "half", "fig:h", statistic="share", rule="r")
        with pytest.raises(ConfigError, match="'statistic'"):
            claims.claim("my-plugin-study", "odd", "fig:o", "o", statistic="mean", rule="r")
    finally:
        claims.CLAIMS.pop("my-plugin-study", None)


def test_keywords_never_redeclare_a_builtin_claim():
    with pytest.raises(ConfigError, match=r"declared in claims.toml \[crlb-altitude\."):
        claims.claim("crlb-altitude", "scaled-crlb-matches-benchmark", "fig:x", "t",
                     statistic="share", rule="r")

    def check(ev):
        return claims.Verdict(claims.HOLDS, "")

    check.__module__ = "trustloc.experiments.fake_claims"
    with pytest.raises(ConfigError, match="a built-in claim declares its metadata in "
                                          "claims.toml"):
        claims.claim("crlb-altitude", "brand-new", "fig:x", "t", statistic="share",
                     rule="r")(check)
    assert "brand-new" not in {c.id for c in claims.CLAIMS["crlb-altitude"]}


def test_claims_toml_is_in_the_wheel():
    builders = pytest.importorskip("hatchling.builders.wheel")
    files = {f.distribution_path for f in builders.WheelBuilder(str(ROOT))
             .recurse_included_files()}
    assert {"trustloc/experiments/claims.toml", "trustloc/experiments/catalog.toml"} <= files

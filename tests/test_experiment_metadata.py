"""The experiment metadata declared as class keywords, and the shared cell helpers."""

from __future__ import annotations

import pytest

from trustloc.experiments import all_experiments
from trustloc.experiments.base import (
    EUROC_FLIGHT,
    METADATA,
    Experiment,
    SecurityStudy,
    block_cells,
    run_blocks,
)


def test_class_keywords_set_the_attributes():
    class Study(Experiment, id="kw-study", paper_label="fig:x", title="A study",
                grid=("a",), quick={"a": 1}, data_needs=("euroc_flight",)):
        pass

    assert (Study.id, Study.paper_label, Study.title) == ("kw-study", "fig:x", "A study")
    assert Study.grid == ("a",) and Study.quick == {"a": 1}
    assert Study.data_needs == ("euroc_flight",) and Study.hidden is False
    # the class-body form still works and a subclass inherits what it does not set
    class Body(Study):
        title = "Body"

    assert (Body.id, Body.title) == ("kw-study", "Body")


def test_unknown_class_keyword_is_an_error():
    with pytest.raises(TypeError, match="unknown experiment class keywords"):
        class Bad(Experiment, ident="x"):   # noqa: F841
            pass


def test_security_studies_need_the_euroc_flight():
    exps = all_experiments(include_hidden=True)
    studies = {n for n, c in exps.items() if issubclass(c, SecurityStudy)}
    assert {"attack-effectiveness", "crlb-attacks", "detector-comparison", "optimal-attack",
            "tad-sensitivity", "threshold-sweep"} <= studies
    assert all(exps[n].data_needs == EUROC_FLIGHT for n in studies)
    for c in exps.values():
        if c.__module__.startswith("trustloc.experiments."):   # the built-ins (not tests')
            assert c.id and c.title and c.config_class is not None
    assert {"id", "title", "config_class", "quick", "grid"} <= set(METADATA)


def test_run_blocks_and_block_cells():
    assert run_blocks(10, 4) == [4, 4, 2]
    assert run_blocks(3, 5) == [3]
    assert block_cells(2) == [{"block": 0}, {"block": 1}]
    assert block_cells(2, p_a=(0.1, 0.2)) == [
        {"p_a": 0.1, "block": 0}, {"p_a": 0.1, "block": 1},
        {"p_a": 0.2, "block": 0}, {"p_a": 0.2, "block": 1}]
    assert block_cells(1, a=(1, 2), b=("x",)) == [{"a": 1, "b": "x", "block": 0},
                                                   {"a": 2, "b": "x", "block": 0}]

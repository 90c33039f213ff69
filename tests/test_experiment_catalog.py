"""The catalogue of the built-in experiments (``trustloc/experiments/catalog.toml``)."""

from trustloc.experiments import all_experiments
from trustloc.experiments.base import CATALOG_KEYS, Experiment, catalog


def test_every_builtin_experiment_has_an_entry_and_every_entry_an_experiment():
    builtin = {i: c for i, c in all_experiments(include_hidden=True).items()
               if c.__module__.startswith("trustloc.experiments.")}
    entries = catalog()
    assert set(entries) <= set(builtin)
    assert set(builtin) - set(entries) == {"simulate"}   # declares its metadata itself
    for eid, entry in entries.items():
        cls = builtin[eid]
        assert set(entry) <= set(CATALOG_KEYS)
        for name, value in entry.items():
            assert getattr(cls, name) == value, (eid, name)
        assert isinstance(cls.grid, tuple) and cls.title and cls.paper_label
        assert all(not isinstance(v, list) for v in cls.quick.values())


def test_class_keywords_of_an_experiment_outside_the_package_are_kept():
    class Mine(Experiment, id="rp-gain-map", title="mine", grid=("a",)):
        pass

    assert (Mine.title, Mine.grid, Mine.quick, Mine.paper_label) == ("mine", ("a",), {}, "")

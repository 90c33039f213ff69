"""Every parameter set of trustloc is a declared-constraint Config (issue 8, item 1).

For each converted class: the defaults construct, survive the TOML round trip
(``to_toml`` -> ``tomllib`` -> ``from_dict``) unchanged, every field carries a one-line doc,
and a value outside a declared range raises ConfigError naming the key.
"""

from __future__ import annotations

import dataclasses
import importlib
import tomllib

import pytest

from trustloc.config import Config, from_dict, iter_leaves, to_toml
from trustloc.errors import ConfigError

#: (module, class name) of every converted parameter set
CLASSES = [
    ("trustloc.models.ranging", "RangingModel"),
    ("trustloc.models.position", "PositionErrorModel"),
    ("trustloc.estimators.ls", "LSParams"),
    ("trustloc.estimators.wls", "WLSParams"),
    ("trustloc.estimators.l1", "ADMMParams"),
    ("trustloc.estimators.gd", "GDParams"),
    ("trustloc.estimators.gn", "GNParams"),
    ("trustloc.estimators.magd", "MAGDParams"),
    ("trustloc.estimators.magd", "GDTrackerParams"),
    ("trustloc.detectors.tad", "TADParams"),
    ("trustloc.detectors.rp", "RPParams"),
    ("trustloc.detectors.doc", "WDOCDetector"),
    ("trustloc.detectors.doc", "TWDOCDetector"),
    ("trustloc.detectors.recursive", "RecursiveDetector"),
    ("trustloc.detectors.robust", "RAIMDetector"),
    ("trustloc.detectors.robust", "HuberDetector"),
    ("trustloc.detectors.robust", "RANSACDetector"),
    ("trustloc.attacks", "AttackConfig"),
    ("trustloc.mobility.motion", "TargetMotionParams"),
    ("trustloc.mobility.motion", "RandomWaypointParams"),
    ("trustloc.mobility.motion", "EscortParams"),
    ("trustloc.mobility.motion", "StalkingParams"),
    ("trustloc.sim.security", "SecurityScenario"),
    ("trustloc.sim.security", "StalkingScenario"),
    ("trustloc.sim.tracking", "TrackingScenario"),
    ("trustloc.experiments.attack_effectiveness", "EffectivenessConfig"),
    ("trustloc.experiments.optimal_attack", "OptimalAttackConfig"),
]


def _cls(mod, name):
    return getattr(importlib.import_module(mod), name)


@pytest.fixture(params=CLASSES, ids=[n for _, n in CLASSES])
def cls(request):
    return _cls(*request.param)


def test_is_config_with_docs(cls):
    assert issubclass(cls, Config)
    for leaf in iter_leaves(cls):
        assert leaf.doc, f"{cls.__name__}.{leaf.path} has no doc"


def test_toml_round_trip_defaults(cls):
    obj = cls()
    text = to_toml(obj)
    back = from_dict(cls, tomllib.loads(text))
    assert back == obj
    assert type(back) is cls


def _non_default(cls):
    """An instance with every unconstrained-enough leaf changed (a stronger round trip)."""
    obj = cls()
    changes = {}
    for f in dataclasses.fields(cls):
        v = getattr(obj, f.name)
        if isinstance(v, bool):
            changes[f.name] = not v
    return dataclasses.replace(obj, **changes) if changes else obj


def test_toml_round_trip_changed_booleans(cls):
    obj = _non_default(cls)
    assert from_dict(cls, tomllib.loads(to_toml(obj))) == obj


# (class, key, bad value) — a representative out-of-range value per class
BAD = [
    ("trustloc.models.ranging", "RangingModel", "n_p", 0.0),
    ("trustloc.models.ranging", "RangingModel", "log_base", "2"),
    ("trustloc.models.position", "PositionErrorModel", "low", -0.1),
    ("trustloc.models.position", "PositionErrorModel", "sigma_p_reading", "power"),
    ("trustloc.estimators.ls", "LSParams", "geometry_rtol", 1.0),
    ("trustloc.estimators.l1", "ADMMParams", "max_iter", 0),
    ("trustloc.estimators.gd", "GDParams", "beta", 1.0),
    ("trustloc.estimators.gn", "GNParams", "lambda_up", 1.0),
    ("trustloc.estimators.magd", "MAGDParams", "alpha_max", -1.0),
    ("trustloc.estimators.magd", "MAGDParams", "loss", "median"),
    ("trustloc.detectors.tad", "TADParams", "threshold", 1.5),
    ("trustloc.detectors.tad", "TADParams", "cdf_reading", "both"),
    ("trustloc.detectors.rp", "RPParams", "min_seen", 0),
    ("trustloc.detectors.doc", "TWDOCDetector", "max_rounds", 0),
    ("trustloc.detectors.recursive", "RecursiveDetector", "flagged_weight", 1.0),
    ("trustloc.detectors.robust", "RAIMDetector", "min_links", 4),
    ("trustloc.attacks", "AttackConfig", "rate", 1.5),
    ("trustloc.attacks", "AttackConfig", "frame_steps", 0),
    ("trustloc.mobility.motion", "TargetMotionParams", "pitch_max_rad", 1.6),
    ("trustloc.mobility.motion", "TargetMotionParams", "box_m", (1.0, 2.0)),
    ("trustloc.mobility.motion", "RandomWaypointParams", "speed_min_mps", 0.0),
    ("trustloc.mobility.motion", "RandomWaypointParams", "box_m", (300.0, -1.0, 10.0)),
    ("trustloc.mobility.motion", "StalkingParams", "speed_max_mps", 0.0),
    ("trustloc.sim.security", "SecurityScenario", "n_anchors", 0),
    ("trustloc.sim.security", "SecurityScenario", "map_m", (300.0, 300.0)),
    ("trustloc.sim.security", "StalkingScenario", "cloud_delay_steps", 2),
    ("trustloc.sim.security", "StalkingScenario", "reputation_lie", "truth"),
    ("trustloc.sim.tracking", "TrackingScenario", "sigma_p_per", "never"),
    ("trustloc.experiments.attack_effectiveness", "EffectivenessConfig", "p_a", 1.2),
    ("trustloc.experiments.optimal_attack", "OptimalAttackConfig", "bias_domain_m", (1.0,)),
    ("trustloc.experiments.optimal_attack", "OptimalAttackConfig", "rp_lying_uploaders",
     (0, -3)),
]


@pytest.mark.parametrize("mod, name, key, value", BAD, ids=[f"{b[1]}.{b[2]}" for b in BAD])
def test_out_of_range_names_key(mod, name, key, value):
    cls = _cls(mod, name)
    # a tuple item is named with its index: 'box_m[1]'
    with pytest.raises(ConfigError, match=rf"'{key}(\[\d+\])?' parameter of {name}"):
        cls(**{key: value})
    with pytest.raises(ConfigError, match=f"config key '{key}'"):
        from_dict(cls, {key: value})


def test_relation_ranging_sigma_bounds():
    rm = _cls("trustloc.models.ranging", "RangingModel")
    with pytest.raises(ConfigError, match="'sigma_r_max_db' parameter of RangingModel must be "
                                          ">= sigma_r_min_db"):
        rm(sigma_r_min_db=3.0)


def test_integer_fields_reject_floats_and_optional_accepts_none():
    from trustloc.estimators.magd import MAGDParams

    with pytest.raises(ConfigError, match="'window' parameter of MAGDParams must be an integer"):
        MAGDParams(window=2.0)
    assert MAGDParams(alpha_max=None).alpha_max is None
    back = from_dict(MAGDParams, tomllib.loads(to_toml(MAGDParams(alpha_max=50.0))))
    assert back.alpha_max == 50.0


def test_nested_table_round_trip_and_key_path():
    from trustloc.detectors.rp import RPParams
    from trustloc.detectors.tad import TADParams

    obj = RPParams(exponent=3.0, tad=TADParams(threshold=0.9, order="after"))
    text = to_toml(obj)
    assert "[tad]" in text
    assert from_dict(RPParams, tomllib.loads(text)) == obj
    with pytest.raises(ConfigError, match="config key 'tad.forget'"):
        from_dict(RPParams, {"tad": {"forget": 2.0}})


def test_tuple_fields_round_trip_and_lists_become_tuples():
    from trustloc.mobility.motion import EscortParams, RandomWaypointParams, TargetMotionParams

    p = RandomWaypointParams(box_m=[100, 50, 10])
    assert p.box_m == (100.0, 50.0, 10.0) and isinstance(p.box_m, tuple)
    assert from_dict(RandomWaypointParams, tomllib.loads(to_toml(p))) == p
    t = TargetMotionParams(box_m=(20.0, 20.0, 10.0))
    assert from_dict(TargetMotionParams, tomllib.loads(to_toml(t))) == t
    with pytest.raises(ConfigError, match="'inner_radius_m' parameter of EscortParams must be "
                                          "< radius_m"):
        EscortParams(radius_m=5.0, inner_radius_m=5.0)


def test_scenario_trees_nest_and_keep_the_hand_written_checks():
    from trustloc.sim.security import SecurityScenario, StalkingScenario

    st = StalkingScenario()
    paths = {leaf.path for leaf in iter_leaves(st)}
    assert {"base.ranging.log_base", "base.magd.gradient", "follow.standoff_m",
            "base.position.sigma_p_reading"} <= paths
    changed = from_dict(StalkingScenario, {"base": {"ranging": {"log_base": "10"}}})
    assert changed.base.ranging.log_base == "10" and changed.base.n_anchors == 100
    assert from_dict(StalkingScenario, tomllib.loads(to_toml(changed))) == changed
    with pytest.raises(ConfigError, match="'n_malicious' parameter of SecurityScenario must "
                                          "be <= n_anchors"):
        SecurityScenario(n_anchors=10, n_malicious=20)
    with pytest.raises(ConfigError, match="config key 'base.n_malicious'"):
        from_dict(StalkingScenario, {"base": {"n_anchors": 10, "n_malicious": 20}})
    with pytest.raises(ConfigError, match="uploaders"):
        StalkingScenario(n_uploaders=10, n_lying_uploaders=11)


def test_every_config_class_of_these_modules_is_listed():
    # a parameter set added later to one of these modules must join the round-trip tests
    listed = {(m, n) for m, n in CLASSES}
    for mod in sorted({m for m, _ in CLASSES}):
        module = importlib.import_module(mod)
        for name, obj in vars(module).items():
            if (isinstance(obj, type) and issubclass(obj, Config) and obj is not Config
                    and obj.__module__ == mod and dataclasses.is_dataclass(obj)):
                assert (mod, name) in listed, f"{mod}.{name} is not in CLASSES"


def test_readings_listed_in_the_reproduction_table_are_marked():
    marked = {(cls, leaf.path) for cls in (_cls(m, n) for m, n in CLASSES)
              for leaf in iter_leaves(cls) if leaf.reading}
    names = {(c.__name__, p) for c, p in marked}
    for key in [("RangingModel", "log_base"), ("PositionErrorModel", "sigma_p_reading"),
                ("WLSParams", "weight_power"), ("GDParams", "init"),
                ("MAGDParams", "step_per_anchor"), ("MAGDParams", "loss"),
                ("MAGDParams", "window"), ("MAGDParams", "init"), ("EscortParams", "radius_m"),
                ("AttackConfig", "bias_reading"), ("AttackConfig", "manipulation_reading"),
                ("AttackConfig", "frame_steps"), ("TADParams", "update_reading"),
                ("TADParams", "branch_reading"), ("TADParams", "cdf_reading"),
                ("TADParams", "order"), ("RPParams", "propagation"),
                ("StalkingScenario", "reputation_lie"), ("SecurityScenario", "dt_s"),
                ("SecurityScenario", "stationary_start")]:
        assert key in names, key


def test_attributes_section_is_generated_from_the_param_declarations():
    from dataclasses import dataclass

    from trustloc.config import Config, param

    @dataclass(frozen=True)
    class Probe(Config):
        """A probe."""

        rate_hz: float = param(5.0, gt=0.0, unit="Hz", doc="ranging rate")
        mode: str = param("a", choices=("a", "b"), reading=True, doc="which reading")

    doc = Probe.__doc__
    assert doc.startswith("A probe.") and "\nAttributes\n----------\n" in doc
    assert "rate_hz : float\n    ranging rate. In Hz; default ``5.0``." in doc
    assert "mode : str\n    which reading. Default ``'a'``; a reading" in doc

    @dataclass(frozen=True)
    class Written(Config):
        """By hand.

        Attributes
        ----------
        x : int
            Written by hand.
        """

        x: int = param(1, doc="x")

    assert Written.__doc__.count("Attributes") == 1 and "Written by hand." in Written.__doc__

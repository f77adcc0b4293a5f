"""Scenario files: defaults, parsing and every kind of bad input (one line naming the key)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from heli2dof import ScenarioError, load_scenario, parse_scenario
from heli2dof.params import PlantParams


def test_empty_file_gives_the_documented_defaults(tmp_path) -> None:
    path = tmp_path / "empty.toml"
    path.write_text("")
    s = load_scenario(path)
    assert (s.duration_s, s.step_s, s.sample_time_s) == (60.0, 0.001, 0.05)
    assert s.initial.pitch_deg == -40.0 and s.plant == PlantParams()
    assert s.changes == () and s.disturbances == ()
    assert s.reference_pitch.shape == "constant" and s.reference_pitch.offset_deg == 0.0
    c = s.controller
    assert (c.pitch, c.yaw, c.model_mass_kg, c.anti_windup) == ("aibs", "lqr", 1.3872, True)
    assert (c.backstepping.c1, c.backstepping.c2, c.backstepping.lambda_) == (7.8, 1.9, 3.5)
    assert c.backstepping_yaw == c.backstepping
    assert (c.adaptation.gamma, c.adaptation.mass_min_kg, c.adaptation.mass_max_kg) == (10, 0.5, 5)
    assert c.adaptation.law == "corrected"
    assert c.lqr.q == (200, 150, 100, 200, 50, 50) and c.lqr.r == (1, 1)
    assert s.name == "empty" and s.n_samples == 1200 and s.substeps == 50


def test_yaw_gains_override_only_what_they_name() -> None:
    s = parse_scenario(
        {"controller": {"backstepping": {"c1": 5.0, "lambda": 2.0, "yaw": {"c2": 4.0}}}}
    )
    yaw = s.controller.backstepping_yaw
    assert (yaw.c1, yaw.c2, yaw.lambda_) == (5.0, 4.0, 2.0)
    assert s.controller.backstepping.c2 == 1.9


def test_changes_are_sorted_and_integers_accepted_as_numbers() -> None:
    s = parse_scenario(
        {
            "plant": {
                "mass_kg": 2,
                "change": [{"t_s": 40, "mass_kg": 3}, {"t_s": 10, "K_pp_Nm_V": 0.2}],
            }
        }
    )
    assert s.plant.mass_kg == 2.0 and [c.t_s for c in s.changes] == [10.0, 40.0]


BAD = [
    ({"duraton_s": 1.0}, "unknown key duraton_s"),
    ({"plant": {"mas_kg": 1.0}}, "unknown key plant.mas_kg"),
    ({"controller": {"adaptation": {"gama": 1.0}}}, "unknown key controller.adaptation.gama"),
    ({"plant": {"mass_kg": "heavy"}}, "plant.mass_kg must be a number"),
    ({"plant": {"mass_kg": True}}, "plant.mass_kg must be a number"),
    ({"plant": {"mass_kg": -1.0}}, "plant.mass_kg must be positive"),
    ({"plant": {"mass_kg": 0.0}}, "plant.mass_kg must be positive"),
    (
        {"plant": {"change": [{"t_s": 3.0, "mass_kg": -2.0}]}},
        "plant.change[0].mass_kg must be positive",
    ),
    ({"plant": {"change": [{"mass_kg": 2.0}]}}, "plant.change[0].t_s is required"),
    ({"duration_s": -5.0}, "duration_s must be positive"),
    ({"step_s": 0.0}, "step_s must be positive"),
    ({"sample_time_s": 0.0015}, "sample_time_s must be a whole multiple of step_s"),
    ({"duration_s": math.inf}, "duration_s must be finite"),
    ({"plant": {"J_pitch_kg_m2": math.nan}}, "plant.J_pitch_kg_m2 must be finite"),
    (
        {"controller": {"adaptation": {"mass_min_kg": 3.0, "mass_max_kg": 2.0}}},
        "controller.adaptation.mass_min_kg must be below mass_max_kg",
    ),
    (
        {"controller": {"adaptation": {"law": "printed"}}},
        "controller.adaptation.law must be one of",
    ),
    ({"controller": {"pitch": "pid"}}, "controller.pitch must be one of"),
    ({"controller": {"yaw": "aibs"}}, "controller.yaw must be one of"),
    ({"reference": {"pitch": {"shape": "triangle"}}}, "reference.pitch.shape must be one of"),
    ({"reference": {"yaw": {"period_s": 0.0}}}, "reference.yaw.period_s must be positive"),
    ({"reference": {"yaw": {"harmonics": 0}}}, "reference.yaw.harmonics must be 1-1000"),
    ({"reference": {"yaw": {"harmonics": 2.5}}}, "reference.yaw.harmonics must be a whole"),
    ({"controller": {"lqr": {"q": [1, 2, 3]}}}, "controller.lqr.q must be a list of 6 numbers"),
    ({"controller": {"lqr": {"r": [1, 0]}}}, "controller.lqr.r[1] must be positive"),
    ({"controller": {"backstepping": {"c1": -1.0}}}, "controller.backstepping.c1 must be positive"),
    (
        {"controller": {"backstepping": {"yaw": {"lambda": 0}}}},
        "controller.backstepping.yaw.lambda must be positive",
    ),
    ({"controller": {"anti_windup": 1}}, "controller.anti_windup must be true or false"),
    ({"controller": {"model_mass_kg": 9.0}}, "controller.model_mass_kg must lie within"),
    (
        {"disturbance": [{"t_s": 1.0, "duration_s": -1.0}]},
        "disturbance[0].duration_s must be positive",
    ),
    ({"disturbance": {"t_s": 1.0}}, "disturbance must be an array of tables"),
    ({"initial": 3}, "initial must be a table"),
    ({"sensor": {"model": "camera"}}, "sensor.model must be one of"),
    ({"sensor": {"pitch_counts_per_rev": 0}}, "sensor.pitch_counts_per_rev must be positive"),
    ({"sensor": {"seed": 1.5}}, "sensor.seed must be a whole number"),
    ({"sensor": {"seed": -1, "noise_pitch_deg": 0.1}}, "sensor.seed must not be negative"),
    ({"duration_s": 10**400}, "duration_s is outside the 64-bit integer range"),
    ({"controller": {"lqr": {"q": [10**400, 1, 1, 1, 1, 1]}}}, "controller.lqr.q[0] is outside"),
    ({"sensor": {"yaw_counts_per_rev": 2**63}}, "sensor.yaw_counts_per_rev is outside"),
]


@pytest.mark.parametrize(("data", "message"), BAD)
def test_bad_values_are_refused_naming_the_key(data, message) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data)
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_missing_and_malformed_files(tmp_path) -> None:
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("duration_s = = 3\n")
    with pytest.raises(ScenarioError, match="malformed TOML"):
        load_scenario(bad)


NUMERIC_KEYS = [
    ("duration_s",),
    ("step_s",),
    ("sample_time_s",),
    ("initial", "pitch_deg"),
    ("plant", "mass_kg"),
    ("plant", "K_py_Nm_V"),
    ("plant", "B_yaw_Nms_rad"),
    ("reference", "pitch", "period_s"),
    ("reference", "yaw", "amplitude_deg"),
    ("controller", "model_mass_kg"),
    ("controller", "backstepping", "c2"),
    ("controller", "adaptation", "gamma"),
    ("controller", "open_loop", "v_yaw_V"),
    ("sensor", "derivative_cutoff_hz"),
]

junk = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-10, 10),
    st.text(max_size=3),
    st.booleans(),
    st.lists(st.integers(), max_size=2),
)


def nested(path: tuple[str, ...], value) -> dict:
    out: dict = {path[-1]: value}
    for key in reversed(path[:-1]):
        out = {key: out}
    return out


@settings(max_examples=300, deadline=None)
@given(path=st.sampled_from(NUMERIC_KEYS), value=junk)
def test_any_value_is_accepted_or_refused_naming_its_key(path, value) -> None:
    """Fuzz: a scenario with one arbitrary value either validates or raises a
    ScenarioError that names that key (never another exception)."""
    try:
        parse_scenario(nested(path, value))
    except ScenarioError as err:
        assert ".".join(path) in str(err)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"step_s": 1e-300}, "sample_time_s must be a whole multiple"),
        ({"sample_time_s": 1e-300, "step_s": 1e-300}, "duration_s / sample_time_s must be at most"),
    ],
)
def test_absurd_step_counts_are_refused(data, message) -> None:
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(data)


def test_controller_model_pins_the_belief_apart_from_the_truth() -> None:
    s = parse_scenario(
        {
            "plant": {"J_pitch_kg_m2": 0.05, "K_pp_Nm_V": 0.18},
            "controller": {"model_mass_kg": 1.5, "model": {"J_pitch_kg_m2": 0.0384}},
        }
    )
    belief = s.controller_model
    assert (belief.J_pitch_kg_m2, belief.K_pp_Nm_V, belief.mass_kg) == (0.0384, 0.18, 1.5)
    assert s.plant.J_pitch_kg_m2 == 0.05
    with pytest.raises(
        ScenarioError, match="controller.model.mass_kg: set controller.model_mass_kg"
    ):
        parse_scenario({"controller": {"model": {"mass_kg": 2.0}}})
    with pytest.raises(ScenarioError, match="controller.model.J_pitch_kg_m2 must be positive"):
        parse_scenario({"controller": {"model": {"J_pitch_kg_m2": -1.0}}})
    with pytest.raises(ScenarioError, match="unknown key controller.model.Jp"):
        parse_scenario({"controller": {"model": {"Jp": 1.0}}})


def test_singular_thrust_matrix_is_refused_for_two_backstepping_axes() -> None:
    singular = {"K_pp_Nm_V": 0.2, "K_py_Nm_V": 0.1, "K_yp_Nm_V": 0.2, "K_yy_Nm_V": 0.1}
    with pytest.raises(ScenarioError, match="thrust matrix .* is singular"):
        parse_scenario({"plant": singular, "controller": {"pitch": "ibs", "yaw": "ibs"}})
    parse_scenario({"plant": singular, "controller": {"pitch": "ibs", "yaw": "lqr"}})

"""The clips and checks of a run, seen only in its public results.

Amplifier limits on both sides of both axes (also after a plant change moves them),
the anti-windup freeze, the projection of the mass estimate onto its bounds, and
divergence on a non-finite state. Each test reads ``heli2dof.simulate``'s
:class:`~heli2dof.SimulationResult` and nothing inside the engine, so it holds
however the controllers and the kernel are written; each was checked to fail when
the clip or check it covers is removed from the code.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from heli2dof import load_scenario, parse_scenario, simulate

LIMIT_CHANGE_S = 4.0
LIMITS_V = {"before": (6.0, 15.0), "after": (5.0, 10.0)}
"""Pitch and yaw limits (V) before and after the plant change at :data:`LIMIT_CHANGE_S`."""

SATURATING = {
    "duration_s": 8.0,
    "sample_time_s": 0.01,
    "plant": {
        "g_m_s2": 0.0,  # no gravity: up and down moves saturate alike
        "v_pitch_max_V": LIMITS_V["before"][0],
        "v_yaw_max_V": LIMITS_V["before"][1],
        "change": [
            {
                "t_s": LIMIT_CHANGE_S,
                "v_pitch_max_V": LIMITS_V["after"][0],
                "v_yaw_max_V": LIMITS_V["after"][1],
            }
        ],
    },
    "reference": {
        "pitch": {"shape": "square", "amplitude_deg": 45.0, "period_s": 4.0},
        "yaw": {"shape": "square", "amplitude_deg": 120.0, "period_s": 4.0},
    },
}
"""Square steps large enough to drive every closed-loop law into both limits of both axes."""

CLOSED_LOOP = list(itertools.product(("lqr", "ibs", "aibs"), ("lqr", "ibs")))


def saturating_run(pitch: str, yaw: str, anti_windup: bool = True):
    controller = {"pitch": pitch, "yaw": yaw, "anti_windup": anti_windup}
    return simulate(parse_scenario({**SATURATING, "controller": controller}))


@pytest.mark.parametrize(("pitch", "yaw"), CLOSED_LOOP)
def test_voltages_stay_within_the_limits_in_force_on_both_sides(pitch: str, yaw: str) -> None:
    """Every law reaches -limit and +limit on both axes, before and after the limits
    change, and never goes beyond; a sample is flagged clipped exactly when its
    voltage sits at the limit."""
    r = saturating_run(pitch, yaw)
    assert not r.diverged
    after = r.t >= LIMIT_CHANGE_S - 1e-9
    limits = np.where(after[:, None], LIMITS_V["after"], LIMITS_V["before"])
    assert np.all(np.abs(r.voltages) <= limits)
    for rows, (v_pitch, v_yaw) in ((~after, LIMITS_V["before"]), (after, LIMITS_V["after"])):
        for axis, limit in ((0, v_pitch), (1, v_yaw)):
            v = r.voltages[rows, axis]
            assert (v.min(), v.max()) == (-limit, limit), (axis, rows.sum())
    np.testing.assert_array_equal(r.clipped, np.abs(r.voltages) == limits)


@pytest.mark.parametrize(
    ("axis", "limit"), [("pitch", -24.0), ("pitch", 24.0), ("yaw", -15.0), ("yaw", 15.0)]
)
def test_an_open_loop_command_beyond_the_limit_moves_the_plant_as_the_limit(
    axis: str, limit: float
) -> None:
    """The plant feels the clipped voltage: -100 V behaves exactly as -24 V (pitch)."""

    def run(volts: float):
        open_loop = {"v_pitch_V": 0.0, "v_yaw_V": 0.0, f"v_{axis}_V": volts}
        controller = {"pitch": "open_loop", "yaw": "open_loop", "open_loop": open_loop}
        return simulate(parse_scenario({"duration_s": 2.0, "controller": controller}))

    beyond, at = run(100.0 * np.sign(limit)), run(limit)
    i = ("pitch", "yaw").index(axis)
    np.testing.assert_array_equal(beyond.voltages[:, i], limit)
    np.testing.assert_array_equal(beyond.x, at.x)
    assert beyond.clipped[:, i].all() and not at.clipped[:, i].any()


@pytest.mark.parametrize("yaw", ["lqr", "ibs"])
def test_a_clipped_sample_does_not_move_the_mass_estimate(yaw: str) -> None:
    """Anti-windup (the default): no internal state, so no estimate, changes on a
    sample whose voltage was clipped; without it the estimate moves on such samples."""
    frozen = saturating_run("aibs", yaw)
    clipped = frozen.clipped[:-1].any(axis=1)
    steps = np.diff(frozen.mass_hat)
    assert clipped.sum() > 100 and np.all(steps[clipped] == 0.0)
    assert np.any(steps[~clipped] != 0.0)
    free = saturating_run("aibs", yaw, anti_windup=False)
    assert np.any(np.diff(free.mass_hat)[free.clipped[:-1].any(axis=1)] != 0.0)


def test_the_mass_estimate_stays_within_its_projection_bounds() -> None:
    """The printed Fig. 9 loop drives the estimate to both bounds (docs/paper.md);
    the projection holds it there, exactly at 0.5 and 5 kg, never beyond."""
    scenario = load_scenario("fig09_aibs_square")
    lo, hi = scenario.controller.adaptation.mass_min_kg, scenario.controller.adaptation.mass_max_kg
    m = simulate(scenario).mass_hat
    assert (m.min(), m.max()) == (lo, hi)


NAN_PLANT = {
    "duration_s": 1.0,
    "plant": {"mass_kg": 1.7e308, "l_cm_m": 2.0},  # m l^2 and m g l overflow: inf / inf
    "controller": {"pitch": "open_loop", "yaw": "open_loop"},
}
"""Valid (finite, positive) values whose first RK4 step gives a NaN pitch acceleration:
a rate that is NaN is never above any bound, so only the finiteness check can see it."""


def test_a_non_finite_state_is_divergence() -> None:
    scenario = parse_scenario(NAN_PLANT)
    r = simulate(scenario)
    assert r.diverged and r.diverged_at_s == pytest.approx(scenario.step_s)
    assert r.t.size == 1 and np.all(np.isfinite(r.x))
    m = r.metrics
    assert m["diverged"] and m["samples"] == 1

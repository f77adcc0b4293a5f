"""The sample-and-hold RK4 engine: agreement with an independent high-accuracy
solution, 4th-order convergence, exact event timing, divergence detection, the
plain-Python path and seeded determinism."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import lagrangian_equations, symbolic_params
from scipy.integrate import solve_ivp

import heli2dof
from heli2dof import parse_scenario, simulate
from heli2dof.params import PlantParams

SPINNING = {
    "duration_s": 10.0,
    "initial": {"pitch_deg": -40.0, "pitch_rate_deg_s": 150.0, "yaw_rate_deg_s": 200.0},
    "plant": {"B_pitch_Nms_rad": 0.05, "B_yaw_Nms_rad": 0.02},
    "controller": {
        "pitch": "open_loop",
        "yaw": "open_loop",
        "open_loop": {"v_pitch_V": 11.5, "v_yaw_V": 9.0},
    },
}


def exact_open_loop(scenario, t_eval: np.ndarray, coriolis: bool = True) -> np.ndarray:
    """DOP853 at rtol = atol = 1e-12 on the sympy-derived equations (not the package's)."""
    f, _ = lagrangian_equations()
    params = scenario.plant
    v = (scenario.controller.open_loop.v_pitch_V, scenario.controller.open_loop.v_yaw_V)
    sp = symbolic_params(params)
    p_off = PlantParams().replace(mass_kg=params.mass_kg)  # used only to strip Coriolis terms

    def rhs(_t, x):
        ddth, ddps = f(*x, *v, *sp)
        if not coriolis:
            m, l = p_off.mass_kg, params.l_cm_m
            s, c = math.sin(x[0]), math.cos(x[0])
            ddth += m * l * l * s * c * x[3] ** 2 / (params.J_pitch_kg_m2 + m * l * l)
            ddps -= 2 * m * l * l * s * c * x[1] * x[3] / (params.J_yaw_kg_m2 + m * l * l * c * c)
        return [x[1], ddth, x[3], ddps]

    x0 = scenario.initial.to_state()
    sol = solve_ivp(
        rhs, (0, t_eval[-1]), x0, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t_eval
    )
    return sol.y.T


def test_open_loop_matches_high_accuracy_solution() -> None:
    scenario = parse_scenario(SPINNING)
    result = simulate(scenario)
    exact = exact_open_loop(scenario, result.t)
    assert np.max(np.abs(result.x - exact)) < 1e-6
    # the run exercises the coupling: yaw spins, pitch swings through a wide range
    assert np.ptp(result.x[:, 0]) > np.radians(60)
    assert np.min(np.abs(result.x[:, 3])) > 1.0
    # and the Coriolis/centrifugal terms matter far above the tolerance
    no_coriolis = exact_open_loop(scenario, result.t, coriolis=False)
    assert np.max(np.abs(no_coriolis - exact)) > 1e-2


def test_rk4_converges_at_fourth_order() -> None:
    base = SPINNING | {"duration_s": 2.0, "sample_time_s": 0.008}
    errors = []
    for step in (0.008, 0.004, 0.002):
        scenario = parse_scenario(base | {"step_s": step})
        result = simulate(scenario)
        exact = exact_open_loop(scenario, result.t)
        errors.append(np.max(np.abs(result.x - exact)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    np.testing.assert_allclose(orders, 4.0, atol=0.3)


FREE_YAW = {
    # centre of mass at the pivot, no cross torques, no yaw damping: psi'' = K_yy V_y / J_y
    "duration_s": 1.0,
    "initial": {"pitch_deg": 0.0},
    "plant": {
        "l_cm_m": 1e-9,
        "g_m_s2": 0.0,
        "K_py_Nm_V": 0.0,
        "K_yp_Nm_V": 0.0,
        "K_yy_Nm_V": 10.0,
        "B_yaw_Nms_rad": 0.0,
        "B_pitch_Nms_rad": 0.0,
    },
    "controller": {
        "pitch": "open_loop",
        "yaw": "open_loop",
        "open_loop": {"v_pitch_V": 0.0, "v_yaw_V": 15.0},
    },
}


def test_divergence_stops_the_run_and_says_when() -> None:
    scenario = parse_scenario(FREE_YAW)
    result = simulate(scenario)
    accel = 10.0 * 15.0 / scenario.plant.J_yaw_kg_m2
    first_step_over = math.floor(1000.0 / accel / scenario.step_s) + 1
    assert result.diverged
    assert result.diverged_at_s == pytest.approx(first_step_over * scenario.step_s, abs=1e-12)
    n_expected = math.ceil(first_step_over * scenario.step_s / scenario.sample_time_s - 1e-9)
    assert result.t.size == n_expected
    assert result.metrics["diverged"] and result.metrics["diverged_at_s"] == result.diverged_at_s
    assert np.all(np.isfinite(result.x))


def test_no_divergence_reported_for_a_bounded_run() -> None:
    result = simulate(parse_scenario(FREE_YAW | {"duration_s": 0.2}))
    assert not result.diverged and result.diverged_at_s is None and result.t.size == 4


@pytest.mark.parametrize("t_change", [0.5, 0.52, 0.5004])
def test_parameter_change_applies_from_the_first_step_at_or_after_t(t_change: float) -> None:
    """Constant acceleration is integrated exactly by RK4: the yaw rate reveals on
    which RK4 step the thrust constant changed."""
    data = json.loads(json.dumps(FREE_YAW)) | {"duration_s": 1.0}
    data["plant"]["K_yy_Nm_V"] = 0.1
    data["plant"]["change"] = [{"t_s": t_change, "K_yy_Nm_V": 0.2}]
    scenario = parse_scenario(data)
    result = simulate(scenario)
    j = scenario.plant.J_yaw_kg_m2
    h = scenario.step_s
    t_switch = math.ceil(t_change / h - 1e-6) * h
    t = result.t
    expected = np.where(t <= t_switch, 1.5 * t / j, (1.5 * t_switch + 3.0 * (t - t_switch)) / j)
    np.testing.assert_allclose(result.x[:, 3], expected, rtol=1e-9, atol=1e-12)


def test_disturbance_pulse_adds_its_impulse() -> None:
    data = json.loads(json.dumps(FREE_YAW)) | {"duration_s": 1.0}
    data["controller"]["open_loop"]["v_yaw_V"] = 0.0
    data["disturbance"] = [
        {"t_s": 0.2, "duration_s": 0.3, "pitch_torque_Nm": 0.05, "yaw_torque_Nm": -0.02}
    ]
    scenario = parse_scenario(data)
    result = simulate(scenario)
    p = scenario.plant
    end = result.t >= 0.5
    assert np.allclose(result.x[end, 1], 0.05 * 0.3 / p.pitch_inertia_kg_m2, rtol=1e-9)
    assert np.allclose(result.x[end, 3], -0.02 * 0.3 / p.J_yaw_kg_m2, rtol=1e-9)
    assert np.all(result.x[result.t <= 0.2, 1] == 0.0)


CLOSED_LOOP = {
    "duration_s": 3.0,
    "sample_time_s": 0.01,
    "initial": {"pitch_deg": -20.0},
    "plant": {"change": [{"t_s": 1.0, "mass_kg": 1.8}]},
    "disturbance": [{"t_s": 2.0, "duration_s": 0.2, "pitch_torque_Nm": 0.2}],
    "reference": {
        "pitch": {"shape": "sine", "amplitude_deg": 8.0, "period_s": 2.0},
        "yaw": {"shape": "square", "amplitude_deg": 5.0, "period_s": 2.0},
    },
    "controller": {"pitch": "aibs", "yaw": "ibs"},
    "sensor": {"model": "encoder", "noise_pitch_deg": 0.05, "seed": 3},
}

_DUMP = """
import json, sys, numpy as np, heli2dof
r = heli2dof.simulate(heli2dof.parse_scenario(json.loads(sys.argv[1])))
np.save(sys.argv[2], np.column_stack([r.x, r.voltages, r.mass_hat]))
"""


def test_plain_python_path_gives_the_compiled_result(tmp_path) -> None:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = tmp_path / "plain.npy"
    subprocess.run(
        [sys.executable, "-c", _DUMP, json.dumps(CLOSED_LOOP), str(out)],
        check=True,
        env=env,
        timeout=300,
    )
    r = simulate(parse_scenario(CLOSED_LOOP))
    np.testing.assert_allclose(
        np.load(out), np.column_stack([r.x, r.voltages, r.mass_hat]), rtol=1e-12, atol=1e-12
    )


def test_runs_are_deterministic_and_results_immutable() -> None:
    scenario = parse_scenario(CLOSED_LOOP)
    a, b = simulate(scenario), simulate(scenario)
    for name in ("x", "voltages", "mass_hat", "references"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        with pytest.raises(ValueError):
            getattr(a, name)[0] = 0.0


def test_sample_count_and_times_follow_the_conventions() -> None:
    scenario = parse_scenario({"duration_s": 1.234, "sample_time_s": 0.01})
    result = simulate(scenario)
    assert result.t.size == round(1.234 / 0.01)
    np.testing.assert_array_equal(result.t, np.arange(123) * 0.01)


@pytest.mark.parametrize(
    ("given", "says"),
    [
        ({"duration_s": 1.0}, "parse_scenario"),
        ("fig06_ibs_square", "load_scenario"),
        (Path("fig06_ibs_square.toml"), "load_scenario"),
        (None, "not NoneType"),
    ],
)
def test_simulate_says_what_it_takes(given, says) -> None:
    with pytest.raises(TypeError, match="simulate takes a heli2dof.Scenario") as err:
        heli2dof.simulate(given)
    assert says in str(err.value)


def test_simulate_many_takes_any_iterable_and_refuses_one_scenario() -> None:
    scenarios = [
        parse_scenario({"duration_s": 0.5, "controller": {"pitch": p}}) for p in ("lqr", "ibs")
    ]
    from_generator = heli2dof.simulate_many(s for s in scenarios)
    from_tuple = heli2dof.simulate_many(tuple(scenarios), workers=2)
    for a, b, s in zip(from_generator, from_tuple, scenarios, strict=True):
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.x, heli2dof.simulate(s).x)
    with pytest.raises(TypeError, match="for one scenario, use heli2dof.simulate"):
        heli2dof.simulate_many(scenarios[0])
    with pytest.raises(TypeError, match="simulate_many takes a heli2dof.Scenario, not dict"):
        heli2dof.simulate_many([{"duration_s": 1.0}])

"""Closed-loop trajectories of the package against the independent reference implementation.

Every pitch/yaw law pairing is run through ``heli2dof.simulate(load_scenario(path))``
(and a few through the ``heli2dof run`` CLI) on scenario files written here, and
``trajectory.csv`` is compared column by column with ``tests/reference_impl.py``,
which is written from the documented conventions only.  States must agree to 1e-9 rad
(rad/s), where the two agree to about 1e-13; tolerances are never to be loosened to
make a disagreement pass.
"""

from __future__ import annotations

import csv
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import reference_impl as ref  # noqa: E402

import heli2dof  # noqa: E402

# Absolute tolerances per column. Measured worst disagreement over every scenario
# here: states 6.5e-14 rad (rad/s), voltages 3.6e-13 V, mass estimate 4.2e-14 kg,
# references and times 0. The tolerances leave rounding room (the two sides order
# their floating-point operations differently) but no room for a bug.
TOL = {
    "t_s": 1e-12,
    "pitch_rad": 1e-9,
    "yaw_rad": 1e-9,
    "pitch_rate_rad_s": 1e-9,
    "yaw_rate_rad_s": 1e-9,
    "pitch_ref_rad": 1e-12,
    "yaw_ref_rad": 1e-12,
    "v_pitch_V": 1e-8,
    "v_yaw_V": 1e-8,
    "mass_hat_kg": 1e-9,
    "mass_true_kg": 1e-12,
}

SCENARIOS = {
    "aibs_ibs": """\
duration_s = 12.0
sample_time_s = 0.02
step_s = 0.001
[initial]
pitch_deg = -30.0
[[plant.change]]
t_s = 2.51
mass_kg = 2.2
[[disturbance]]
t_s = 8.0
duration_s = 0.4
pitch_torque_Nm = 0.2
yaw_torque_Nm = 0.05
[reference.pitch]
shape = "sine"
amplitude_deg = 12.0
period_s = 4.0
offset_deg = 5.0
[reference.yaw]
shape = "square"
amplitude_deg = 20.0
period_s = 6.0
offset_deg = 0.0
[controller]
pitch = "aibs"
yaw = "ibs"
[controller.backstepping]
c1 = 5.0
c2 = 3.0
lambda = 2.0
[controller.backstepping.yaw]
c1 = 3.0
c2 = 2.0
lambda = 1.0
[controller.adaptation]
gamma = 1.0
""",
    "aibs_ibs_paper": """\
duration_s = 10.0
sample_time_s = 0.02
step_s = 0.001
[initial]
pitch_deg = -10.0
[[plant.change]]
t_s = 3.0
mass_kg = 1.7
[reference.pitch]
shape = "sine"
amplitude_deg = 10.0
period_s = 5.0
offset_deg = 0.0
[reference.yaw]
shape = "sine"
amplitude_deg = 20.0
period_s = 7.0
offset_deg = 0.0
[controller]
pitch = "aibs"
yaw = "ibs"
[controller.backstepping]
c1 = 4.0
c2 = 2.0
lambda = 1.0
[controller.adaptation]
gamma = 5.0
mass_min_kg = 1.0
mass_max_kg = 3.0
law = "paper"
""",
    "aibs_lqr": """\
duration_s = 15.0
[[plant.change]]
t_s = 5.0
mass_kg = 2.5
[reference.pitch]
shape = "square"
amplitude_deg = 10.0
period_s = 6.0
offset_deg = 0.0
[reference.yaw]
shape = "constant"
amplitude_deg = 0.0
period_s = 1.0
offset_deg = 10.0
[controller]
pitch = "aibs"
yaw = "lqr"
""",
    "aibs_lqr_multi": """\
duration_s = 12.0
sample_time_s = 0.02
step_s = 0.002
[[plant.change]]
t_s = 6.0
mass_kg = 2.2
[[plant.change]]
t_s = 3.0
mass_kg = 1.8
J_pitch_kg_m2 = 0.045
[[plant.change]]
t_s = 9.01
v_pitch_max_V = 20.0
[reference.pitch]
shape = "sine"
amplitude_deg = 15.0
period_s = 4.0
offset_deg = 5.0
[reference.yaw]
shape = "sawtooth"
amplitude_deg = 10.0
period_s = 6.0
offset_deg = 0.0
[controller]
pitch = "aibs"
yaw = "lqr"
[controller.backstepping]
c1 = 5.0
c2 = 3.0
lambda = 2.0
""",
    "aibs_open": """\
duration_s = 12.0
sample_time_s = 0.01
step_s = 0.001
[[plant.change]]
t_s = 2.0
mass_kg = 2.0
[reference.pitch]
shape = "sawtooth"
amplitude_deg = 10.0
period_s = 3.0
offset_deg = 0.0
[controller]
pitch = "aibs"
yaw = "open_loop"
model_mass_kg = 1.2
anti_windup = false
[controller.backstepping]
c1 = 5.0
c2 = 3.0
lambda = 2.0
[controller.adaptation]
gamma = 20.0
mass_min_kg = 0.8
mass_max_kg = 2.2
[controller.open_loop]
v_pitch_V = 0.0
v_yaw_V = 1.0
""",
    "dur_round": """\
duration_s = 7.013
sample_time_s = 0.02
step_s = 0.005
[initial]
pitch_deg = -25.0
[reference.pitch]
shape = "square"
amplitude_deg = 12.0
period_s = 3.0
offset_deg = -5.0
[reference.yaw]
shape = "sawtooth"
amplitude_deg = 20.0
period_s = 3.5
offset_deg = 10.0
[controller]
pitch = "ibs"
yaw = "ibs"
anti_windup = false
[controller.backstepping]
c1 = 4.0
c2 = 2.5
lambda = 1.5
[controller.backstepping.yaw]
c1 = 2.5
c2 = 4.0
lambda = 0.5
""",
    "ibs_ibs": """\
duration_s = 10.0
sample_time_s = 0.01
step_s = 0.0005
[initial]
pitch_deg = -20.0
yaw_deg = -10.0
yaw_rate_deg_s = 30.0
[[plant.change]]
t_s = 4.0005
mass_kg = 1.6
B_pitch_Nms_rad = 0.6
[reference.pitch]
shape = "sawtooth"
amplitude_deg = 10.0
period_s = 4.0
offset_deg = 5.0
[reference.yaw]
shape = "sine"
amplitude_deg = 30.0
period_s = 6.0
offset_deg = -5.0
[controller]
pitch = "ibs"
yaw = "ibs"
model_mass_kg = 1.5
[controller.backstepping]
c1 = 5.0
c2 = 3.0
lambda = 2.0
[controller.backstepping.yaw]
c1 = 4.0
""",
    "ibs_lqr": """\
duration_s = 10.0
[reference.pitch]
shape = "square"
amplitude_deg = 10.0
period_s = 5.0
offset_deg = 0.0
[reference.yaw]
shape = "sawtooth"
amplitude_deg = 15.0
period_s = 5.0
offset_deg = 0.0
[controller]
pitch = "ibs"
yaw = "lqr"
anti_windup = false
""",
    "ibs_open": """\
duration_s = 8.0
sample_time_s = 0.02
step_s = 0.001
[[disturbance]]
t_s = 2.0
duration_s = 1.0
pitch_torque_Nm = 0.0
yaw_torque_Nm = 0.1
[[disturbance]]
t_s = 2.5
duration_s = 0.3
pitch_torque_Nm = -0.2
yaw_torque_Nm = 0.0
[reference.pitch]
shape = "constant"
amplitude_deg = 0.0
period_s = 1.0
offset_deg = -10.0
[controller]
pitch = "ibs"
yaw = "open_loop"
[controller.backstepping]
c1 = 4.0
c2 = 2.0
lambda = 1.5
[controller.open_loop]
v_pitch_V = 0.0
v_yaw_V = -3.0
""",
    "ibs_openclip": """\
duration_s = 6.0
sample_time_s = 0.02
step_s = 0.001
[reference.pitch]
shape = "sine"
amplitude_deg = 10.0
period_s = 4.0
offset_deg = 5.0
[controller]
pitch = "ibs"
yaw = "open_loop"
anti_windup = false
[controller.backstepping]
c1 = 4.0
c2 = 2.0
lambda = 1.5
[controller.open_loop]
v_pitch_V = 0.0
v_yaw_V = 18.0
""",
    "lqr_ibs": """\
duration_s = 10.0
sample_time_s = 0.01
step_s = 0.0005
[[disturbance]]
t_s = 3.0
duration_s = 0.5
pitch_torque_Nm = 0.3
yaw_torque_Nm = -0.05
[reference.pitch]
shape = "sine"
amplitude_deg = 15.0
period_s = 7.0
offset_deg = 0.0
[reference.yaw]
shape = "square"
amplitude_deg = 20.0
period_s = 8.0
offset_deg = 10.0
[controller]
pitch = "lqr"
yaw = "ibs"
[controller.backstepping.yaw]
c1 = 3.0
c2 = 2.5
lambda = 1.0
[controller.lqr]
q = [300, 200, 100, 50, 40, 30]
r = [2, 1.5]
""",
    "lqr_lqr": """\
duration_s = 10.0
sample_time_s = 0.02
step_s = 0.001
[initial]
pitch_deg = -30.0
yaw_deg = 5.0
[plant]
K_py_Nm_V = 0.008
[[plant.change]]
t_s = 4.0
mass_kg = 1.8
[reference.pitch]
shape = "square"
amplitude_deg = 10.0
period_s = 6.0
offset_deg = 5.0
[reference.yaw]
shape = "sine"
amplitude_deg = 20.0
period_s = 8.0
offset_deg = 0.0
[controller]
pitch = "lqr"
yaw = "lqr"
model_mass_kg = 1.45
""",
    "lqr_open": """\
duration_s = 8.0
sample_time_s = 0.02
step_s = 0.002
[initial]
pitch_deg = 0.0
pitch_rate_deg_s = 20.0
[reference.pitch]
shape = "constant"
amplitude_deg = 0.0
period_s = 1.0
offset_deg = 10.0
[controller]
pitch = "lqr"
yaw = "open_loop"
anti_windup = false
[controller.open_loop]
v_pitch_V = 0.0
v_yaw_V = 2.0
""",
    "lqrclip_ibs": """\
duration_s = 6.0
sample_time_s = 0.02
step_s = 0.001
[reference.yaw]
shape = "square"
amplitude_deg = 20.0
period_s = 4.0
offset_deg = 0.0
[controller]
pitch = "lqr"
yaw = "ibs"
[controller.lqr]
q = [2000, 150, 100, 200, 300, 50]
r = [1, 1]
[controller.backstepping.yaw]
c1 = 3.0
c2 = 3.0
lambda = 1.0
""",
    "open_ibs": """\
duration_s = 8.0
sample_time_s = 0.01
step_s = 0.001
[initial]
pitch_deg = 0.0
[reference.yaw]
shape = "sine"
amplitude_deg = 25.0
period_s = 5.0
offset_deg = 5.0
[controller]
pitch = "open_loop"
yaw = "ibs"
[controller.backstepping.yaw]
c1 = 3.0
c2 = 3.0
lambda = 1.0
[controller.open_loop]
v_pitch_V = 12.0
v_yaw_V = 0.0
""",
    "open_lqr": """\
duration_s = 8.0
sample_time_s = 0.02
step_s = 0.001
[initial]
pitch_deg = 0.0
[reference.yaw]
shape = "square"
amplitude_deg = 15.0
period_s = 4.0
offset_deg = 0.0
[controller]
pitch = "open_loop"
yaw = "lqr"
[controller.open_loop]
v_pitch_V = 12.6
v_yaw_V = 0.0
""",
    "open_open": """\
duration_s = 10.0
sample_time_s = 0.05
step_s = 0.0005
[initial]
pitch_deg = -20.0
[controller]
pitch = "open_loop"
yaw = "open_loop"
[controller.open_loop]
v_pitch_V = 14.0
v_yaw_V = 16.0
""",
}

PAIRINGS = [
    (p, y) for p in ("lqr", "ibs", "aibs", "open_loop") for y in ("lqr", "ibs", "open_loop")
]


def _laws(text: str) -> tuple[str, str]:
    ctrl = ref.fill_defaults(tomllib.loads(text))["controller"]
    return ctrl["pitch"], ctrl["yaw"]


def read_csv(path: Path) -> tuple[list[str], dict[str, np.ndarray]]:
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = list(reader)
    cols = {
        name: np.array([float(r[i]) if r[i] != "" else np.nan for r in rows])
        for i, name in enumerate(header)
    }
    return header, cols


def compare(expected: dict[str, np.ndarray], header: list[str], got: dict[str, np.ndarray]) -> None:
    assert header == ref.COLUMNS
    n = len(expected["t_s"])
    assert len(got["t_s"]) == n, f"{len(got['t_s'])} rows, expected N = {n}"
    problems = []
    for name in ref.COLUMNS:
        a, b = expected[name], got[name]
        nan_a, nan_b = np.isnan(a), np.isnan(b)
        if not np.array_equal(nan_a, nan_b):
            k = int(np.argmax(nan_a != nan_b))
            problems.append(f"{name}: empty/non-empty mismatch first at k={k}")
            continue
        d = np.where(nan_a, 0.0, np.abs(a - b))
        bad = d > TOL[name]
        if bad.any():
            k = int(np.argmax(bad))
            problems.append(
                f"{name}: max |diff| {d.max():.3e} > {TOL[name]:g}, first at k={k} "
                f"(t={expected['t_s'][k]:.4f} s: reference {a[k]!r}, package {b[k]!r})"
            )
    assert not problems, "\n".join(problems)


@pytest.fixture(scope="module")
def expected_cache():
    return {}


def _expected(name: str, cache: dict) -> dict[str, np.ndarray]:
    if name not in cache:
        cache[name] = ref.simulate(tomllib.loads(SCENARIOS[name]))
    return cache[name]


def test_every_pairing_is_covered():
    covered = {_laws(text) for text in SCENARIOS.values()}
    assert set(PAIRINGS) <= covered


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_reference_run_is_bounded(name, expected_cache):
    """The chosen scenarios do not diverge (checked on the oracle itself)."""
    out = _expected(name, expected_cache)
    for col in ("pitch_rad", "yaw_rad", "pitch_rate_rad_s", "yaw_rate_rad_s"):
        assert np.all(np.isfinite(out[col]))
    assert np.abs(out["pitch_rate_rad_s"]).max() < 50.0
    assert np.abs(out["yaw_rate_rad_s"]).max() < 50.0


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_api_trajectory_matches_reference(name, tmp_path, expected_cache):
    path = tmp_path / f"{name}.toml"
    path.write_text(SCENARIOS[name])
    result = heli2dof.simulate(heli2dof.load_scenario(path))
    csv_path = tmp_path / "trajectory.csv"
    result.to_csv(csv_path)
    header, got = read_csv(csv_path)
    compare(_expected(name, expected_cache), header, got)


@pytest.mark.parametrize("name", ["aibs_lqr", "ibs_openclip", "lqr_ibs"])
def test_cli_trajectory_matches_reference(name, tmp_path, expected_cache):
    path = tmp_path / f"{name}.toml"
    path.write_text(SCENARIOS[name])
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "heli2dof", "run", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    header, got = read_csv(out / "trajectory.csv")
    compare(_expected(name, expected_cache), header, got)


def test_oracle_lqr_gain_matches_reference_file():
    k = ref.lqr_gain(dict(ref.PLANT_DEFAULTS), [200, 150, 100, 200, 50, 50], [1, 1])
    quanser = np.array(
        [[18.94, 1.98, 7.49, 1.53, 7.03, 0.77], [-2.22, 19.45, -0.45, 11.90, -0.77, 7.03]]
    )
    np.testing.assert_allclose(k, quanser, atol=0.006)


def test_oracle_references():
    spec = {"shape": "sawtooth", "amplitude_deg": 10.0, "period_s": 4.0, "offset_deg": 5.0}
    r, rd, rdd = ref.reference(spec, 1.0)
    assert r == pytest.approx(np.radians(5.0 + 10.0 * (2 * 0.25 - 1)))
    assert rd == pytest.approx(2 * np.radians(10.0) / 4.0) and rdd == 0.0
    sq = {"shape": "square", "amplitude_deg": 10.0, "period_s": 4.0, "offset_deg": 0.0}
    assert ref.reference(sq, 1.9)[0] == pytest.approx(np.radians(10.0))
    assert ref.reference(sq, 2.1)[0] == pytest.approx(np.radians(-10.0))
    si = {"shape": "sine", "amplitude_deg": 10.0, "period_s": 4.0, "offset_deg": 0.0}
    r, rd, rdd = ref.reference(si, 0.0)
    assert r == 0.0 and rd == pytest.approx(np.radians(10.0) * 2 * np.pi / 4.0) and rdd == 0.0

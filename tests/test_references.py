"""Reference shapes against their definitions, derivatives against finite differences,
and the prefilter's convergence."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from heli2dof.references import prefilter, reference_samples, reference_signal
from heli2dof.scenario import ReferenceSpec


def test_square_follows_the_modulo_rule() -> None:
    spec = ReferenceSpec(shape="square", amplitude_deg=10.0, period_s=4.0, offset_deg=5.0)
    t = np.array([0.0, 1.0, 1.999, 2.0, 3.5, 4.0, 6.1])
    r = reference_signal(spec, t)
    np.testing.assert_allclose(np.degrees(r[:, 0]), [15, 15, 15, -5, -5, 15, -5])
    assert np.all(r[:, 1:] == 0.0)


def test_sawtooth_ramps_with_slope_2a_over_p() -> None:
    spec = ReferenceSpec(shape="sawtooth", amplitude_deg=10.0, period_s=5.0)
    t = np.array([0.0, 1.25, 2.5, 4.999, 5.0])
    r = np.degrees(reference_signal(spec, t))
    np.testing.assert_allclose(r[:, 0], [-10.0, -5.0, 0.0, 9.996, -10.0], atol=1e-9)
    np.testing.assert_allclose(r[:, 1], 2 * 10.0 / 5.0)
    assert np.all(r[:, 2] == 0.0)


@pytest.mark.parametrize("shape", ["sine", "sawtooth", "constant", "multisine"])
def test_derivatives_match_finite_differences(shape: str) -> None:
    spec = ReferenceSpec(shape=shape, amplitude_deg=12.0, period_s=7.0, offset_deg=-3.0)
    t = np.linspace(0.3, 3.0, 50)  # away from the sawtooth's jump at t = 7
    h = 1e-5
    r, rp, rm = (reference_signal(spec, t + d) for d in (0.0, h, -h))
    np.testing.assert_allclose(r[:, 1], (rp[:, 0] - rm[:, 0]) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(r[:, 2], (rp[:, 1] - rm[:, 1]) / (2 * h), atol=1e-5)


def test_prefilter_smooths_a_step_and_converges_to_the_continuous_filter() -> None:
    """A unit step through y'' = w^2 (1 - y) - 2 w y' has y = 1 - (1 + w t) exp(-w t)."""
    w, t_end = 4.0, 3.0
    errors = []
    for ts in (0.01, 0.005, 0.0025):
        n = round(t_end / ts) + 1
        out = prefilter(np.r_[0.0, np.ones(n - 1)], w, ts)
        t = np.arange(n) * ts
        exact = 1 - (1 + w * t) * np.exp(-w * t)
        errors.append(np.max(np.abs(out[1:, 0] - exact[1:])))
        assert out[0].tolist() == [0.0, 0.0, 0.0]
    np.testing.assert_allclose(np.log2(np.array(errors[:-1]) / errors[1:]), 1.0, atol=0.15)


def test_prefilter_off_by_default_and_on_request() -> None:
    spec = ReferenceSpec(shape="square", period_s=2.0)
    raw = reference_samples(spec, 100, 0.05)
    assert np.all(raw[:, 1] == 0.0)
    smooth = reference_samples(
        ReferenceSpec(shape="square", period_s=2.0, prefilter_rad_s=8.0), 100, 0.05
    )
    assert np.max(np.abs(np.diff(smooth[:, 0]))) < 0.5 * np.max(np.abs(np.diff(raw[:, 0])))
    assert np.any(smooth[:, 1] != 0.0)


@settings(max_examples=200, deadline=None)
@given(
    period=st.floats(0.01, 100.0),
    ts=st.sampled_from([0.001, 0.002, 0.01, 0.05, 0.0123]),
    offset=st.integers(0, 10**6),
)
def test_square_phase_is_the_exact_remainder(period: float, ts: float, offset: int) -> None:
    """The fast phase test of the square wave decides as ``np.mod(t, P) < P / 2`` does,
    on sample times and exactly at the edges (multiples of half the period)."""
    k = np.arange(offset, offset + 2000)
    t = np.concatenate([k * ts, np.arange(2000) * (period / 2), np.arange(2000) * period])
    spec = ReferenceSpec(shape="square", amplitude_deg=1.0, period_s=period)
    expected = np.where(np.mod(t, period) < period / 2, 1.0, -1.0)
    got = np.sign(reference_signal(spec, t)[:, 0])
    assert np.array_equal(got, expected)


def test_multisine_peak_spectrum_and_phases() -> None:
    """Peak A over a period, equal lines at the harmonics 1..H of 1/P and nothing else."""
    spec = ReferenceSpec(shape="multisine", amplitude_deg=12.0, period_s=8.0, harmonics=10,
                         offset_deg=2.0)  # fmt: skip
    n = 8192
    t = np.arange(n) * 8.0 / n
    r = reference_signal(spec, t)[:, 0]
    assert np.degrees(np.abs(r - np.radians(2.0)).max()) == pytest.approx(12.0, rel=2e-3)
    lines = np.abs(np.fft.rfft(r - r.mean())) / (n / 2)
    np.testing.assert_allclose(lines[1:11], lines[1], rtol=1e-9)
    assert lines[11:].max() < 1e-9 * lines[1]


LOOP_SHAPES = [
    {"shape": shape, "prefilter_rad_s": w, "amplitude_deg": 8.0, "period_s": 1.3}
    for shape in ("constant", "square", "sine", "sawtooth", "multisine")
    for w in (0.0, 3.0)
]


@pytest.mark.parametrize("spec", LOOP_SHAPES, ids=lambda s: f"{s['shape']}-{s['prefilter_rad_s']}")
def test_the_loop_evaluates_the_references_bit_for_bit(spec) -> None:
    """The compiled loop evaluates a reference at each sample (``reference_row``): in one
    run, in pieces and in a batch, its rows are bitwise those computed beforehand."""
    from heli2dof import parse_scenario, simulate, simulate_many
    from heli2dof.engine.loop import ClosedLoop

    scenario = parse_scenario(
        {"duration_s": 3.0, "sample_time_s": 0.01, "reference": {"pitch": spec, "yaw": spec}}
    )
    expected = reference_samples(scenario.reference_pitch, scenario.n_samples, 0.01)
    whole = simulate(scenario)
    pieces = ClosedLoop(scenario)
    for k in (1, 2, 57, 200, None):
        pieces.run(k)
    batch = simulate_many([scenario, scenario], workers=2)
    for refs in (whole.references, pieces.result().references, *(r.references for r in batch)):
        assert np.array_equal(refs[:, 0], expected) and np.array_equal(refs[:, 1], expected)
    assert np.array_equal(whole.x, pieces.result().x)


def test_a_reference_that_overflows_in_a_batch_is_refused_naming_it() -> None:
    from heli2dof import ScenarioError, parse_scenario, simulate_many

    bad = parse_scenario({"duration_s": 0.2, "reference": {"pitch": {"prefilter_rad_s": 1e308}}})
    good = parse_scenario({"duration_s": 0.2})
    with pytest.raises(
        ScenarioError, match=r"^reference\.pitch: the reference .* overflow at t = 0 "
    ):
        simulate_many([good, bad], workers=2)


def test_a_run_that_stops_early_still_refuses_a_reference_that_overflows_later() -> None:
    """The loop evaluates the references as it goes: a run that diverges at its first
    step still refuses a yaw sawtooth whose phase overflows at t = 0.9 s, as when the
    references were all computed first."""
    from heli2dof import ScenarioError, parse_scenario, simulate, simulate_many

    data = {
        "duration_s": 2.0,
        "plant": {"mass_kg": 1.7e308, "l_cm_m": 2.0},  # the first RK4 step gives NaN
        "controller": {"pitch": "open_loop", "yaw": "open_loop"},
    }
    assert simulate(parse_scenario(data)).t.size == 1  # diverged at once
    late = parse_scenario({**data, "reference": {"yaw": {"shape": "sawtooth", "period_s": 1e-308}}})
    message = r"^reference\.yaw: the reference .* overflow at t = 0\.9 s"
    for run in (simulate, lambda s: simulate_many([s, s], workers=2)):
        with pytest.raises(ScenarioError, match=message):
            run(late)


def test_a_loop_moved_to_a_later_sample_makes_the_references_before_it() -> None:
    from heli2dof import parse_scenario
    from heli2dof.engine.loop import ClosedLoop

    spec = {"shape": "sine", "period_s": 1.7, "prefilter_rad_s": 3.0}
    scenario = parse_scenario(
        {"duration_s": 2.0, "sample_time_s": 0.01, "reference": {"pitch": spec}}
    )
    loop = ClosedLoop(scenario)
    loop.k = 150
    expected = reference_samples(scenario.reference_pitch, 150, scenario.sample_time_s)
    assert np.array_equal(loop.result().references[:, 0], expected)
    loop.k = scenario.n_samples + 50  # beyond the end: the rows there are, none past them
    assert np.array_equal(
        loop.result().references[:, 0],
        reference_samples(scenario.reference_pitch, scenario.n_samples, scenario.sample_time_s),
    )

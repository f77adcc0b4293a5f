"""``heli2dof tune``: the reported costs against independent single runs, never worse
than the base gains, the convergence history, the divergence penalty, determinism,
and bad tune files."""

from __future__ import annotations

import csv
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import DIVERGING_YAW_TOML

from heli2dof import parse_scenario, simulate
from heli2dof.cli import main
from heli2dof.sweeps.tune import DIVERGED_COST, load_tune, tune

BASE = """\
duration_s = 3.0
[reference.pitch]
shape = "square"
amplitude_deg = 10.0
period_s = 3.0
"""

TUNE = """\
base = "base.toml"
[grid]
"plant.mass_kg" = [1.2, 2.5]
[tune]
cost = "COST"
seed = 3
maxiter = 3
popsize = 2
[tune.bounds]
"controller.backstepping.c1" = [1.0, 30.0]
"controller.backstepping.c2" = [0.5, 20.0]
"controller.backstepping.lambda" = [0.1, 20.0]
"controller.adaptation.gamma" = [0.0, 100.0]
"""

PAPER = {"c1": 7.8, "c2": 1.9, "lambda": 3.5, "gamma": 10.0}


def write(folder: Path, text: str, base: str = BASE) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.toml").write_text(base)
    (folder / "tune.toml").write_text(text)
    return folder / "tune.toml"


def itae(mass: float, gains: dict[str, float]) -> float:
    """Pitch ITAE of one run built by hand from the base file."""
    data = tomllib.loads(BASE)
    data["plant"] = {"mass_kg": mass}
    data["controller"] = {
        "backstepping": {k: gains[k] for k in ("c1", "c2", "lambda")},
        "adaptation": {"gamma": gains["gamma"]},
    }
    return simulate(parse_scenario(data)).metrics["pitch"]["itae_deg_s2"]


@pytest.fixture(scope="module", params=["mean", "worst"])
def tuned(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(request.param)
    path = write(folder, TUNE.replace("COST", request.param))
    assert main(["tune", str(path), "--out", str(folder / "out")]) == 0
    report = json.loads((folder / "out" / "tune.json").read_text())
    with open(folder / "out" / "history.csv", newline="") as fh:
        history = list(csv.DictReader(fh))
    return request.param, path, report, history


def gains(values: dict[str, float]) -> dict[str, float]:
    return {key.split(".")[-1]: value for key, value in values.items()}


def test_costs_are_those_of_independent_runs(tuned) -> None:
    how, _, report, _ = tuned
    aggregate = np.mean if how == "mean" else np.max
    for which in ("tuned", "base"):
        per_mass = [itae(m, gains(report[which]["values"])) for m in (1.2, 2.5)]
        assert report[which]["run_costs"] == per_mass
        assert report[which]["cost"] == pytest.approx(aggregate(per_mass), rel=1e-15)
    assert gains(report["base"]["values"]) == PAPER


def test_never_worse_than_the_paper_and_says_by_how_much(tuned) -> None:
    _, _, report, _ = tuned
    base, best = report["base"]["cost"], report["tuned"]["cost"]
    assert best <= base
    assert report["improvement"]["absolute"] == pytest.approx(base - best)
    assert report["improvement"]["relative"] == pytest.approx(1 - best / base)


def test_history_is_the_best_so_far_of_whole_generations(tuned) -> None:
    _, _, report, history = tuned
    population = max(5, 2 * 4)
    assert [int(h["generation"]) for h in history] == list(range(len(history)))
    assert [int(h["evaluations"]) for h in history] == [
        population * (i + 1) for i in range(len(history))
    ]
    best = [float(h["best_cost"]) for h in history]
    assert best == sorted(best, reverse=True)
    assert best == list(np.minimum.accumulate([float(h["generation_best_cost"]) for h in history]))
    assert best[-1] == report["tuned"]["cost"]
    assert 1 <= report["generations"] <= 3


def test_same_seed_same_result(tuned) -> None:
    _, path, report, _ = tuned
    again = tune(load_tune(path))
    assert (
        dict(zip(report["tuned"]["values"], again.values, strict=True)) == report["tuned"]["values"]
    )


def test_a_diverged_run_costs_the_penalty(tmp_path: Path) -> None:
    base = DIVERGING_YAW_TOML
    text = """\
base = "base.toml"
[tune]
metric = "yaw.itae_deg_s2"
[tune.bounds]
"controller.open_loop.v_yaw_V" = [0.0, 15.0]
"""
    spec = load_tune(write(tmp_path, text, base))
    costs = spec.run_costs(np.array([[0.0], [15.0]]))
    assert costs[0, 0] == pytest.approx(0.0, abs=1e-9) and costs[1, 0] == DIVERGED_COST


OK = TUNE.replace("COST", "mean")

BAD = [
    ("no tune table", OK.split("[tune]")[0], "tune"),
    ("unknown tune key", OK.replace("seed = 3", "sed = 3"), "tune.sed"),
    ("unknown metric", OK.replace("[tune]\n", '[tune]\nmetric = "pitch.rms"\n'), "tune.metric"),
    ("bad cost", TUNE, "tune.cost"),
    ("zero maxiter", OK.replace("maxiter = 3", "maxiter = 0"), "tune.maxiter"),
    ("negative popsize", OK.replace("popsize = 2", "popsize = -2"), "tune.popsize"),
    (
        "bounds without the paper's value",
        OK.replace('c1" = [1.0, 30.0]', 'c1" = [8.0, 30.0]'),
        "tune.bounds.controller.backstepping.c1",
    ),
    (
        "low above high",
        OK.replace('c2" = [0.5, 20.0]', 'c2" = [20.0, 0.5]'),
        "tune.bounds.controller.backstepping.c2",
    ),
    (
        "not numbers",
        OK.replace('c2" = [0.5, 20.0]', 'c2" = ["low", 20.0]'),
        "tune.bounds.controller.backstepping.c2",
    ),
    (
        "unknown key",
        OK.replace('"controller.backstepping.c2"', '"controller.backstepping.c3"'),
        "controller.backstepping.c3",
    ),
    (
        "a bound breaks a scenario rule",
        OK.replace('c2" = [0.5, 20.0]', 'c2" = [-1.0, 20.0]'),
        "controller.backstepping.c2",
    ),
    (
        "a bound under two spellings",
        OK.replace("[tune.bounds]\n", "[tune.bounds]\ncontroller.backstepping.c2 = [1.0, 3.0]\n"),
        "tune.bounds.controller.backstepping.c2 is given twice",
    ),
    (
        "tuned and varied",
        OK.replace('"plant.mass_kg" = [1.2, 2.5]', '"controller.backstepping.c1" = [5.0, 7.0]'),
        "tune.bounds.controller.backstepping.c1",
    ),
]


@pytest.mark.parametrize("text, key", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_tune_files_are_refused_naming_the_key(tmp_path: Path, capsys, text, key) -> None:
    out = tmp_path / "out"
    assert main(["tune", str(write(tmp_path, text)), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and key in err
    assert not out.exists()


def test_a_candidate_inside_the_bounds_that_breaks_a_rule_is_refused(tmp_path: Path, capsys):
    # Both ends are whole multiples of step_s, the values between them mostly are not.
    text = OK.split("[tune.bounds]")[0] + '[tune.bounds]\n"sample_time_s" = [0.01, 0.05]\n'
    out = tmp_path / "out"
    assert main(["tune", str(write(tmp_path, text)), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: tune.bounds") and err.count("\n") == 1
    assert "sample_time_s" in err
    assert not out.exists() and not list(tmp_path.glob(".out.*"))

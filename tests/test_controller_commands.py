"""A user's controller class (tests/user/my_controllers.py, outside the package) through
every command: sweep (local and on a Dask LocalCluster of two workers, options swept),
tune (an option tuned), and hil against virtual-heli (compute time counted; a failing
step is the interlock)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from heli2dof import parse_scenario, simulate
from heli2dof.boards.process import VirtualHeliProcess
from heli2dof.boards.session import read_board_log
from heli2dof.cli import main

USER = Path(__file__).parent / "user"
BASE = """\
duration_s = 3.0
[reference.pitch]
shape = "square"
amplitude_deg = 10.0
period_s = 3.0
[controller]
class = "my_controllers.py:Backstepping"
[controller.options]
c1 = 7.8
gamma = 10.0
"""
SWEEP = """\
base = "base.toml"
[grid]
"controller.options.c1" = [5.0, 7.8, -1.0]
"plant.mass_kg" = [1.3872, 2.0]
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("user")
    shutil.copy(USER / "my_controllers.py", folder)
    (folder / "base.toml").write_text(BASE)
    (folder / "sweep.toml").write_text(SWEEP)
    return folder


def one_run(folder: Path, c1: float, mass: float) -> dict:
    import tomllib

    data = tomllib.loads(BASE)
    data["controller"]["options"]["c1"] = c1
    data["plant"] = {"mass_kg": mass}
    return simulate(parse_scenario(data, folder=folder)).metrics


@pytest.fixture(scope="module")
def local_table(folder: Path):
    out = folder / "local"
    assert main(["sweep", str(folder / "sweep.toml"), "--out", str(out), "--quiet"]) == 0
    return pq.read_table(out / "runs.parquet")


def test_sweep_varies_an_option_and_a_rejected_value_is_a_row(folder, local_table) -> None:
    rows = local_table.to_pylist()
    assert len(rows) == 6
    for row in rows:
        if row["controller.options.c1"] < 0:
            assert "constructor rejected" in row["error"] and row["pitch.rms_error_deg"] is None
        else:
            assert row["error"] is None
            expected = one_run(folder, row["controller.options.c1"], row["plant.mass_kg"])
            assert row["pitch.rms_error_deg"] == expected["pitch"]["rms_error_deg"]


def test_sweep_on_dask_workers_imports_the_file_there(folder, local_table) -> None:
    pytest.importorskip("distributed")
    out = folder / "dask"
    cmd = [sys.executable, "-m", "heli2dof", "sweep", str(folder / "sweep.toml"), "--out"]
    cmd += [str(out), "--quiet", "--no-plots", "--dask-local", "2", "--chunk", "2"]
    # run from elsewhere: the workers find the file by the base scenario's folder
    subprocess.run(cmd, check=True, timeout=180, capture_output=True, cwd="/")
    assert pq.read_table(out / "runs.parquet").equals(local_table)


def test_tune_an_option_of_the_class(folder) -> None:
    (folder / "tune.toml").write_text(
        'base = "base.toml"\n[grid]\n"plant.mass_kg" = [2.0]\n'
        "[tune]\nseed = 1\nmaxiter = 2\npopsize = 2\n"
        '[tune.bounds]\n"controller.options.c1" = [2.0, 20.0]\n'
    )
    out = folder / "tune"
    assert main(["tune", str(folder / "tune.toml"), "--out", str(out)]) == 0
    report = json.loads((out / "tune.json").read_text())
    c1 = report["tuned"]["values"]["controller.options.c1"]
    cost = one_run(folder, c1, 2.0)["pitch"]["itae_deg_s2"]
    assert report["tuned"]["cost"] == pytest.approx(cost, rel=1e-12)
    assert report["base"]["cost"] == one_run(folder, 7.8, 2.0)["pitch"]["itae_deg_s2"]
    assert report["tuned"]["cost"] <= report["base"]["cost"]


HIL_BASE = """\
duration_s = 1.0
sample_time_s = 0.01
[initial]
pitch_deg = 0.0
[reference.pitch]
shape = "sine"
amplitude_deg = 5.0
period_s = 2.0
[sensor]
model = "encoder"
[controller]
class = "my_controllers.py:CLASS"
[controller.options]
OPTIONS
"""


def hil(folder: Path, cls: str, options: str, name: str):
    path = folder / f"{name}.toml"
    path.write_text(HIL_BASE.replace("CLASS", cls).replace("OPTIONS", options))
    out = folder / name
    with VirtualHeliProcess(["--scenario", str(path), "--watchdog-ms", "2000"]) as heli:
        cmd = [sys.executable, "-m", "heli2dof", "hil", str(path), "--board", heli.url]
        done = subprocess.run(
            [*cmd, "--out", str(out), "--timeout-ms", "2000"], capture_output=True, text=True
        )
        status = heli.status()
    return done, status, out


def test_hil_runs_the_class_against_virtual_heli(folder) -> None:
    done, status, out = hil(folder, "Backstepping", "c1 = 7.8", "hil_ok")
    assert done.returncode == 0, done.stderr
    assert (status.v_pitch_last, status.v_yaw_last) == (0.0, 0.0)
    timing = json.loads((out / "timing.json").read_text())
    assert timing["samples"] == 100 and timing["compute_p50_s"] > 0
    rows, stop = read_board_log(out / "trajectory.csv")  # the samples, then the stop's 0 V
    assert stop == "0 V sent and confirmed: completed"
    log = rows[:, [1, 5]]
    assert np.degrees(np.abs(log[50:, 0] - log[50:, 1])).max() < 2.0  # it tracks


@pytest.mark.parametrize(("mode", "says"), [("raise", "boom"), ("nan", "non-finite"),
                                            ("shape", "shape (3,)")])  # fmt: skip
def test_hil_failing_step_is_the_interlock(folder, mode, says) -> None:
    done, status, out = hil(folder, "Broken", f'mode = "{mode}"\nat_s = 0.3', f"hil_{mode}")
    lines = done.stderr.strip().splitlines()
    assert done.returncode != 0 and len(lines) == 1, lines
    assert says in lines[0] and "Broken" in lines[0] and "0 V sent" in lines[0]
    assert (status.v_pitch_last, status.v_yaw_last) == (0.0, 0.0)
    assert json.loads((out / "timing.json").read_text())["samples"] == 30

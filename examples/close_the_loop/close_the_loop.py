"""Close the loop against a virtual rig: excite, identify, redesign, verify.

The rig is ``heli2dof virtual-heli --scenario rig.toml``, a plant that differs from the
manual by 30 % in six parameters; the engineer knows only the manual. Each step is
the ``heli2dof`` command a user types (docs/identification.md), run as a child
process:

1. ``heli2dof excite``: the excitation experiment, checked on the manual's plant.
2. ``heli2dof hil excite.toml --board virtual://...``: record it on the rig.
3. ``heli2dof identify``: the six parameters, with intervals.
4. ``heli2dof design lqr``: the nominal gain (manual) and the redesigned one
   (``identified.toml``); ``redesigned.toml`` is ``verify.toml`` plus the identified
   plant as the controller's ``[controller.model]``.
5. Verify: both designs on the rig's true plant by simulation, and both on the rig by
   ``heli2dof hil``. Metric: the RMS tracking error of pitch and of yaw (deg) over the
   run (on the rig, of the measured angles).

Run: ``python examples/close_the_loop/close_the_loop.py --out ctl/`` (about two
minutes of real time; ``--excite-s`` and ``--verify-s`` shorten it). Prints a table
and writes ``OUT/summary.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np

from heli2dof import PlantParams, parse_scenario, simulate
from heli2dof.boards.process import VirtualHeliProcess
from heli2dof.boards.session import read_board_log
from heli2dof.engine.result import CSV_COLUMNS
from heli2dof.identify import read_log
from heli2dof.scenario import read_toml

HERE = Path(__file__).resolve().parent
FREE = ("J_pitch_kg_m2", "J_yaw_kg_m2", "K_pp_Nm_V", "K_yy_Nm_V", "B_pitch_Nms_rad",
        "B_yaw_Nms_rad")  # fmt: skip
PATIENT = ("--timeout-ms", "500")  # a loaded machine may stall a sample; the rig waits


def heli2dof(*args: str) -> str:
    """Run ``heli2dof ARGS`` in a child process; return its stdout (fails loudly)."""
    done = subprocess.run([sys.executable, "-m", "heli2dof", *args], capture_output=True,
                          text=True)  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(f"heli2dof {' '.join(args)} failed: {done.stderr.strip()}")
    return done.stdout


def on_the_rig(scenario: Path, out: Path, seconds: float) -> None:
    """``heli2dof hil`` against a fresh virtual rig (it starts at rest, as a real one)."""
    with VirtualHeliProcess(["--scenario", str(HERE / "rig.toml"), "--watchdog-ms", "500"]) as rig:
        heli2dof("hil", str(scenario), "--board", rig.url, "--out", str(out),
                 "--duration", str(seconds), *PATIENT)  # fmt: skip


def rms_errors(angles: np.ndarray, refs: np.ndarray) -> dict[str, float]:
    """RMS of ``angle - reference`` per axis (deg)."""
    err = np.degrees(angles - refs)
    return {"pitch_deg": float(np.sqrt(np.mean(err[:, 0] ** 2))),
            "yaw_deg": float(np.sqrt(np.mean(err[:, 1] ** 2)))}  # fmt: skip


def logged_errors(folder: Path) -> dict[str, float]:
    """RMS tracking errors of a ``hil`` log (measured angles against the references)."""
    rows, _ = read_board_log(folder / "trajectory.csv")  # the samples, not the stop's 0 V
    data = rows[:, [CSV_COLUMNS.index(c) for c in ("pitch_rad", "yaw_rad", "pitch_ref_rad",
                                                    "yaw_ref_rad")]]  # fmt: skip
    return rms_errors(data[:, :2], data[:, 2:])


def simulated_errors(verify: dict, rig_plant: dict, belief: dict, seconds: float) -> dict:
    """RMS tracking errors of ``verify`` on the rig's true plant, the controller believing
    ``belief`` (``[controller.model]``)."""
    data = {**verify, "duration_s": seconds, "plant": rig_plant,
            "controller": {**verify["controller"], "model": belief}}  # fmt: skip
    result = simulate(parse_scenario(data))
    return rms_errors(result.x[:, [0, 2]], result.references[:, :, 0])


def close_the_loop(out: Path, excite_s: float, verify_s: float, sample_time_s: float) -> dict:
    """Run the five steps into ``out``; return the summary (also ``out/summary.json``)."""
    out.mkdir(parents=True, exist_ok=True)
    # 1-2. excite, on the manual's plant (all the engineer knows), then on the rig
    heli2dof("excite", "--out", str(out / "excite"), "--duration-s", str(excite_s),
             "--sample-time-s", str(sample_time_s))  # fmt: skip
    on_the_rig(out / "excite" / "excite.toml", out / "rig-excite", excite_s)
    # 3. identify
    heli2dof("identify", str(out / "rig-excite" / "trajectory.csv"), "--free", ",".join(FREE),
             "--out", str(out / "id"))  # fmt: skip
    identification = json.loads((out / "id" / "identification.json").read_text())
    identified = {k: identification["estimates"][k]["value"] for k in FREE}
    # 4. redesign: the gain on the identified plant, and the scenario that runs it
    verify_text = (HERE / "verify.toml").read_text()
    gains = {name: json.loads(heli2dof("design", "lqr", str(path)))["K"]
             for name, path in (("nominal", HERE / "verify.toml"),
                                ("redesigned", out / "id" / "identified.toml"))}  # fmt: skip
    model = tomllib.loads((out / "id" / "identified.toml").read_text())["controller"]["model"]
    redesigned = out / "redesigned.toml"
    redesigned.write_text(verify_text + "\n[controller.model]   # heli2dof identify\n"
                          + "".join(f"{k} = {v!r}\n" for k, v in model.items()))  # fmt: skip
    # 5. verify: by simulation on the rig's true plant, then on the rig
    rig_plant = read_toml(HERE / "rig.toml")["plant"]
    manual = {k: getattr(PlantParams(), k) for k in rig_plant}
    verify = read_toml(HERE / "verify.toml")
    simulated = {"nominal": simulated_errors(verify, rig_plant, manual, verify_s),
                 "redesigned": simulated_errors(verify, rig_plant, model, verify_s)}  # fmt: skip
    on_the_rig(HERE / "verify.toml", out / "rig-nominal", verify_s)
    on_the_rig(redesigned, out / "rig-redesigned", verify_s)
    rig = {"nominal": logged_errors(out / "rig-nominal"),
           "redesigned": logged_errors(out / "rig-redesigned")}  # fmt: skip
    samples = read_log(out / "rig-excite" / "trajectory.csv").t.size
    summary = {
        "rig_plant": rig_plant, "identified": identified,
        "identified_error_percent": {k: 100 * (identified[k] / rig_plant[k] - 1) for k in FREE},
        "warnings": identification["warnings"], "excite_samples": samples,
        "gains": gains, "simulated_rms": simulated, "rig_rms": rig,
    }  # fmt: skip
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument("--excite-s", type=float, default=60.0, help="excitation log (s)")
    parser.add_argument("--verify-s", type=float, default=20.0, help="each verification (s)")
    parser.add_argument("--sample-time-s", type=float, default=0.01, help="sample time (s)")
    args = parser.parse_args()
    s = close_the_loop(args.out, args.excite_s, args.verify_s, args.sample_time_s)
    print("parameter          rig         identified  error")
    for k in FREE:
        print(f"{k:<18} {s['rig_plant'][k]:<11.5g} {s['identified'][k]:<11.5g} "
              f"{s['identified_error_percent'][k]:+.2f} %")  # fmt: skip
    print("RMS tracking error (deg)    nominal pitch / yaw    redesigned pitch / yaw")
    for where in ("simulated_rms", "rig_rms"):
        n, r = s[where]["nominal"], s[where]["redesigned"]
        print(f"{where:<27} {n['pitch_deg']:6.3f} / {n['yaw_deg']:6.3f}        "
              f"{r['pitch_deg']:6.3f} / {r['yaw_deg']:6.3f}")  # fmt: skip


if __name__ == "__main__":
    main()

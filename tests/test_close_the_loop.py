"""The close-the-loop example (examples/close_the_loop/) end to end against a virtual rig
whose plant differs from the manual: excite, identify, redesign, verify.

Real time: a 20 s excitation and two 10 s verification runs on ``virtual-heli`` at
100 Hz, each through ``heli2dof hil``. The identification is looser here than on
simulated logs (within 10 %): on a shared machine the commands reach the virtual rig a
little late, so the logged voltages are not held exactly from their sample instants.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "close_the_loop" / "close_the_loop.py"


def _example():
    spec = importlib.util.spec_from_file_location("close_the_loop", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_close_the_loop_against_virtual_heli(tmp_path) -> None:
    example = _example()
    s = example.close_the_loop(tmp_path, excite_s=20.0, verify_s=10.0, sample_time_s=0.01)
    assert s["excite_samples"] == 2000
    for key, err in s["identified_error_percent"].items():
        assert abs(err) < 10.0, (key, err)
    assert s["gains"]["nominal"] != s["gains"]["redesigned"]
    # the stated metric: RMS tracking error of each axis, lower with the redesign
    for where in ("simulated_rms", "rig_rms"):
        nominal, redesigned = s[where]["nominal"], s[where]["redesigned"]
        for axis in ("pitch_deg", "yaw_deg"):
            assert redesigned[axis] < nominal[axis], (where, axis, nominal, redesigned)
    assert (tmp_path / "summary.json").exists()
    assert (tmp_path / "id" / "report.html").exists()

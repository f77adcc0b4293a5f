"""Record or compare every shipped scenario's trajectory, bit for bit.

``record FILE`` simulates every shipped scenario (plus a few variations that reach
the other controller and sensor paths) and stores the raw arrays in an ``.npz``;
``compare FILE`` simulates them again and reports, per case, whether every array is
bitwise equal. Used to show that a refactoring of the loop changes no result::

    python benchmarks/check_bitwise.py record /tmp/before.npz   # on the old code
    python benchmarks/check_bitwise.py compare /tmp/before.npz  # on the new code
"""

from __future__ import annotations

import sys

import numpy as np

from heli2dof import load_scenario, simulate
from heli2dof.experiments import shipped_scenarios

VARIATIONS = {
    "encoder_noise": {"sensor": {"model": "encoder", "noise_pitch_deg": 0.05, "seed": 3}},
    "aibs_ibs": {"controller": {"pitch": "aibs", "yaw": "ibs"}},
    "ibs_lqr_no_windup": {"controller": {"pitch": "ibs", "yaw": "lqr", "anti_windup": False}},
    "lqr_ibs": {"controller": {"pitch": "lqr", "yaw": "ibs"}},
    "open_loop": {
        "controller": {
            "pitch": "open_loop",
            "yaw": "open_loop",
            "open_loop": {"v_pitch_V": 3.0, "v_yaw_V": -1.0},
        }
    },
    "aibs_open_paper": {
        "controller": {"pitch": "aibs", "yaw": "open_loop", "adaptation": {"law": "paper"}}
    },
    "ts1ms_prefilter": {
        "sample_time_s": 0.001,
        "duration_s": 20.0,
        "reference": {"pitch": {"shape": "square", "prefilter_rad_s": 4.0}},
    },
    "sine_sawtooth": {
        "reference": {
            "pitch": {"shape": "sine", "period_s": 7.0, "prefilter_rad_s": 2.5},
            "yaw": {"shape": "sawtooth", "amplitude_deg": 20.0, "period_s": 9.0},
        }
    },
    "multisine_both": {
        "reference": {
            "pitch": {"shape": "multisine", "harmonics": 5, "prefilter_rad_s": 6.0},
            "yaw": {"shape": "multisine", "amplitude_deg": 15.0, "offset_deg": 5.0},
        }
    },
}


def cases() -> dict[str, object]:
    """Every shipped scenario, and the variations on fig09_aibs_square."""
    from heli2dof.scenario import parse_scenario, read_toml

    out = {name: load_scenario(path) for name, path in shipped_scenarios().items()}
    base = read_toml(shipped_scenarios()["fig09_aibs_square"])
    for name, change in VARIATIONS.items():
        data = dict(base)
        for key, value in change.items():
            if isinstance(value, dict):
                merged = dict(data.get(key, {}))
                merged.update(value)
                data[key] = merged
            else:
                data[key] = value
        out[name] = parse_scenario(data, name=name)
    return out


def arrays() -> dict[str, np.ndarray]:
    """The raw arrays of every case, keyed ``case/field``."""
    out = {}
    for name, scenario in cases().items():
        r = simulate(scenario)
        for field in ("t", "x", "references", "voltages", "clipped", "mass_hat", "mass_true"):
            out[f"{name}/{field}"] = np.asarray(getattr(r, field))
        out[f"{name}/diverged_at"] = np.array(
            [np.nan if r.diverged_at_s is None else r.diverged_at_s]
        )
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("record", "compare"):
        print(__doc__)
        return 2
    mode, path = argv
    now = arrays()
    if mode == "record":
        np.savez(path, **now)
        print(f"recorded {len(now)} arrays of {len(cases())} cases -> {path}")
        return 0
    before = np.load(path)
    bad = []
    for key in before.files:
        a, b = before[key], now.get(key)
        if b is None or a.shape != b.shape or a.tobytes() != b.tobytes():
            bad.append(key)
    cases_seen = sorted({k.split("/")[0] for k in before.files})
    print(f"{len(cases_seen)} cases, {len(before.files)} arrays compared; {len(bad)} differ")
    for key in bad:
        print(f"  differs: {key}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

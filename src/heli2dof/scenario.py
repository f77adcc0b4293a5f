"""Scenario files: TOML -> typed, validated :class:`Scenario` objects.

Every key has a default, so a file holds only what differs from it; unknown keys
are errors. Angles are in degrees in the file and in radians everywhere else.
Every problem is reported as a :class:`ScenarioError` whose message names the
offending key by its dotted name, e.g. ``plant.mass_kg must be positive (got -1)``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from heli2dof.params import FIELDS as PLANT_FIELDS
from heli2dof.params import PlantParams

MAX_COUNT = 10**8
"""Upper bound on RK4 steps per sample (guards against absurd inputs)."""

MAX_SAMPLES = 10**6
"""Upper bound on controller samples per run. A run keeps its whole trajectory in memory
and ``heli2dof run`` writes and plots it: at this length that peaked at about 1 GB (and
took 27 s) on the reference machine."""

MAX_PLANT_STEPS = 10**9
"""Upper bound on RK4 steps per run (samples x steps per sample): about 75 s of one core."""


class ScenarioError(ValueError):
    """A scenario (or sweep) file that cannot be used; the message names the key."""


# --------------------------------------------------------------------------- schema


@dataclass(frozen=True)
class InitialState:
    """Initial state of the plant (degrees and degrees per second)."""

    pitch_deg: float = -40.0
    yaw_deg: float = 0.0
    pitch_rate_deg_s: float = 0.0
    yaw_rate_deg_s: float = 0.0

    def to_state(self) -> np.ndarray:
        """The state vector ``[theta, theta', psi, psi']`` (rad, rad/s)."""
        return np.radians(
            [self.pitch_deg, self.pitch_rate_deg_s, self.yaw_deg, self.yaw_rate_deg_s]
        )


@dataclass(frozen=True)
class PlantChange:
    """From ``t_s`` on, the listed true parameters take new values.

    ``values`` maps :class:`~heli2dof.params.PlantParams` field names to their new
    values. ``added_mass_kg`` at ``added_mass_arm_m`` (m from the pivot along the
    body, > 0 toward the front propeller) adds a point mass; see
    :func:`heli2dof.model.point_mass.add_point_mass`.
    """

    t_s: float
    values: Mapping[str, float] = field(default_factory=dict)
    added_mass_kg: float = 0.0
    added_mass_arm_m: float = 0.0


@dataclass(frozen=True)
class Disturbance:
    """External torques (N m) added on ``[t_s, t_s + duration_s)``."""

    t_s: float
    duration_s: float = 0.5
    pitch_torque_Nm: float = 0.0
    yaw_torque_Nm: float = 0.0


REFERENCE_SHAPES = ("constant", "square", "sine", "sawtooth", "multisine")
MAX_HARMONICS = 1000
"""Upper bound on a multisine's harmonics."""


@dataclass(frozen=True)
class ReferenceSpec:
    """A reference signal for one axis (see :mod:`heli2dof.references`).

    ``prefilter_rad_s > 0`` passes the signal through a critically damped
    second-order filter of that natural frequency (rad/s), which gives smooth
    r' and r'' for square waves; 0 (the default) turns it off. ``harmonics`` is the
    number of harmonics of ``1 / period_s`` in a ``multisine``.
    """

    shape: str = "constant"
    amplitude_deg: float = 10.0
    period_s: float = 20.0
    offset_deg: float = 0.0
    prefilter_rad_s: float = 0.0
    harmonics: int = 8


@dataclass(frozen=True)
class BacksteppingGains:
    """Gains of integral backstepping (1/s, 1/s, 1/s^2... as in the paper: all > 0)."""

    c1: float = 7.8
    c2: float = 1.9
    lambda_: float = 3.5


@dataclass(frozen=True)
class AdaptationSpec:
    """Mass-estimate update: gain (kg s^2 / m^2 per rad...), projection bounds (kg), law."""

    gamma: float = 10.0
    mass_min_kg: float = 0.5
    mass_max_kg: float = 5.0
    law: str = "corrected"


@dataclass(frozen=True)
class LqrSpec:
    """Diagonals of the LQR weights for ``[theta, psi, theta', psi', z_theta, z_psi]`` and ``V``."""

    q: tuple[float, ...] = (200.0, 150.0, 100.0, 200.0, 50.0, 50.0)
    r: tuple[float, ...] = (1.0, 1.0)


@dataclass(frozen=True)
class OpenLoopSpec:
    """Constant voltages (V) of an ``open_loop`` axis."""

    v_pitch_V: float = 0.0
    v_yaw_V: float = 0.0


PITCH_LAWS = ("lqr", "ibs", "aibs", "open_loop")
YAW_LAWS = ("lqr", "ibs", "open_loop")


@dataclass(frozen=True)
class ControllerSpec:
    """Which law runs each axis, and the controller's model and gains.

    With ``class_name`` set (``[controller] class`` in the file, resolved by
    :mod:`heli2dof.controllers.registry`; a file path is made absolute), that class
    runs instead, built with the keyword arguments ``options``; ``pitch`` and ``yaw``
    are then empty and the law tables unused.

    The controller's model of the plant is the initial ``[plant]`` table with the
    mass ``model_mass_kg`` and any parameter named in ``model`` (the
    ``[controller.model]`` table) replaced: pin the belief there to ask how a
    controller copes with a true plant that differs from it.
    """

    pitch: str = "aibs"
    yaw: str = "lqr"
    model_mass_kg: float = 1.3872
    anti_windup: bool = True
    model: Mapping[str, float] = field(default_factory=dict)
    backstepping: BacksteppingGains = BacksteppingGains()
    backstepping_yaw: BacksteppingGains = BacksteppingGains()
    adaptation: AdaptationSpec = AdaptationSpec()
    lqr: LqrSpec = LqrSpec()
    open_loop: OpenLoopSpec = OpenLoopSpec()
    class_name: str = ""
    options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def is_class(self) -> bool:
        """Whether a controller class (``[controller] class``) runs instead of the built-in laws."""
        return bool(self.class_name)

    def belief(self, plant: PlantParams) -> PlantParams:
        """The controller's model of ``plant``: ``model`` overrides, mass ``model_mass_kg``."""
        return plant.replace(**self.model, mass_kg=self.model_mass_kg)


SENSOR_MODELS = ("ideal", "encoder")


@dataclass(frozen=True)
class SensorSpec:
    """What the controller sees (see :mod:`heli2dof.sensors`).

    ``ideal``: the true state. ``encoder``: angles quantised to the encoders'
    counts per revolution, rates from Quanser's filtered derivative (second
    order, ``derivative_cutoff_hz``, ``derivative_damping``), optional seeded
    Gaussian angle noise (standard deviations in degrees).
    """

    model: str = "ideal"
    pitch_counts_per_rev: int = 4096
    yaw_counts_per_rev: int = 8192
    derivative_cutoff_hz: float = 20.0
    derivative_damping: float = 0.85
    noise_pitch_deg: float = 0.0
    noise_yaw_deg: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class Scenario:
    """A validated simulation scenario (times in s, angles in rad unless named ``_deg``)."""

    name: str = "scenario"
    description: str = ""
    duration_s: float = 60.0
    step_s: float = 0.001
    sample_time_s: float = 0.05
    initial: InitialState = InitialState()
    plant: PlantParams = PlantParams()
    changes: tuple[PlantChange, ...] = ()
    disturbances: tuple[Disturbance, ...] = ()
    reference_pitch: ReferenceSpec = ReferenceSpec()
    reference_yaw: ReferenceSpec = ReferenceSpec()
    controller: ControllerSpec = ControllerSpec()
    sensor: SensorSpec = SensorSpec()

    @property
    def n_samples(self) -> int:
        """Number of controller samples ``N = round(duration_s / sample_time_s)``."""
        return round(self.duration_s / self.sample_time_s)

    @property
    def substeps(self) -> int:
        """RK4 steps per controller sample, ``sample_time_s / step_s``."""
        return round(self.sample_time_s / self.step_s)

    @property
    def controller_model(self) -> PlantParams:
        """The controller's belief (see :class:`ControllerSpec`)."""
        return self.controller.belief(self.plant)

    def replace(self, **changes: Any) -> Scenario:
        """Return a copy with top-level fields changed (no re-validation)."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- checks


def _positive(v: float) -> str | None:
    return None if v > 0 else "must be positive"


def _nonnegative(v: float) -> str | None:
    return None if v >= 0 else "must not be negative"


_PLANT_RULES = {
    "mass_kg": _positive,
    "l_cm_m": _positive,
    "J_pitch_kg_m2": _positive,
    "J_yaw_kg_m2": _positive,
    "K_pp_Nm_V": _positive,
    "K_yy_Nm_V": _positive,
    "B_pitch_Nms_rad": _nonnegative,
    "B_yaw_Nms_rad": _nonnegative,
    "g_m_s2": _nonnegative,
    "v_pitch_max_V": _positive,
    "v_yaw_max_V": _positive,
}


def _fmt(value: Any) -> str:
    return repr(value) if isinstance(value, str) else str(value)


_INT64 = 2**63
"""TOML integers are 64-bit signed; tomllib reads longer ones, which are refused."""


def _check_int64(value: int, key: str) -> None:
    if not -_INT64 <= value < _INT64:
        raise ScenarioError(f"{key} is outside the 64-bit integer range of TOML")


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{key} must be a number (got {_fmt(value)})")
    if isinstance(value, int):
        _check_int64(value, key)
    if not math.isfinite(value):
        raise ScenarioError(f"{key} must be finite (got {value})")
    return float(value)


def _integer(value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"{key} must be a whole number (got {_fmt(value)})")
    _check_int64(value, key)
    return value


def _string(value: Any, key: str, choices: tuple[str, ...] | None = None) -> str:
    if not isinstance(value, str):
        raise ScenarioError(f"{key} must be a string (got {_fmt(value)})")
    if choices is not None and value not in choices:
        raise ScenarioError(f"{key} must be one of {', '.join(choices)} (got {value!r})")
    return value


def _table(value: Any, key: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ScenarioError(f"{key} must be a table (got {_fmt(value)})")
    return value


def _check_keys(table: Mapping[str, Any], allowed: set[str] | tuple[str, ...], prefix: str) -> None:
    for k in table:
        if k not in allowed:
            close = difflib.get_close_matches(k, list(allowed), n=1)
            hint = f" (did you mean {prefix}{close[0]}?)" if close else ""
            raise ScenarioError(f"unknown key {prefix}{k}{hint}")


def _rule(rule, value: float, key: str) -> float:
    problem = rule(value) if rule else None
    if problem:
        raise ScenarioError(f"{key} {problem} (got {value:g})")
    return value


def _numbers(
    table: Mapping[str, Any],
    cls: type,
    prefix: str,
    rules: Mapping[str, Any],
    renames: Mapping[str, str] | None = None,
) -> Any:
    """Build dataclass ``cls`` (all-number fields) from ``table``, with defaults."""
    renames = renames or {}
    names = {renames.get(f.name, f.name): f.name for f in dataclasses.fields(cls)}
    _check_keys(table, set(names), prefix)
    kwargs = {}
    for key, value in table.items():
        kwargs[names[key]] = _rule(rules.get(key), _number(value, prefix + key), prefix + key)
    return cls(**kwargs)


# --------------------------------------------------------------------------- parsing


_TOP_KEYS = (
    "name",
    "description",
    "duration_s",
    "step_s",
    "sample_time_s",
    "initial",
    "plant",
    "disturbance",
    "reference",
    "controller",
    "sensor",
)


def _parse_reference(table: Any, key: str) -> ReferenceSpec:
    table = dict(_table(table, key))
    shape = _string(table.pop("shape", "constant"), f"{key}.shape", REFERENCE_SHAPES)
    harmonics = _integer(table.pop("harmonics", 8), f"{key}.harmonics")
    if not 1 <= harmonics <= MAX_HARMONICS:
        raise ScenarioError(f"{key}.harmonics must be 1-{MAX_HARMONICS} (got {harmonics})")
    rules = {"period_s": _positive, "prefilter_rad_s": _nonnegative}
    spec = _numbers(table, ReferenceSpec, key + ".", rules)
    return dataclasses.replace(spec, shape=shape, harmonics=harmonics)


def _parse_plant(table: Any) -> tuple[PlantParams, tuple[PlantChange, ...]]:
    table = dict(_table(table, "plant"))
    changes_raw = table.pop("change", [])
    plant = _numbers(table, PlantParams, "plant.", _PLANT_RULES)
    if not isinstance(changes_raw, list):
        raise ScenarioError("plant.change must be an array of tables ([[plant.change]])")
    changes = []
    allowed = {"t_s", "added_mass_kg", "added_mass_arm_m", *PLANT_FIELDS}
    for i, entry in enumerate(changes_raw):
        prefix = f"plant.change[{i}]."
        entry = _table(entry, prefix[:-1])
        _check_keys(entry, allowed, prefix)
        if "t_s" not in entry:
            raise ScenarioError(f"{prefix}t_s is required")
        t_s = _rule(_nonnegative, _number(entry["t_s"], prefix + "t_s"), prefix + "t_s")
        values = {
            k: _rule(_PLANT_RULES.get(k), _number(v, prefix + k), prefix + k)
            for k, v in entry.items()
            if k in PLANT_FIELDS
        }
        added = _rule(
            _nonnegative,
            _number(entry.get("added_mass_kg", 0.0), prefix + "added_mass_kg"),
            prefix + "added_mass_kg",
        )
        arm = _number(entry.get("added_mass_arm_m", 0.0), prefix + "added_mass_arm_m")
        changes.append(
            PlantChange(t_s=t_s, values=values, added_mass_kg=added, added_mass_arm_m=arm)
        )
    changes.sort(key=lambda c: c.t_s)
    return plant, tuple(changes)


def _parse_disturbances(entries: Any) -> tuple[Disturbance, ...]:
    if not isinstance(entries, list):
        raise ScenarioError("disturbance must be an array of tables ([[disturbance]])")
    out = []
    for i, entry in enumerate(entries):
        prefix = f"disturbance[{i}]."
        entry = _table(entry, prefix[:-1])
        if "t_s" not in entry:
            raise ScenarioError(f"{prefix}t_s is required")
        out.append(
            _numbers(entry, Disturbance, prefix, {"t_s": _nonnegative, "duration_s": _positive})
        )
    return tuple(out)


def _parse_vector(value: Any, key: str, length: int, rule) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != length:
        raise ScenarioError(f"{key} must be a list of {length} numbers (got {_fmt(value)})")
    return tuple(_rule(rule, _number(v, f"{key}[{i}]"), f"{key}[{i}]") for i, v in enumerate(value))


_CLASS_KEYS = ("class", "options", "model", "model_mass_kg")
"""The ``[controller]`` keys that go with ``class``."""


def _parse_controller_class(table: dict[str, Any], folder: Path | None) -> dict[str, Any]:
    from heli2dof.controllers.registry import canonical_name, resolve

    for key in table:
        if key not in _CLASS_KEYS:
            raise ScenarioError(
                f"controller.class and controller.{key} cannot be used together "
                "(the built-in laws' keys do not apply to a controller class)"
            )
    name = canonical_name(_string(table["class"], "controller.class"), folder)
    cls = resolve(name)
    has = [m for m in ("reset", "step", "compiled_law") if callable(getattr(cls, m, None))]
    if "reset" not in has or ("step" not in has and "compiled_law" not in has):
        raise ScenarioError(
            f"controller.class = {table['class']!r}: {name} needs reset() and step() "
            "(or compiled_law())"
        )
    options = dict(_table(table.get("options", {}), "controller.options"))
    return {"class_name": name, "options": options, "pitch": "", "yaw": ""}


def _parse_controller(table: Any, folder: Path | None = None) -> ControllerSpec:
    table = dict(_table(table, "controller"))
    allowed = {f.name for f in dataclasses.fields(ControllerSpec)} - {
        "backstepping_yaw",
        "class_name",
    } | {"class"}
    _check_keys(table, allowed, "controller.")
    kw: dict[str, Any] = {}
    if "class" in table:
        kw = _parse_controller_class(table, folder)
    elif "options" in table:
        raise ScenarioError("controller.options needs controller.class")
    if "pitch" in table:
        kw["pitch"] = _string(table["pitch"], "controller.pitch", PITCH_LAWS)
    if "yaw" in table:
        kw["yaw"] = _string(table["yaw"], "controller.yaw", YAW_LAWS)
    if "model_mass_kg" in table:
        kw["model_mass_kg"] = _rule(
            _positive,
            _number(table["model_mass_kg"], "controller.model_mass_kg"),
            "controller.model_mass_kg",
        )
    if "anti_windup" in table:
        if not isinstance(table["anti_windup"], bool):
            raise ScenarioError(
                f"controller.anti_windup must be true or false (got {_fmt(table['anti_windup'])})"
            )
        kw["anti_windup"] = table["anti_windup"]

    bs = dict(_table(table.get("backstepping", {}), "controller.backstepping"))
    yaw_bs = _table(bs.pop("yaw", {}), "controller.backstepping.yaw")
    gain_rules = {"c1": _positive, "c2": _positive, "lambda": _positive}
    renames = {"lambda_": "lambda"}
    kw["backstepping"] = _numbers(
        bs, BacksteppingGains, "controller.backstepping.", gain_rules, renames
    )
    _numbers(yaw_bs, BacksteppingGains, "controller.backstepping.yaw.", gain_rules, renames)
    kw["backstepping_yaw"] = _numbers(
        {**bs, **yaw_bs}, BacksteppingGains, "controller.backstepping.yaw.", gain_rules, renames
    )

    model = _table(table.get("model", {}), "controller.model")
    allowed_model = set(PLANT_FIELDS) - {"mass_kg"}
    if "mass_kg" in model:
        raise ScenarioError("controller.model.mass_kg: set controller.model_mass_kg instead")
    _check_keys(model, allowed_model, "controller.model.")
    kw["model"] = {
        k: _rule(_PLANT_RULES.get(k), _number(v, f"controller.model.{k}"), f"controller.model.{k}")
        for k, v in model.items()
    }

    ad = dict(_table(table.get("adaptation", {}), "controller.adaptation"))
    law = _string(ad.pop("law", "corrected"), "controller.adaptation.law", ("corrected", "paper"))
    adaptation = _numbers(
        ad,
        AdaptationSpec,
        "controller.adaptation.",
        {"gamma": _nonnegative, "mass_min_kg": _positive, "mass_max_kg": _positive},
    )
    if adaptation.mass_min_kg >= adaptation.mass_max_kg:
        raise ScenarioError("controller.adaptation.mass_min_kg must be below mass_max_kg")
    kw["adaptation"] = dataclasses.replace(adaptation, law=law)

    lq = _table(table.get("lqr", {}), "controller.lqr")
    _check_keys(lq, ("q", "r"), "controller.lqr.")
    lqr = LqrSpec()
    if "q" in lq:
        lqr = dataclasses.replace(
            lqr, q=_parse_vector(lq["q"], "controller.lqr.q", 6, _nonnegative)
        )
    if "r" in lq:
        lqr = dataclasses.replace(lqr, r=_parse_vector(lq["r"], "controller.lqr.r", 2, _positive))
    kw["lqr"] = lqr

    kw["open_loop"] = _numbers(
        _table(table.get("open_loop", {}), "controller.open_loop"),
        OpenLoopSpec,
        "controller.open_loop.",
        {},
    )
    return ControllerSpec(**kw)


def _parse_sensor(table: Any) -> SensorSpec:
    table = dict(_table(table, "sensor"))
    _check_keys(table, {f.name for f in dataclasses.fields(SensorSpec)}, "sensor.")
    kw: dict[str, Any] = {}
    if "model" in table:
        kw["model"] = _string(table.pop("model"), "sensor.model", SENSOR_MODELS)
    for key in ("pitch_counts_per_rev", "yaw_counts_per_rev", "seed"):
        if key in table:
            value = _integer(table.pop(key), f"sensor.{key}")
            if key != "seed" and value <= 0:
                raise ScenarioError(f"sensor.{key} must be positive (got {value})")
            if key == "seed" and value < 0:
                raise ScenarioError(f"sensor.seed must not be negative (got {value})")
            kw[key] = value
    rules = {
        "derivative_cutoff_hz": _positive,
        "derivative_damping": _positive,
        "noise_pitch_deg": _nonnegative,
        "noise_yaw_deg": _nonnegative,
    }
    for key, value in table.items():
        kw[key] = _rule(rules[key], _number(value, f"sensor.{key}"), f"sensor.{key}")
    return SensorSpec(**kw)


def parse_scenario(
    data: Mapping[str, Any], name: str = "scenario", folder: str | Path | None = None
) -> Scenario:
    """Validate a scenario given as a (TOML-shaped) mapping.

    Parameters
    ----------
    data : mapping
        The parsed TOML document.
    name : str
        Name used when the document has no ``name`` key (usually the file's stem).
    folder : str or Path, optional
        The scenario file's folder: a relative ``controller.class`` file is found
        there (default: the working directory).

    Raises
    ------
    ScenarioError
        With a message naming the first offending key.
    """
    data = dict(_table(data, "scenario"))
    _check_keys(data, _TOP_KEYS, "")
    kw: dict[str, Any] = {"name": _string(data.get("name", name), "name")}
    kw["description"] = _string(data.get("description", ""), "description")
    for key in ("duration_s", "step_s", "sample_time_s"):
        if key in data:
            kw[key] = _rule(_positive, _number(data[key], key), key)
    kw["initial"] = _numbers(
        _table(data.get("initial", {}), "initial"), InitialState, "initial.", {}
    )
    kw["plant"], kw["changes"] = _parse_plant(data.get("plant", {}))
    kw["disturbances"] = _parse_disturbances(data.get("disturbance", []))
    ref = _table(data.get("reference", {}), "reference")
    _check_keys(ref, ("pitch", "yaw"), "reference.")
    kw["reference_pitch"] = _parse_reference(ref.get("pitch", {}), "reference.pitch")
    kw["reference_yaw"] = _parse_reference(ref.get("yaw", {}), "reference.yaw")
    folder = None if folder is None else Path(folder)
    kw["controller"] = _parse_controller(data.get("controller", {}), folder)
    kw["sensor"] = _parse_sensor(data.get("sensor", {}))
    scenario = Scenario(**kw)

    ratio = scenario.sample_time_s / scenario.step_s
    if not 1 <= ratio <= MAX_COUNT or abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ScenarioError(
            f"sample_time_s must be a whole multiple of step_s "
            f"(got {scenario.sample_time_s:g} / {scenario.step_s:g} = {ratio:g})"
        )
    ctrl = scenario.controller
    if ctrl.pitch == "aibs" and not (
        ctrl.adaptation.mass_min_kg <= ctrl.model_mass_kg <= ctrl.adaptation.mass_max_kg
    ):
        raise ScenarioError(
            "controller.model_mass_kg must lie within [mass_min_kg, mass_max_kg] of "
            f"controller.adaptation for aibs (got {ctrl.model_mass_kg:g})"
        )
    belief = scenario.controller_model
    det = belief.K_pp_Nm_V * belief.K_yy_Nm_V - belief.K_py_Nm_V * belief.K_yp_Nm_V
    backstepping = ("ibs", "aibs")
    if (
        ctrl.pitch in backstepping
        and ctrl.yaw in backstepping
        and not abs(det) > 1e-12 * (belief.K_pp_Nm_V * belief.K_yy_Nm_V)
    ):
        raise ScenarioError(
            "controller: the thrust matrix [[K_pp, K_py], [K_yp, K_yy]] of the controller's "
            "model is singular, so backstepping on both axes cannot solve its voltages"
        )
    samples = scenario.duration_s / scenario.sample_time_s
    if samples > MAX_SAMPLES:
        raise ScenarioError(
            f"duration_s / sample_time_s must be at most {MAX_SAMPLES:.0e} samples (got "
            f"{samples:.3g}): a run keeps its whole trajectory in memory, about 1 kB a sample"
        )
    steps = samples * scenario.substeps
    if steps > MAX_PLANT_STEPS:
        raise ScenarioError(
            f"duration_s / step_s must be at most {MAX_PLANT_STEPS:.0e} RK4 steps per run "
            f"(got {steps:.3g}; 1e9 steps take about 75 s of one core)"
        )
    if scenario.n_samples < 1:
        raise ScenarioError(
            f"duration_s must be at least one sample_time_s (got {scenario.duration_s:g})"
        )
    return scenario


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, raising :class:`ScenarioError` for a missing or malformed file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot be read ({exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: malformed TOML ({exc})") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file, or a shipped scenario by name.

    Parameters
    ----------
    path : str or Path
        A ``.toml`` file, or the name of a shipped scenario (``heli2dof scenarios``).

    Raises
    ------
    ScenarioError
        For a missing or malformed file, or any invalid value (the message names the key).
    """
    from heli2dof.experiments import resolve_scenario_path

    given = Path(path)
    path = resolve_scenario_path(path)
    if not path.exists() and given.suffix == "" and len(given.parts) == 1:
        raise ScenarioError(
            f"{given}: no such file or shipped scenario ('heli2dof scenarios' lists them)"
        )
    return parse_scenario(read_toml(path), name=path.stem, folder=path.resolve().parent)

"""What the paper's Section V shows, as data: its figures, the shipped scenario of
each controller in them, and the errata of its printed equations.

A comparison figure (AIBS against LQR) is two runs, one shipped scenario file per
controller; :data:`PAPER_FIGURES` lists them per figure.
"""

from __future__ import annotations

from dataclasses import dataclass

from heli2dof.controllers.laws import axis_laws
from heli2dof.scenario import ControllerSpec, ReferenceSpec, Scenario


@dataclass(frozen=True)
class PaperFigure:
    """One figure of the paper and the shipped scenarios that reproduce it.

    Attributes
    ----------
    number : int
        The figure's number in the paper.
    caption : str
        The paper's caption.
    runs : tuple of str
        Shipped scenario names, one per controller drawn.
    note : str
        How the reproduction reads the experiment where the paper is silent (the
        scenario's numbers are described by :func:`describe_scenario`).
    paper_says : str
        What the paper's text says the figure shows (quoted).
    """

    number: int
    caption: str
    runs: tuple[str, ...]
    note: str
    paper_says: str

    @property
    def key(self) -> str:
        """File stem of the figure, e.g. ``fig09``."""
        return f"fig{self.number:02d}"


_IBS = "IBS on both axes at the nominal mass (the mass changes in Figs. 9-11)."
_IBS_SAYS = (
    "\u201cThe tracking performance of non-adaptive backstepping with integral control is "
    "shown in Fig. 6 to 8.\u201d"
)
_STEP = "The true mass changes during the run; both controllers believe 1.3872 kg at first."
_STEP_SAYS = (
    "\u201cTracking performance comparison of the proposed adaptive controller and LQR "
    "controller with different reference signals [...] mass value changes from 1.3872 (kg) "
    "to 2.5 (kg).\u201d"
)
_RIG = (
    "A hardware experiment in the paper, simulated here with the encoder measurement "
    "model; the reference (a level hold) is chosen."
)
_PUSH_SAYS = (
    "\u201cExternal disturbance gave by applying small force on the front propeller using "
    "hands.\u201d"
)
_PEN_SAYS = (
    "\u201cThus it is seen that the adaptive integral backstepping controller is effective "
    "under mass uncertainties compared to existing LQR controller.\u201d"
)

PAPER_FIGURES: tuple[PaperFigure, ...] = (
    PaperFigure(
        6,
        "Integral Backstepping Controller with Square Wave Reference.",
        ("fig06_ibs_square",),
        _IBS,
        _IBS_SAYS,
    ),
    PaperFigure(
        7,
        "Integral Backstepping Controller with Sawtooth Wave Reference.",
        ("fig07_ibs_sawtooth",),
        _IBS,
        _IBS_SAYS,
    ),
    PaperFigure(
        8,
        "Integral Backstepping Controller with Sine Wave Reference.",
        ("fig08_ibs_sine",),
        _IBS,
        _IBS_SAYS,
    ),
    PaperFigure(
        9,
        "Adaptive Integral Backstepping Controller And LQR with Square Wave Reference.",
        ("fig09_aibs_square", "fig09_lqr_square"),
        _STEP,
        _STEP_SAYS,
    ),
    PaperFigure(
        10,
        "Adaptive Integral Backstepping Controller And LQR with Sawtooth Wave Reference.",
        ("fig10_aibs_sawtooth", "fig10_lqr_sawtooth"),
        _STEP,
        _STEP_SAYS,
    ),
    PaperFigure(
        11,
        "Adaptive Integral Backstepping Controller And LQR with Sine Wave Reference.",
        ("fig11_aibs_sine", "fig11_lqr_sine"),
        _STEP,
        _STEP_SAYS,
    ),
    PaperFigure(
        12,
        "Adaptive Integral Backstepping And LQR Controller With Parameter Uncertainties (Mass).",
        ("fig12_aibs_mass", "fig12_lqr_mass"),
        "Chosen reading of the caption: the helicopter weighs 2.5 kg from the start while "
        "both controllers believe 1.3872 kg.",
        "\u201cWe can see that LQR controller cannot give good tracking performance with the "
        "mass changing condition, whereas, proposed adaptive controller gives good tracking "
        "performance.\u201d",
    ),
    PaperFigure(
        13,
        "Performance of Proposed Controller with External Disturbance",
        ("fig13_aibs_push",),
        _RIG,
        _PUSH_SAYS,
    ),
    PaperFigure(
        14,
        "Performance of LQR Controller with External Disturbance",
        ("fig14_lqr_push",),
        _RIG,
        _PUSH_SAYS,
    ),
    PaperFigure(
        15,
        "Performance of Proposed Controller with mass uncertainties",
        ("fig15_aibs_pen",),
        _RIG,
        _PEN_SAYS,
    ),
    PaperFigure(
        16,
        "Performance of LQR Controller with mass uncertainties",
        ("fig16_lqr_pen",),
        _RIG,
        _PEN_SAYS,
    ),
)
"""The figures of Section V in the paper's order."""


def _reference_text(spec: ReferenceSpec) -> str:
    if spec.shape == "constant":
        return f"constant {spec.offset_deg:g} deg"
    offset = f" about {spec.offset_deg:g} deg" if spec.offset_deg else ""
    return f"{spec.shape} {spec.amplitude_deg:g} deg{offset}, period {spec.period_s:g} s"


def describe_scenario(scenario: Scenario) -> str:
    """The numbers of a run in one sentence (sample time, start, reference, events, sensor)."""
    parts = [
        f"Ts {scenario.sample_time_s * 1e3:g} ms",
        f"start {scenario.initial.pitch_deg:g} deg",
        f"pitch reference {_reference_text(scenario.reference_pitch)}",
        f"{scenario.duration_s:g} s",
        f"true mass {scenario.plant.mass_kg:g} kg",
    ]
    for c in scenario.changes:
        if "mass_kg" in c.values:
            parts.append(f"mass -> {c.values['mass_kg']:g} kg at {c.t_s:g} s")
        if c.added_mass_kg:
            parts.append(
                f"{c.added_mass_kg * 1e3:g} g added {c.added_mass_arm_m:g} m from the pivot "
                f"at {c.t_s:g} s"
            )
    for d in scenario.disturbances:
        parts.append(
            f"push {d.pitch_torque_Nm:g} N m (pitch), {d.yaw_torque_Nm:g} N m (yaw) for "
            f"{d.duration_s:g} s at {d.t_s:g} s"
        )
    if scenario.sensor.model == "encoder":
        s = scenario.sensor
        parts.append(
            f"encoders {s.pitch_counts_per_rev}/{s.yaw_counts_per_rev} counts per rev, rates "
            f"by the {s.derivative_cutoff_hz:g} Hz / {s.derivative_damping:g} filtered derivative"
        )
    return "; ".join(parts) + "."


def controller_label(spec: ControllerSpec) -> str:
    """A run's controller as a figure legend says it, e.g. ``AIBS pitch + LQR yaw``."""
    laws = axis_laws()
    if spec.pitch == spec.yaw:
        return f"{laws[spec.pitch].label} both axes"
    return f"{laws[spec.pitch].label} pitch + {laws[spec.yaw].label} yaw"


@dataclass(frozen=True)
class Erratum:
    """One misprint of the paper and the tests that verify the project's correction."""

    number: int
    printed: str
    correct: str
    verified_by: tuple[str, ...]


ERRATA: tuple[Erratum, ...] = (
    Erratum(
        1,
        "Kinetic energy (2) and Lagrangian (4): yaw rotor term 1/2 J_eq,p psi'^2.",
        "1/2 J_eq,y psi'^2.",
        (
            "tests/test_model.py::test_kinetic_energy_has_yaw_inertia_with_cos_squared",
            "tests/test_model.py::test_state_derivative_matches_lagrangian",
        ),
    ),
    Erratum(
        2,
        "State equation of x4: denominator J_eq,p + m l^2 cos^2 x1.",
        "J_eq,y + m l^2 cos^2 x1.",
        (
            "tests/test_model.py::test_kinetic_energy_has_yaw_inertia_with_cos_squared",
            "tests/test_model.py::test_state_derivative_matches_lagrangian",
        ),
    ),
    Erratum(
        3,
        "Yaw Coriolis term printed with a minus sign.",
        "(J_eq,y + m l^2 cos^2 theta) psi'' = ... - B_y psi' "
        "+ 2 m l^2 sin(theta) cos(theta) theta' psi'.",
        (
            "tests/test_model.py::test_yaw_coriolis_sign_is_positive",
            "tests/test_model.py::test_state_derivative_matches_lagrangian",
        ),
    ),
    Erratum(
        4,
        "Control law (16): yaw inertia J_eq,y + m l^2 cos x1 and x''_2d,psi.",
        "J_eq,y + m l^2 cos^2 x1 and the yaw reference's second derivative x''_1d,psi.",
        (
            "tests/test_controllers.py::test_backstepping_gives_the_designed_error_dynamics",
            "tests/test_controllers.py::test_printed_yaw_law_misses_the_designed_error_dynamics",
        ),
    ),
    Erratum(
        5,
        "Section V calls the integral gain chi = 3.5.",
        "chi is the integral state; the gain is lambda = 3.5 "
        "(scenario key controller.backstepping.lambda).",
        ("tests/test_experiments.py::test_integral_gain_is_lambda_not_chi",),
    ),
    Erratum(
        6,
        "Adaptive law (21): m_hat' = -gamma e2 Phi (and the sign of the mass term in (19)).",
        "m_hat' = +gamma e2 Phi, which makes V' = -c1 e1^2 - c2 e2^2 for (20); "
        "the printed sign drives the estimate the wrong way.",
        (
            "tests/test_controllers.py::test_mass_error_enters_with_the_corrected_sign",
            "tests/test_controllers.py::test_lyapunov_derivative_symbolically",
            "tests/test_controllers.py::test_heavier_mass_droops_the_nose_and_the_estimate_grows",
            "tests/test_controllers.py::test_lyapunov_function_grows_with_the_printed_law",
            "tests/test_paper.py::test_printed_law_does_not_identify_the_mass",
        ),
    ),
)
"""The errata of ``shared/reference/errata.md`` and where each is verified."""


@dataclass(frozen=True)
class Comparison:
    """AIBS against LQR in one experiment: the claim's unit of evidence."""

    label: str
    aibs_run: str
    lqr_run: str


COMPARISONS: tuple[Comparison, ...] = (
    Comparison("Fig. 9, square, mass step", "fig09_aibs_square", "fig09_lqr_square"),
    Comparison("Fig. 10, sawtooth, mass step", "fig10_aibs_sawtooth", "fig10_lqr_sawtooth"),
    Comparison("Fig. 11, sine, mass step", "fig11_aibs_sine", "fig11_lqr_sine"),
    Comparison("Fig. 12, square, 2.5 kg throughout", "fig12_aibs_mass", "fig12_lqr_mass"),
    Comparison("Figs. 13/14, push (encoder)", "fig13_aibs_push", "fig14_lqr_push"),
    Comparison("Figs. 15/16, marker pen (encoder)", "fig15_aibs_pen", "fig16_lqr_pen"),
)
"""Every AIBS-against-LQR pair of Section V."""

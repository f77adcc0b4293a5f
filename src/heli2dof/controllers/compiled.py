"""Compiled controllers: a law written as two numba functions that run inside the loop.

A controller class whose objects have a method ``compiled_law()`` (instead of, or
besides, ``step``) returns a :class:`CompiledLaw`: two functions compiled with
:func:`law_step` and :func:`law_applied` and the law's own parameter, state and
signal arrays. The engine passes them into the compiled closed loop
(:func:`heli2dof.engine.kernel.run_law_samples`) as first-class functions, so a
sample costs no Python call at all. ``reset(context)`` is called first, as for any
controller; ``compiled_law()`` after it.

The two functions, in numba's nopython subset::

    @law_step
    def step(t_s, y, ref, params, state, signals):
        # t_s: float (s); y: tuple (pitch, pitch_rate, yaw, yaw_rate) (rad, rad/s);
        # ref: float64[2, 3] pitch and yaw (r, r', r''); params, state: float64[:]
        # (state may be updated); signals: float64[len(signal_names)] to fill.
        return v_pitch_V, v_yaw_V          # before the amplifier limits

    @law_applied
    def applied(v_pitch_V, v_yaw_V, clipped_pitch, clipped_yaw, params, state):
        ...                                # the clipped, held voltages (anti-windup)

A ``signals`` entry named ``mass_hat_kg`` fills the standard ``mass_hat_kg`` column;
the others become ``ctrl_<name>`` columns. A non-finite voltage stops the run with a
:class:`~heli2dof.controllers.interface.ControllerError`. See ``docs/controllers.md``
for a complete example.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import types

from heli2dof.controllers.interface import ControllerError
from heli2dof.jit import compiled

_F8 = types.float64
_VECTOR = types.Array(_F8, 1, "C")

STEP_SIGNATURE = types.UniTuple(_F8, 2)(
    _F8, types.UniTuple(_F8, 4), types.Array(_F8, 2, "C"), _VECTOR, _VECTOR, _VECTOR
)
"""``step(t_s, y, ref, params, state, signals) -> (v_pitch_V, v_yaw_V)``."""

APPLIED_SIGNATURE = types.none(_F8, _F8, types.boolean, types.boolean, _VECTOR, _VECTOR)
"""``applied(v_pitch_V, v_yaw_V, clipped_pitch, clipped_yaw, params, state)``."""


def law_step(fn: Any) -> Any:
    """Compile ``fn`` as a law's step (:data:`STEP_SIGNATURE`), cached on disk."""
    return compiled(signature=STEP_SIGNATURE)(fn)


def law_applied(fn: Any) -> Any:
    """Compile ``fn`` as a law's applied (:data:`APPLIED_SIGNATURE`), cached on disk."""
    return compiled(signature=APPLIED_SIGNATURE)(fn)


@law_applied
def nothing_applied(v_pitch_V, v_yaw_V, clipped_pitch, clipped_yaw, params, state):  # noqa: ARG001
    """An ``applied`` that does nothing (for a law without anti-windup)."""


@dataclass(frozen=True)
class CompiledLaw:
    """A compiled controller's functions and arrays (see the module docstring).

    Attributes
    ----------
    step, applied
        Functions compiled with :func:`law_step` and :func:`law_applied`.
    params : ndarray of float64
        Read-only by convention: gains and settings.
    state : ndarray of float64
        The law's internal state at the start of the run (the loop works on a copy).
    signal_names : tuple of str
        Names of the entries of ``signals`` that ``step`` fills.
    """

    step: Any
    params: np.ndarray
    state: np.ndarray = field(default_factory=lambda: np.zeros(0))
    applied: Any = nothing_applied
    signal_names: tuple[str, ...] = ()

    def checked(self, label: str) -> CompiledLaw:
        """This law with its arrays as the loop needs them, or a ControllerError."""
        for name, fn, sig in (
            ("step", self.step, STEP_SIGNATURE),
            ("applied", self.applied, APPLIED_SIGNATURE),
        ):
            if sig.args not in getattr(fn, "signatures", ()):
                deco = "law_step" if name == "step" else "law_applied"
                raise ControllerError(
                    f"controller {label}: compiled_law().{name} must be compiled with "
                    f"heli2dof.controllers.compiled.{deco}"
                )
        return CompiledLaw(
            step=self.step,
            applied=self.applied,
            params=np.ascontiguousarray(self.params, dtype=np.float64).reshape(-1),
            state=np.array(self.state, dtype=np.float64).reshape(-1),
            signal_names=tuple(str(s) for s in self.signal_names),
        )

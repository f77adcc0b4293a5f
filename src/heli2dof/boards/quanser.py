"""The rig through Quanser's HIL API (``quanser://q2_usb/0``, ``quanser://q8_usb/0``).

**Not run on a rig by this project**: it follows Quanser's documentation of the
Python ``quanser.hardware`` module and is tested against a stand-in that records
the calls (``tests/test_boards_quanser.py``). Check signs, channels and gains on
your rig at low voltage first (``docs/realtime.md``).

``quanser.hardware`` ships with the Quanser SDK / QUARC, not on PyPI; it is
imported only when this board is opened.

Channels and conventions (the 2-DOF Helicopter's usual wiring; change
:data:`ANALOG_CHANNELS` / :data:`ENCODER_CHANNELS` if yours differs):

==================  =======  ==============================================
signal              channel  convention
==================  =======  ==============================================
pitch motor         AO 0     V at the motor = ``pitch_gain`` x V at the DAC
yaw motor           AO 1     V at the motor = ``yaw_gain`` x V at the DAC
pitch encoder       ENC 0    ``pitch_sign`` x counts, > 0 nose up
yaw encoder         ENC 1    ``yaw_sign`` x counts, > 0 clockwise from above
==================  =======  ==============================================

The DAC range is ±:data:`DAC_LIMIT_V`; the voltage asked for at the motor is
divided by the amplifier gain and clipped to it. The default gains, 5 (pitch) and
3 (yaw), are those of Quanser's lab setup (UPM-24-05 and UPM-15-03 amplifiers with
cable gains 5 and 3): if your amplifier's gain is lower, the motors get *less* than
asked for, never more. Set them in the URL, e.g.
``quanser://q2_usb/0?pitch_gain=3&yaw_gain=3``.

Sequence. :meth:`QuanserBoard.open`: open the card, zero the encoders
(``set_encoder_counts``), write 0 V, set the analog outputs' watchdog expiration
state to 0 V and start the watchdog with the runner's timeout (where the card
allows: a card that refuses gets a one-line warning and runs on the software
interlocks alone), then create and start an encoder reader task on the hardware
clock at the sample rate. Each timed read is ``task_read_encoder`` (one sample)
followed by ``watchdog_reload``. :meth:`QuanserBoard.close`: 0 V, stop and delete
the task, stop and clear the watchdog, close the card; every step is attempted even
if an earlier one fails.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType
from typing import Any

import numpy as np

from heli2dof.boards.base import BoardError, BoardUnavailable

CARD_TYPES = ("q2_usb", "q8_usb")
"""Quanser cards this board accepts."""

ANALOG_CHANNELS = (0, 1)
"""Analog outputs of the pitch and the yaw motor amplifier."""

ENCODER_CHANNELS = (0, 1)
"""Encoder inputs of the pitch and the yaw axis."""

DAC_LIMIT_V = 10.0
"""The analog outputs' range (±V)."""

TASK_BUFFER_S = 0.1
"""Length of the encoder task's buffer (s of samples): rides out short stalls."""

HOW_TO_GET = (
    "the Quanser board needs Quanser's Python module quanser.hardware, which is not on PyPI: "
    "install the Quanser SDK (or QUARC) and its Python packages, as Quanser documents"
)


def _hardware() -> ModuleType:
    try:
        return importlib.import_module("quanser.hardware")
    except ImportError:
        raise BoardUnavailable(HOW_TO_GET) from None


class QuanserBoard:
    """A Quanser Q2-USB or Q8-USB driving the helicopter (see the module docstring).

    Parameters
    ----------
    card_type : str
        One of :data:`CARD_TYPES`.
    identifier : str
        The card's identifier, usually ``"0"``.
    watchdog_s : float
        Expiry time of the card's watchdog (s); reloaded every sample.
    pitch_gain, yaw_gain : float
        Amplifier gains: V at the motor per V at the DAC.
    pitch_sign, yaw_sign : int
        +1 or -1: the sign of the counts that matches the package's conventions.
    """

    def __init__(
        self,
        card_type: str,
        identifier: str = "0",
        watchdog_s: float = 0.1,
        pitch_gain: float = 5.0,
        yaw_gain: float = 3.0,
        pitch_sign: int = 1,
        yaw_sign: int = 1,
    ) -> None:
        if card_type not in CARD_TYPES:
            raise ValueError(
                f"card type must be one of {', '.join(CARD_TYPES)} (got {card_type!r})"
            )
        for name, gain in (("pitch_gain", pitch_gain), ("yaw_gain", yaw_gain)):
            if not gain > 0:
                raise ValueError(f"{name} must be positive (got {gain:g})")
        for name, sign in (("pitch_sign", pitch_sign), ("yaw_sign", yaw_sign)):
            if sign not in (1, -1):
                raise ValueError(f"{name} must be 1 or -1 (got {sign:g})")
        self.card_type, self.identifier = card_type, identifier
        self.url = f"quanser://{card_type}/{identifier}"
        self.watchdog_s = watchdog_s
        self.gains = np.array([pitch_gain, yaw_gain])
        self.signs = np.array([pitch_sign, yaw_sign], dtype=np.int64)
        self._hw: ModuleType | None = None
        self._card: Any = None
        self._task: Any = None
        self._watchdog = False
        self.armed_watchdog_s: float | None = None
        self._ao = np.array(ANALOG_CHANNELS, dtype=np.uint32)
        self._enc = np.array(ENCODER_CHANNELS, dtype=np.uint32)
        self._counts = np.zeros(2, dtype=np.int32)
        self._dac = np.zeros(2, dtype=np.float64)

    def _fail(self, what: str, exc: Exception) -> BoardError:
        message = exc.get_error_message() if hasattr(exc, "get_error_message") else str(exc)
        return BoardError(f"{self.url}: {what} failed ({message})")

    def open(self, sample_time_s: float) -> None:
        """Open the card, zero the encoders, write 0 V, arm the watchdog, start the clock."""
        hw = self._hw = _hardware()
        try:
            self._card = hw.HIL(self.card_type, self.identifier)
        except hw.HILError as exc:
            raise self._fail("opening the card", exc) from None
        try:
            self._card.set_encoder_counts(self._enc, len(self._enc), np.zeros(2, dtype=np.int32))
            self._card.write_analog(self._ao, len(self._ao), np.zeros(2))
            self._arm_watchdog(hw)
            frequency = 1.0 / sample_time_s
            buffer = max(2, round(TASK_BUFFER_S * frequency))
            self._task = self._card.task_create_encoder_reader(buffer, self._enc, len(self._enc))
            self._card.task_start(self._task, hw.Clock.HARDWARE_CLOCK_0, frequency, hw.HIL.INFINITE)
        except hw.HILError as exc:
            self.close()
            raise self._fail("setting up the card", exc) from None

    def _arm_watchdog(self, hw: ModuleType) -> None:
        try:
            self._card.watchdog_set_analog_expiration_state(self._ao, len(self._ao), np.zeros(2))
            self._card.watchdog_start(self.watchdog_s)
        except hw.HILError as exc:
            print(
                f"warning: {self.url}: no 0 V watchdog on this card "
                f"({exc.get_error_message()}); relying on the software interlocks",
                file=sys.stderr,
            )
            return
        self._watchdog = True
        self.armed_watchdog_s = self.watchdog_s

    def _scaled(self) -> tuple[int, int]:
        return int(self.signs[0] * self._counts[0]), int(self.signs[1] * self._counts[1])

    def read_encoders(self) -> tuple[int, int]:
        """Encoder counts now (``read_encoder``)."""
        try:
            self._card.read_encoder(self._enc, len(self._enc), self._counts)
        except self._hw.HILError as exc:
            raise self._fail("read_encoder", exc) from None
        return self._scaled()

    def read_next_sample(self) -> tuple[int, int]:
        """Block for the next sample of the hardware clock, then reload the watchdog."""
        try:
            self._card.task_read_encoder(self._task, 1, self._counts)
            if self._watchdog and self._card.watchdog_reload() is False:
                raise BoardError(f"{self.url}: the card's watchdog expired (outputs at 0 V)")
        except self._hw.HILError as exc:
            raise self._fail("task_read_encoder", exc) from None
        return self._scaled()

    def write_voltages(self, v_pitch: float, v_yaw: float) -> None:
        """Write ``V / gain`` to the DACs, clipped to ±:data:`DAC_LIMIT_V`."""
        self._dac[:] = np.clip(np.array([v_pitch, v_yaw]) / self.gains, -DAC_LIMIT_V, DAC_LIMIT_V)
        try:
            self._card.write_analog(self._ao, len(self._ao), self._dac)
        except self._hw.HILError as exc:
            raise self._fail("write_analog", exc) from None

    def close(self) -> None:
        """0 V, stop and delete the task, stop and clear the watchdog, close the card."""
        if self._card is None:
            return
        card, hw, errors = self._card, self._hw, []
        steps = [("write_analog 0 V", lambda: card.write_analog(self._ao, 2, np.zeros(2)))]
        if self._task is not None:
            steps += [
                ("task_stop", lambda: card.task_stop(self._task)),
                ("task_delete", lambda: card.task_delete(self._task)),
            ]
        if self._watchdog:
            steps += [
                ("watchdog_stop", card.watchdog_stop),
                ("watchdog_clear", card.watchdog_clear),
            ]
        steps += [("close", card.close)]
        for what, call in steps:
            try:
                call()
            except hw.HILError as exc:
                errors.append(f"{what}: {exc.get_error_message()}")
        self._card = self._task = None
        self._watchdog = False
        if errors:
            raise BoardError(f"{self.url}: closing: {'; '.join(errors)}")

"""System identification: fit the model's ``[plant]`` parameters to a rig's logs.

:func:`identify` fits chosen parameters of the package's own equations of motion to
one or more logs by multiple shooting (:mod:`.fit`), with standard errors,
intervals and identifiability warnings; :mod:`.logs` reads and checks the logs,
:mod:`.report` writes the outputs, :mod:`.excite` designs an excitation experiment.
"""

from heli2dof.identify.fit import Identification, Settings, identify
from heli2dof.identify.logs import Log, LogError, check_log, log_of, read_log

__all__ = [
    "Identification",
    "Log",
    "LogError",
    "Settings",
    "check_log",
    "identify",
    "log_of",
    "read_log",
]

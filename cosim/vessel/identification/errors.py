"""The identification's error, below both experiments (the short one hands over to the long one,
which raises it too)."""
from __future__ import annotations

from cosim.core.errors import CosimError

__all__ = ["IdentificationError"]


class IdentificationError(CosimError):
    """An identification that cannot give a model: a DOF that does not respond, a diverging
    experiment, a fit without information. The message names the DOF, amplitude and time."""

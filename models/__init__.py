"""Pure gear physics: geometry, the 6-DOF lumped-parameter model, the tooth-contact model.

Layering: this package imports only numpy, scipy and numba. It does no I/O and prints nothing.
All quantities are SI (m, kg, s, N, rad); helpers that take or return other units say so in
their names (``speed_rpm``, ``*_deg``).
"""

from models.errors import ModelError, ParameterError
from models.geometry import GearPair, Material, OperatingPoint

__all__ = ["GearPair", "Material", "ModelError", "OperatingPoint", "ParameterError"]

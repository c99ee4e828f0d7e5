"""The input layer: every file flexdesign reads (descriptions, simulations, studies, comparisons),
declared once (:mod:`.schema`), read into plain dataclasses in SI units.

``flexdesign.inputs.load`` / ``parse`` read a part or stage description (:mod:`.description`);
:mod:`.simulation` and :mod:`.study` the other file types.
"""

from .description import (DOF_NAMES, AnalysisSpec, FixSpec, LoadSpec, MeshSettings, PartSpec, PortSpec, ProbeSpec,
                          ReferenceSpec, SensorSpec, SpringSpec, load, parse)
from .files import read_description, read_toml

__all__ = ["DOF_NAMES", "AnalysisSpec", "FixSpec", "LoadSpec", "MeshSettings", "PartSpec", "PortSpec", "ProbeSpec",
           "ReferenceSpec", "SensorSpec", "SpringSpec", "load", "parse", "read_description", "read_toml"]

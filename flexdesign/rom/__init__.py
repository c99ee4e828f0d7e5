"""Reduced-order models: :func:`build_rom` from a description, :func:`load` a saved one."""

from .build import build_rom
from .model import ReducedModel, load

__all__ = ["ReducedModel", "build_rom", "load"]

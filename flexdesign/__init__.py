"""flexdesign: finite-element design and analysis of flexure-based precision positioning stages."""

__version__ = "0.1.0"

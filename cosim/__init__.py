"""cosim: robust input shapers for flexible machines modelled as FMUs (Kumar & Singh, 2010)."""

__version__ = "0.1.0"

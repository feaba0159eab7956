"""GNSS single point positioning from pseudoranges, plain and robust (thesis ch. 2 applied to
the urban-canyon multipath problem)."""

from tmmkit.gnss.spp import SPPResult, epochs_from_pseudoranges, single_point_positioning

__all__ = ["SPPResult", "epochs_from_pseudoranges", "single_point_positioning"]

"""The image pipeline (thesis 4.4): frames of a video or an image folder with time stamps and
GNSS positions, selection for an overlap, undistortion and exclusion masks, tie points between
consecutive kept frames, their relative orientation through the cleaning of
:mod:`tmmkit.photo.cleaning`, chained into a sequence, and the triplet loop-closure check.

Layer: uses photo, robust, adjustment, frames, io and parallel; never fusion, report or cli.
"""

from tmmkit.imagery.sequence import SequenceResult, run_sequence

__all__ = ["SequenceResult", "run_sequence"]

"""Tasks whose goal, once uncovered, a reader still cannot name in the images a method is given today.

The visibility test (``zsip.tasks.visibility``) asks an object goal to span
``MIN_SPAN_PX`` pixels and a text goal to be read by an OCR model in an image
the model gets (the wrist image, its zoomed view, or cam2). Where no image
of today passes, the episode cannot end with an answer, for the oracle and
the expert alike: those cases are expected to fail (strict: a fix makes them
pass and turns the mark into an error, so it is taken off).
"""

from __future__ import annotations

import pytest

NOT_LEGIBLE_TODAY = {
    "task8": "the strawberry spans ~38 px (< MIN_SPAN_PX = 60) in the wrist image from the observe pose, and no "
             "zoomed view follows a camera move (the loop zooms only where a push, grasp or lift uncovered)",
}


def tasks(tids) -> list:
    """``tids`` for ``pytest.mark.parametrize``, the ones in :data:`NOT_LEGIBLE_TODAY` marked as expected to fail."""
    return [pytest.param(t, marks=pytest.mark.xfail(strict=True, reason=NOT_LEGIBLE_TODAY[t]))
            if t in NOT_LEGIBLE_TODAY else t for t in tids]

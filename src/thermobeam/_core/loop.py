"""The loops a scenario runs, by one name each (the paper's Secs. II, III and V).

:class:`Loop` is a string enumeration, so ``Loop.STATE_FEEDBACK == "state-feedback"``: every
function that takes a loop takes either, and a loop written to a file is its string.
"""

from __future__ import annotations

from enum import StrEnum


class Loop(StrEnum):
    """The loop a scenario runs.

    ``OPEN``: the plant alone, U = 0 (Sec. II); ``STATE_FEEDBACK``: the backstepping law of
    Sec. III on the true state; ``OUTPUT_FEEDBACK``: the law on the observer's estimate
    (Secs. IV and V).
    """

    OPEN = "open"
    STATE_FEEDBACK = "state-feedback"
    OUTPUT_FEEDBACK = "output-feedback"


#: Every loop's name, in the order of :class:`Loop`.
LOOPS: tuple[str, ...] = tuple(loop.value for loop in Loop)
#: The loops with a designed law (the closed loops).
CLOSED_LOOPS: tuple[str, ...] = (Loop.STATE_FEEDBACK.value, Loop.OUTPUT_FEEDBACK.value)

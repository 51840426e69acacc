"""Status codes of one law evaluation or one controller tick.

The C runtime mirrors these values 1:1 (``runtime/uqh_empc.h``); a test checks the header.
Larger values are worse: a tick reports the worst status of its loops.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Status", "worst"]


class Status(IntEnum):
    """Outcome of evaluating a first-move law (and of a controller tick).

    Attributes
    ----------
    OK
        The parameter was inside the box; the law was evaluated.
    CLIPPED
        At least one parameter component was clipped to the box (D-22); the law was
        evaluated at the clipped parameter.
    OUTSIDE_BOX
        The parameter was outside the box and not clipped: the evaluation was refused.
    NON_FINITE
        A non-finite input (parameter or measurement): nothing was evaluated.
    BAD_TABLE
        The law could not be evaluated (a corrupt table, no region found, or a failed
        online solve).
    UNCERTIFIED
        An active-set table found no candidate that the KKT conditions certify at the
        parameter (the build proves this cannot happen in the box): no move.
    """

    OK = 0
    CLIPPED = 1
    OUTSIDE_BOX = 2
    NON_FINITE = 3
    BAD_TABLE = 4
    UNCERTIFIED = 5

    @property
    def usable(self) -> bool:
        """Whether a first move came with this status (``OK`` or ``CLIPPED``)."""
        return self in (Status.OK, Status.CLIPPED)


def worst(*statuses: Status) -> Status:
    """The worst (largest) of ``statuses``; ``Status.OK`` when there is none."""
    return Status(max((int(s) for s in statuses), default=int(Status.OK)))

"""Twin of :mod:`pipeline.events`: the initial contacts, fixed with the structure.

A contact is a sample index, piecewise constant in every fitted value: a soft surrogate
would carry no useful derivative. So the twin does not detect contacts; it keeps those
that the runtime's detector (:func:`pipeline.events.initial_contacts`, run by
:func:`calib.layout.build_leg` through :func:`pipeline.process.process_leg`) finds at the
values the structure is built at, in a fixed number of slots so that legs stack. A change
of rate moves their times (``index / fs``, :func:`calib.strides.extract_strides`); a fit
that moves the values far enough to change them rebuilds the structure
(:mod:`calib.calibrate`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pipeline.errors import FitError

__all__ = ["ContactSlots", "contact_slots"]


class ContactSlots(NamedTuple):
    """A leg's initial contacts in ``K`` slots."""

    contacts: np.ndarray
    """``(K,)`` int64 sample indices, increasing, padded with 0."""
    stride_mask: np.ndarray
    """``(K-1,)`` bool: stride ``k`` from contact ``k`` to ``k + 1`` exists."""


def contact_slots(contacts: np.ndarray, n_slots: int | None = None) -> ContactSlots:
    """The runtime's contacts ``(k,)`` in ``n_slots`` slots (default ``k``).

    Raises
    ------
    FitError
        When the contacts do not fit in the slots (the runtime finds more contacts at
        these values than at those the slots were sized for).
    """
    ic = np.asarray(contacts, dtype=np.int64)
    K = ic.size if n_slots is None else n_slots
    if K < ic.size:
        raise FitError(
            f"{ic.size} contacts do not fit in {K} slots: the runtime finds more initial"
            " contacts at these values than the slots were sized for"
        )
    slots = np.zeros(K, dtype=np.int64)
    slots[: ic.size] = ic
    filled = np.arange(K) < ic.size
    return ContactSlots(slots, filled[1:] & filled[:-1])

"""IMU contacts paired with mocap events, on arrays alone.

What :func:`pipeline.agreement.match.match_leg` does once the IMU's contacts are on the
mocap clock and the mocap's events are found (:mod:`pipeline.agreement.mocap_events`):
each contact is paired with the nearest event within a tolerance, one to one, closest
pairs first (:func:`match_contacts`); a stride whose two contacts pair with successive
events of one run of mocap frames gets the mocap's duration between them
(:func:`match_strides`). Plain ``numpy`` arrays in and out, no trial and no runtime
result, so that a calibration can pair its candidates' contacts directly.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["match_contacts", "contact_index", "StrideEvents", "match_strides", "MATCH_TOLERANCE_S"]

#: An IMU contact and a mocap event within this are the same contact: under half of
#: the shortest plausible stride (0.5 s between contacts of one leg), well above the
#: lag of the end-of-swing event (some 40-70 ms) plus any residual clock error.
MATCH_TOLERANCE_S = 0.2


def match_contacts(a_s: np.ndarray, b_s: np.ndarray, tolerance_s: float) -> np.ndarray:
    """One-to-one nearest matching of times ``a_s`` to times ``b_s``.

    Returns
    -------
    ``(len(a_s),)`` int64: the index into ``b_s`` of each ``a``'s match, ``-1`` for none.
    Pairs are taken closest first, each time used once, none further than
    ``tolerance_s``.
    """
    a = np.asarray(a_s, dtype=np.float64)
    b = np.asarray(b_s, dtype=np.float64)
    out = np.full(a.size, -1, dtype=np.int64)
    if a.size == 0 or b.size == 0:
        return out
    d = np.abs(a[:, None] - b[None, :])
    ia, ib = np.nonzero(d <= tolerance_s)
    order = np.argsort(d[ia, ib], kind="stable")
    used_b = np.zeros(b.size, dtype=bool)
    for k in order:
        i, j = ia[k], ib[k]
        if out[i] < 0 and not used_b[j]:
            out[i] = j
            used_b[j] = True
    return out


def contact_index(contact_i: np.ndarray, i: np.ndarray) -> np.ndarray:
    """Where each sample index ``i`` lies among a leg's contacts.

    Parameters
    ----------
    contact_i:
        ``(c,)`` sample indices of the leg's initial contacts.
    i:
        ``(n,)`` sample indices, e.g. the strides' ``i_start`` or ``i_end``.

    Returns
    -------
    ``(n,)`` int64: the position in ``contact_i`` of each ``i``, ``-1`` where ``i`` is
    not a contact.
    """
    pos = {int(c): k for k, c in enumerate(np.asarray(contact_i, dtype=np.int64))}
    return np.array([pos.get(int(x), -1) for x in np.asarray(i)], dtype=np.int64)


class StrideEvents(NamedTuple):
    """Mocap events matched to one leg's IMU contacts and strides (:func:`match_strides`).

    Attributes
    ----------
    contact_event:
        ``(c,)`` int64: the event matched to each contact (an index into the events),
        ``-1`` for none.
    contact_event_s:
        ``(c,)`` that event's time (s, mocap clock), NaN for none.
    start_event, end_event:
        ``(n,)`` int64: the events matched to each stride's first and second contact,
        ``-1`` for none.
    successive:
        ``(n,)`` bool: both matched, to successive events of one run of frames.
    event_start_s, event_end_s:
        ``(n,)`` those events' times (s, mocap clock), NaN for none.
    mocap_duration_s:
        ``(n,)`` the mocap's stride duration, ``event_end_s - event_start_s`` where
        ``successive``, else NaN.
    """

    contact_event: np.ndarray
    contact_event_s: np.ndarray
    start_event: np.ndarray
    end_event: np.ndarray
    successive: np.ndarray
    event_start_s: np.ndarray
    event_end_s: np.ndarray
    mocap_duration_s: np.ndarray


def match_strides(
    contact_t_s: np.ndarray,
    start_contact: np.ndarray,
    end_contact: np.ndarray,
    event_t_s: np.ndarray,
    event_run: np.ndarray,
    tolerance_s: float = MATCH_TOLERANCE_S,
) -> StrideEvents:
    """Match a leg's IMU contacts to its mocap events, and its strides to mocap strides.

    Arrays only: what :func:`~pipeline.agreement.match.match_leg` does after it has
    mapped the IMU's contacts onto the mocap clock and found the mocap's events, for
    callers that hold neither a trial nor a runtime result (a calibration's candidate
    values).

    Parameters
    ----------
    contact_t_s:
        ``(c,)`` the IMU's initial contacts on the mocap clock (s).
    start_contact, end_contact:
        ``(n,)`` int: each stride's two contacts as positions in ``contact_t_s``, ``-1``
        where a stride's end is not among them (:func:`contact_index`). For strides
        between successive contacts, ``arange(c - 1)`` and ``arange(1, c)``.
    event_t_s:
        ``(e,)`` the mocap's events (s, mocap clock), increasing
        (:attr:`MocapEvents.times_s <pipeline.agreement.mocap_events.MocapEvents>`).
    event_run:
        ``(e,)`` int: the run of valid mocap frames each event lies in
        (:attr:`MocapEvents.run <pipeline.agreement.mocap_events.MocapEvents>`).
    tolerance_s:
        Largest distance between a contact and its event (s).

    Returns
    -------
    StrideEvents
        Contacts are matched one to one, closest pairs first (:func:`match_contacts`); a
        stride has a mocap duration where its two contacts match successive events of
        one run.
    """
    tc = np.asarray(contact_t_s, dtype=np.float64)
    ks = np.asarray(start_contact, dtype=np.int64)
    ke = np.asarray(end_contact, dtype=np.int64)
    et = np.asarray(event_t_s, dtype=np.float64)
    er = np.asarray(event_run)
    n_events = et.size
    m = match_contacts(tc, et, tolerance_s)
    ev = np.where(m >= 0, et[np.maximum(m, 0)] if n_events else np.nan, np.nan)
    es = np.where(ks >= 0, m[np.maximum(ks, 0)] if tc.size else -1, -1)
    ee = np.where(ke >= 0, m[np.maximum(ke, 0)] if tc.size else -1, -1)
    succ = (es >= 0) & (ee == es + 1)
    if n_events:
        succ &= er[np.maximum(es, 0)] == er[np.maximum(ee, 0)]
        ev_s = np.where(es >= 0, et[np.maximum(es, 0)], np.nan)
        ev_e = np.where(ee >= 0, et[np.maximum(ee, 0)], np.nan)
    else:
        ev_s = ev_e = np.full(ks.size, np.nan)
    dur = np.where(succ, ev_e - ev_s, np.nan)
    return StrideEvents(m, ev, es, ee, succ, ev_s, ev_e, dur)

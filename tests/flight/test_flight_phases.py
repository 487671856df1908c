"""flight.phases: the flight's phases, and that an armed flight ends only by making safe or through the pilot."""

from __future__ import annotations

import itertools

import pytest

from flight.phases import NEXT, FlightPhases, IllegalPhaseChangeError, Phase

ORDER = [Phase.VIDEO, Phase.CONNECTING, Phase.WAITING, Phase.ARMING, Phase.TAKING_OFF, Phase.OFFBOARD,
         Phase.AVOIDING]


def _reachable_finals(start: Phase, banned: frozenset[Phase]) -> set[Phase]:
    """Final phases reachable from ``start`` without passing through ``banned``."""
    seen, stack, finals = {start}, [start], set()
    while stack:
        p = stack.pop()
        if p.final:
            finals.add(p)
        for q in NEXT[p] - banned:
            if q not in seen:
                seen.add(q)
                stack.append(q)
    return finals


def test_every_phase_has_an_entry_and_finals_lead_nowhere() -> None:
    assert set(NEXT) == set(Phase)
    assert all(not NEXT[p] for p in Phase if p.final)
    assert all(NEXT[p] for p in Phase if not p.final)


@pytest.mark.parametrize("phase", [p for p in Phase if p.armed and p not in (Phase.MAKING_SAFE, Phase.PILOT)])
def test_an_armed_flight_cannot_end_without_making_safe_or_the_pilot(phase: Phase) -> None:
    assert _reachable_finals(phase, frozenset({Phase.MAKING_SAFE, Phase.PILOT})) == set()
    assert Phase.NOT_FLOWN not in _reachable_finals(phase, frozenset())


@pytest.mark.parametrize("phase", [Phase.VIDEO, Phase.CONNECTING, Phase.WAITING])
def test_before_arming_a_flight_may_just_end(phase: Phase) -> None:
    assert Phase.NOT_FLOWN in NEXT[phase] and not phase.armed


def test_the_design_order_is_the_only_way_forward() -> None:
    for a, b in itertools.pairwise(ORDER):
        assert b in NEXT[a]
    for i, a in enumerate(ORDER):
        assert not (set(ORDER[:i + 1]) & NEXT[a]), f"{a} goes back"


def test_a_flight_that_was_armed_ends_through_making_safe() -> None:
    fp = FlightPhases()
    for i, p in enumerate(ORDER[1:5], 1):
        fp.go(p, float(i))
    change = fp.end(pilot=False, disarmed=True, now=9.0)
    assert change.phase is Phase.LANDED
    assert [c.phase for c in fp.history[-2:]] == [Phase.MAKING_SAFE, Phase.LANDED]


def test_the_pilots_flight_ends_through_the_pilot_phase() -> None:
    fp = FlightPhases()
    for p in ORDER[1:]:
        fp.go(p, 1.0)
    fp.end(pilot=True, disarmed=False, now=2.0)
    assert [c.phase for c in fp.history[-2:]] == [Phase.PILOT, Phase.STILL_ARMED]


def test_an_error_before_arming_is_not_flown() -> None:
    fp = FlightPhases()
    fp.go(Phase.CONNECTING, 1.0)
    assert fp.end(pilot=False, disarmed=True, now=2.0).phase is Phase.NOT_FLOWN


def test_illegal_moves_are_refused() -> None:
    fp = FlightPhases()
    with pytest.raises(IllegalPhaseChangeError, match="'video' cannot go to 'avoiding'"):
        fp.go(Phase.AVOIDING, 1.0)
    for p in ORDER[1:4]:
        fp.go(p, 1.0)
    with pytest.raises(IllegalPhaseChangeError):
        fp.go(Phase.NOT_FLOWN, 2.0)  # armed: it cannot simply end
    assert fp.phase is Phase.ARMING

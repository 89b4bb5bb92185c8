"""GapPiece.has_event_by: the shortcut that skips locating a distant contact never lies."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from servo_backlash.core.pieces import CONTACT, GapPiece

POSITIVE = st.floats(1e-3, 1e3)


@settings(max_examples=400, deadline=None)
@given(direction=st.sampled_from([1, -1]), time_constant=POSITIVE,
       speed=st.floats(0.0, 1e3), terminal=st.floats(-1e3, 1e3),
       distance=st.floats(0.0, 10.0), t0=st.floats(-1e3, 1e3),
       fraction=st.floats(0.0, 3.0))
def test_has_event_by_equals_the_located_event(
        direction: int, time_constant: float, speed: float, terminal: float, distance: float,
        t0: float, fraction: float) -> None:
    def piece() -> GapPiece:
        return GapPiece(t0, 0.0, direction * speed, direction, time_constant=time_constant,
                        terminal_velocity=terminal, contact_distance=distance)

    located = piece().event_time
    scale = located - t0 if math.isfinite(located) and located > t0 else time_constant
    for horizon in (t0 + fraction * scale, located, math.nextafter(located, -math.inf)):
        if not math.isfinite(horizon):
            continue
        assert piece().has_event_by(horizon) == (located <= horizon), (horizon, located)


def test_a_contact_far_ahead_is_not_located_before_it_is_due() -> None:
    piece = GapPiece(0.0, 0.0, 1.0, 1, time_constant=1.0, terminal_velocity=1.0,
                     contact_distance=1.5)
    assert not piece.has_event_by(0.01)
    assert '_located' not in piece.__dict__
    assert piece.has_event_by(10.0) and piece.event_kind == CONTACT
    assert abs(piece.event_time - 1.5) < 1e-15  # unit speed from the start: travel = τ

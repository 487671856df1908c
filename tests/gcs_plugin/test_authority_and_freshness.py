"""Pure logic under the real-PX4 fixes: who holds the vehicle (mode judged with PX4's 1 Hz timing), how
late a frame is by the sender's clock, and the command gate refusing a command from a late frame."""

from __future__ import annotations

import time

import pytest

from flight.actions import VelocityCommand
from flight.authority import Authority, ModeAuthority
from flight.errors import ConfigError
from flight.safety import Decision
from gcs_plugin.frame_clock import TransportDelay
from gcs_plugin.pipeline import CommandGate


def test_a_mode_ack_before_the_heartbeat_is_not_a_mode_change() -> None:
    """A: PX4 ACKs OFFBOARD, but telemetry shows HOLD for up to a second more."""
    a = ModeAuthority(grace_s=1.5)
    a.commanded(10.0, "offboard", {"OFFBOARD"})
    assert a.observe(10.01, "HOLD") is Authority.PENDING
    assert a.observe(10.9, "HOLD") is Authority.PENDING
    assert a.observe(11.0, "OFFBOARD") is Authority.HELD


def test_no_mode_within_the_grace_period_means_refused() -> None:
    a = ModeAuthority(grace_s=1.5)
    a.commanded(0.0, "offboard", {"OFFBOARD"})
    assert a.observe(1.4, "HOLD") is Authority.PENDING
    assert a.observe(1.6, "HOLD") is Authority.REFUSED
    assert "refused" in a.reason


@pytest.mark.parametrize("mode", ["POSCTL", "HOLD", "ALTCTL", "RETURN_TO_LAUNCH", "LAND"])
def test_another_mode_while_held_is_the_pilot_and_final(mode: str) -> None:
    """F: any mode but the plugin's, once held, is someone else's; nothing gives the plugin the vehicle back."""
    a = ModeAuthority()
    a.commanded(0.0, "offboard", {"OFFBOARD"})
    a.observe(0.8, "OFFBOARD")
    assert a.observe(5.0, mode) is Authority.TAKEN
    assert mode in a.reason
    assert a.observe(6.0, "OFFBOARD") is Authority.TAKEN
    a.commanded(7.0, "land", {"LAND"})
    assert a.taken


def test_the_plugins_own_mode_changes_are_not_a_takeover() -> None:
    a = ModeAuthority()
    a.commanded(0.0, "offboard", {"OFFBOARD"})
    a.observe(0.5, "OFFBOARD")
    a.commanded(3.0, "return to launch", {"RETURN_TO_LAUNCH"}, {"LAND"})
    assert a.observe(3.2, "OFFBOARD") is Authority.PENDING  # the old mode until the next heartbeat
    assert a.observe(3.9, "RETURN_TO_LAUNCH") is Authority.HELD
    assert a.observe(20.0, "LAND") is Authority.HELD  # RTL ends in a landing
    assert a.observe(30.0, "HOLD", armed=False) is Authority.HELD  # back to Hold after the disarm
    assert a.observe(31.0, "UNKNOWN") is Authority.HELD


def test_a_take_off_holds_in_hold_and_a_refusal_keeps_the_previous_hold() -> None:
    a = ModeAuthority()
    a.commanded(0.0, "takeoff", {"TAKEOFF"}, {"HOLD"})
    assert a.observe(0.2, "HOLD") is Authority.PENDING  # the mode before the take-off
    assert a.observe(0.9, "TAKEOFF") is Authority.HELD
    assert a.observe(4.0, "HOLD") is Authority.HELD
    a.commanded(5.0, "offboard", {"OFFBOARD"})
    assert a.observe(7.0, "HOLD") is Authority.REFUSED
    assert a.observe(8.0, "POSCTL") is Authority.TAKEN


def test_the_grace_period_covers_px4s_heartbeat() -> None:
    with pytest.raises(ConfigError, match="grace"):
        ModeAuthority(grace_s=0.2)


def test_delay_is_measured_against_the_fastest_frame_whatever_the_clock_offset() -> None:
    """D: the drone's clock is 1000 s off ours; a frame buffered 1.4 s shows 1.4 s of delay."""
    d = TransportDelay(window_s=30.0)
    offset = 1000.0
    delays = [d.update(t - offset, t + 0.02) for t in (0.0, 0.05, 0.1, 0.15)]
    assert max(delays) == pytest.approx(0.0, abs=1e-9)
    assert d.update(0.2 - offset, 1.6) == pytest.approx(1.38, abs=1e-6)
    assert d.update(1.65 - offset, 1.67) == pytest.approx(0.0, abs=1e-9)
    assert d.update(None, 2.0) == 0.0


def test_a_restarted_stream_starts_a_new_window() -> None:
    d = TransportDelay()
    d.update(500.0, 10.0)
    assert d.update(3.0, 10.5) == 0.0  # the sender's clock went back: a new stream, not a -497 s delay


def test_the_gate_refuses_a_command_from_a_late_frame() -> None:
    sent: list[VelocityCommand] = []
    gate = CommandGate(sent.append, max_frame_age_s=0.3)
    gate.set_decision(Decision.FLY)
    fwd = VelocityCommand(1.0, 0.0, 0.0, 0.0)
    now = time.monotonic()
    assert not gate.submit(fwd, frame_time=now - 1.4)
    assert gate.stale_refused == 1
    assert gate.submit(fwd, frame_time=now)
    assert sent == [fwd]


def test_a_late_jpeg_frame_is_judged_by_its_capture_time() -> None:
    """D end to end: real UDP, the JPEG header's capture time. After the video stopped, one frame captured
    1.4 s ago arrives: its age is 1.4 s by capture time, though it arrived just now."""
    import numpy as np

    from gcs_plugin.video import FrameSource
    from sim.stream.jpeg_udp import JpegUdpSender

    url = "jpeg+udp://127.0.0.1:5841"
    rgb = np.full((120, 160, 3), 128, np.uint8)
    with FrameSource(url, open_timeout_s=2.0) as source, JpegUdpSender(url) as sender:
        for _ in range(10):
            sender.send(rgb)
            time.sleep(0.03)
        fresh = source.wait_next(None, 2.0)
        assert fresh.delay_s < 0.05
        time.sleep(0.2)
        sender.send(rgb, capture_time=time.time() - 1.4)
        late = source.wait_next(fresh, 2.0)
        assert late.age() < 0.1, "it did arrive just now"
    assert late.delay_s == pytest.approx(1.4, abs=0.1)
    assert time.monotonic() - late.taken_time > 1.3

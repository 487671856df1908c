"""tests/px4_scenarios.py runs a scenario again on a freshly booted PX4 only when the boot is unusable (not
armable, or the vehicle never left the floor), never for a failure of the plugin's own."""

from __future__ import annotations

from px4_scenarios import boot_fault


def test_a_boot_that_never_lifted_or_armed_is_told_apart() -> None:
    climb = {"error": "PluginError: the climb in offboard did not reach 1.08 m within 40 s (the rangefinder reads "
                      "0.00 m)"}
    takeoff = {"error": "LinkError: timed out after 40 s waiting for take-off to 1.2 m above the take-off point"}
    child = {"sigint_sent": False, "stderr_tail": "INFO fly: waiting for take-off to 1.2 m above the take-off point "
             "(30 s left)\nuav-oa: error: timed out after 30 s waiting for take-off to 1.2 m above the take-off point"}
    armable = {"error": "LinkError: PX4 did not report health and armable within 60 s"}
    assert boot_fault(climb) == boot_fault(takeoff) == boot_fault(child) == "the vehicle never left the floor"
    assert boot_fault(armable) == "PX4 not armable"


def test_the_plugins_own_failures_are_not_retried() -> None:
    progress = {"stderr_tail": "INFO fly: waiting for take-off to 1.2 m above the take-off point (30 s left)"}
    assert boot_fault(progress) is None  # a progress line, not the error
    assert boot_fault({"error": "AssertionError: the plugin sent a setpoint after the pilot took over"}) is None
    assert boot_fault({"summary": {"landed": True}}) is None

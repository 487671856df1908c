"""``gcs_plugin.fly`` end to end against the SITL: real MAVSDK, real UDP video, real threads.

The controller here is a baseline flying on the SITL's true-depth stream, so these tests do not
depend on trained networks; the failsafes are the point.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from conftest import free_udp_ports

from flight.actions import VelocityCommand
from flight.phases import Phase
from flight.safety import SupervisorConfig
from gcs_plugin import topics
from gcs_plugin.analysis.metrics import compute
from gcs_plugin.analysis.reader import read_bag
from gcs_plugin.analysis.report import summary as summary_of
from gcs_plugin.analysis.series import load_flight
from gcs_plugin.fly import FlightHooks, FlightRun, FlightSummary, FlyConfig, run_flight
from gcs_plugin.link import LinkConfig
from sim.scene import Box, Region, World
from sim.sitl.estimator import EstimatorConfig
from sim.sitl.streams import API_LINK_RATES_HZ
from sim.sitl.vehicle import SitlConfig, SitlVehicle
from sim.stream.service import CameraStreamConfig, CameraStreamer


def open_hall(wall_ahead_m: float | None = None) -> World:
    """A 40 x 40 m hall, the start facing east; with ``wall_ahead_m`` a wall across that far east of the origin."""
    walls = [
        Box((0.0, 20.0, 1.5), (40.4, 0.4, 3.0), kind="wall"),
        Box((0.0, -20.0, 1.5), (40.4, 0.4, 3.0), kind="wall"),
        Box((20.0, 0.0, 1.5), (0.4, 40.4, 3.0), kind="wall"),
        Box((-20.0, 0.0, 1.5), (0.4, 40.4, 3.0), kind="wall"),
    ]
    if wall_ahead_m is not None:
        walls.append(Box((wall_ahead_m + 0.2, 0.0, 1.5), (0.4, 8.0, 3.0), kind="wall"))
    return World(name="Hall", boxes=tuple(walls), spawn=Region((-1.0, 1.0), (-1.0, 1.0), (0.0, 0.0)))


@contextmanager
def sitl(port: int, video_port: int, world: World | None = None,
         on_collision: str = "crash") -> Iterator[tuple[SitlVehicle, CameraStreamer]]:
    cfg = SitlConfig(world=world or open_hall(), api_port=port, api_local_port=0, gcs_port=None,
                     on_collision=on_collision)
    with SitlVehicle(cfg) as vehicle:
        cam = CameraStreamConfig(rtp_port=None, jpeg_url=None, depth_url=f"depth+udp://127.0.0.1:{video_port}",
                                 width=160, height=120, fps=20)
        streamer = CameraStreamer(vehicle, cam).start()
        try:
            yield vehicle, streamer
        finally:
            streamer.stop()


def fly_config(port: int, video_port: int, **kw: object) -> FlyConfig:
    base: dict[str, object] = {
        "link": LinkConfig(url=f"udpin://0.0.0.0:{port}", connect_timeout_s=10),
        "depth_source": "true",
        "depth_url": f"depth+udp://127.0.0.1:{video_port}",
        "policy": "straight",
        "duration_s": 4.0,
        "ready_timeout_s": 20.0,
        "land_timeout_s": 30.0,
    }
    base.update(kw)
    return FlyConfig(**base)  # type: ignore[arg-type]


def test_flies_forward_then_lands_and_disarms(tmp_path: Path) -> None:
    bag = tmp_path / "flight"
    port, vport = free_udp_ports(2)
    with sitl(port, vport) as (vehicle, _stream):
        start = vehicle.state.position
        states: list[str] = []
        hooks = FlightHooks(on_progress=lambda f: states.append(f.state) if f.state not in states[-1:] else None)
        summary = asyncio.run(run_flight(fly_config(port, vport, bag=bag), hooks))
        end = vehicle.state.position
        assert summary.end_reason == "duration"
        # the design's phases, in order (flight.phases), and the status line showed each; while avoiding it
        # shows what the command gate does (hover until the first decision)
        shown = [st for st in states if st in {p.value for p in Phase}]  # a hover under load shows avoiding twice
        phases = [st for i, st in enumerate(shown) if i == 0 or st != shown[i - 1]]
        assert phases == ["video", "connecting", "waiting", "arming", "taking off", "offboard", "avoiding",
                          "landing", "landed"], states
        assert summary.steps >= 15  # 4 s at 0.2 s
        assert summary.collisions == 0
        assert not vehicle.armed and vehicle.state.on_ground
        moved = ((end[0] - start[0]) ** 2 + (end[1] - start[1]) ** 2) ** 0.5
        assert moved > 0.5 * 1.0 * 4.0 * 0.6
        assert summary.distance_m == pytest.approx(moved, rel=0.35, abs=0.5)
        assert summary.latency_ms_p99 is not None and summary.latency_ms_p99 < 250
    # the bag opens with rosbags and has the flight in it
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    for topic in (topics.CMD_VEL, topics.ODOMETRY, topics.ACTION, topics.DEPTH, topics.BATTERY, topics.EVENTS):
        assert counts.get(topic.name, 0) > 0, (topic.name, counts)
    assert counts[topics.CMD_VEL.name] >= summary.steps - 1
    assert summary.energy_wh is not None and summary.energy_wh_per_m is not None and summary.energy_wh_per_m > 0


@pytest.mark.parametrize("on_collision", ["crash", "respawn"])
def test_a_crash_ends_the_flight_and_a_simulated_respawn_does_not(on_collision: str) -> None:
    """Straight into a wall: the autopilot's crash text lands the flight at once (the plugin's safety); a SITL that
    respawns the vehicle instead sends no crash text, so the flight runs its whole duration and lands."""
    port, vport = free_udp_ports(2)
    with sitl(port, vport, open_hall(wall_ahead_m=2.5), on_collision) as (vehicle, _stream):
        summary = asyncio.run(run_flight(fly_config(port, vport, duration_s=8.0)))
        respawns, crashed = vehicle.respawns, vehicle.crashed
    if on_collision == "crash":
        assert summary.end_reason == "vehicle: collision reported by the vehicle", summary.end_reason
        assert summary.collisions == 1 and crashed and respawns == 0
    else:
        assert summary.end_reason == "duration", summary.end_reason
        assert summary.collisions == 0 and not crashed and respawns >= 1
        assert summary.steps >= 35  # 8 s of decisions at 0.2 s
        # flown at most 1 m/s for 8 s: the respawns' jumps back to the start are not flown distance
        assert 0.5 < summary.distance_m <= 8.0 * 1.1, (summary.distance_m, respawns)
    assert summary.landed and not vehicle.armed


def _first_zero_after(run: FlightRun, t0: float) -> float | None:
    for t, cmd, why in run.gate.sent:
        if t >= t0 and cmd == VelocityCommand.zero() and why != "controller":
            return t - t0
    return None


@pytest.mark.parametrize("fault", ["video", "inference", "loop"])
def test_failsafe_hovers_within_half_a_second_then_lands(fault: str) -> None:
    """Stop the video / freeze inference / freeze the asyncio loop (and the video) mid-flight."""
    port, vport = free_udp_ports(2)
    marks: dict[str, object] = {}
    with sitl(port, vport) as (vehicle, stream):

        def on_airborne(run: FlightRun) -> None:
            marks["run"] = run
            loop = asyncio.get_running_loop()

            def inject() -> None:
                marks["t"] = time.monotonic()
                if fault == "inference":
                    run.decisions.frozen.set()
                    return
                stream.stop()
                if fault == "loop":
                    time.sleep(3.5)  # the event loop is frozen for 3.5 s: only the supervisor thread acts
                    marks["mode_while_frozen"] = vehicle.mode

            loop.call_later(1.5, inject)

        cfg = fly_config(port, vport, duration_s=30.0,
                         supervisor=SupervisorConfig(stale_frame_s=0.3, slow_inference_s=0.3, hover_to_land_s=2.0))
        summary: FlightSummary = asyncio.run(run_flight(cfg, FlightHooks(on_airborne=on_airborne)))
        run = marks["run"]
        assert isinstance(run, FlightRun)
        t0 = marks["t"]
        assert isinstance(t0, float)
        delay = _first_zero_after(run, t0)
        assert delay is not None and delay <= 0.5, f"hover after {delay} s"
        assert "hover lasted" in summary.end_reason, summary.end_reason
        assert any("->hover" in t for t in summary.transitions) and any("->land" in t for t in summary.transitions)
        if fault == "loop":
            assert "LAND" in str(marks["mode_while_frozen"]).upper(), marks["mode_while_frozen"]
        assert not vehicle.armed


def test_geofence_returns_to_launch_and_waits_for_the_disarm() -> None:
    """Flying out of a 3 m geofence: RTL (latched), PX4's return home and landing, disarm seen; the
    plugin neither switches the vehicle to Hold nor lands it on the spot (that would cancel the RTL)."""
    port, vport = free_udp_ports(2)
    with sitl(port, vport) as (vehicle, _stream):
        home = vehicle.state.position
        cfg = fly_config(port, vport, duration_s=30.0, land_timeout_s=1.0,  # a land-sized wait would give up
                         supervisor=SupervisorConfig(max_distance_m=3.0))
        summary = asyncio.run(run_flight(cfg))
        end = vehicle.state.position
    assert summary.end_reason.startswith("geofence"), summary.end_reason
    assert any("->rtl" in t for t in summary.transitions), summary.transitions
    assert summary.landed and not vehicle.armed
    back = ((end[0] - home[0]) ** 2 + (end[1] - home[1]) ** 2) ** 0.5
    assert back < 1.5, f"landed {back:.1f} m from home"


def _drifting_sitl(port: int, video_port: int, rangefinder: bool) -> SitlConfig:
    """An estimator whose height rises 0.25 m/s above the truth in flight (PX4 SIH's, measured in docs/px4.md);
    with or without the downward rangefinder PX4 streams."""
    rates = API_LINK_RATES_HZ if rangefinder else tuple(r for r in API_LINK_RATES_HZ if r[0] != "DISTANCE_SENSOR")
    return SitlConfig(world=open_hall(), api_port=port, api_local_port=0, gcs_port=None, api_rates_hz=rates,
                      estimator=EstimatorConfig(flight_drift_m_s=0.25, flight_drift_direction="up"))


@pytest.mark.parametrize("rangefinder", [True, False])
def test_a_drifting_height_estimate_is_held_by_the_rangefinder(rangefinder: bool, tmp_path: Path) -> None:
    """With the rangefinder the true height stays at the avoidance altitude while the estimate drifts away;
    without one the hold follows the estimate down, as it did on PX4 SIH, and the summary says so. The bag
    records the rangefinder, and its analysis tells the drift from it."""
    bag = tmp_path / "flight"
    port, vport = free_udp_ports(2)
    with SitlVehicle(_drifting_sitl(port, vport, rangefinder)) as vehicle:
        cam = CameraStreamConfig(rtp_port=None, jpeg_url=None, depth_url=f"depth+udp://127.0.0.1:{vport}",
                                 width=160, height=120, fps=20)
        streamer = CameraStreamer(vehicle, cam).start()
        heights: list[tuple[float, float]] = []
        t_air: list[float] = []

        def on_airborne(run: FlightRun) -> None:
            t_air.append(time.monotonic())
            heights.append((t_air[0], vehicle.state.position[2]))
            run.link.telemetry_listeners.append(
                lambda _s: heights.append((time.monotonic(), vehicle.state.position[2])))

        try:
            summary = asyncio.run(run_flight(fly_config(port, vport, duration_s=6.0, bag=bag),
                                             FlightHooks(on_airborne=on_airborne)))
        finally:
            streamer.stop()
    assert summary.end_reason == "duration" and summary.landed, summary
    late = [h for t, h in heights if t_air[0] + 3.0 <= t <= t_air[0] + 6.0]  # 0.75-1.5 m of drift by then
    true_low = min(late) - 0.12  # above the floor contact, as the rangefinder reads
    at_air = heights[0][1] - 0.12  # above the floor contact when avoiding began
    if rangefinder:  # the take-off judged by the rangefinder: the estimate reached 1.08 m first
        assert at_air >= 0.9 * 1.2 - 0.05, at_air
        assert summary.height_sources.get("rangefinder", 0) >= 0.9 * summary.steps, summary.height_sources
        assert 0.9 <= true_low <= 1.5, (true_low, max(late))
        assert any("estimate is drifting" in w for w in summary.warnings), summary.warnings
    else:
        assert summary.height_sources == {"estimator": summary.steps}, summary.height_sources
        assert true_low < 0.75, (true_low, max(late))  # the estimate's drift, flown for real
        assert any("no downward rangefinder" in w for w in summary.warnings), summary.warnings
    data = read_bag([bag], load_flight)
    r = summary_of(data, compute(data))
    if rangefinder:  # 10 Hz through take-off, 6 s of avoiding and the landing; the estimate 0.75-1.5 m off by the end
        assert r["topics"]["rangefinder"] == topics.RANGEFINDER.name
        assert r["rangefinder_readings"] >= 60, r["rangefinder_readings"]
        at_hold = int(((data.rangefinder_m >= 0.9) & (data.rangefinder_m <= 1.5)).sum())  # 6 s of avoiding
        # the SITL's take-off, flown on the drifting estimate as PX4's is, ended short; the plugin climbed the rest
        assert any("PX4 ended its take-off" in e.message for e in data.events), [e.message for e in data.events]
        assert at_hold >= 30, (at_hold, r["rangefinder_median_m"])
        assert r["height_disagreement_max_m"] >= 0.75, r["height_disagreement_max_m"]
    else:
        assert "rangefinder" not in r["topics"] and r["rangefinder_readings"] is None
        assert r["height_disagreement_max_m"] is None

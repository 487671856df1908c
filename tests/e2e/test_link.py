"""gcs_plugin.link against the SITL vehicle: real MAVSDK over real UDP loopback."""

from __future__ import annotations

import asyncio
import threading

import pytest

from flight.actions import VelocityCommand
from gcs_plugin.errors import LinkError
from gcs_plugin.link import LinkConfig, VehicleLink, check_connection_url
from sim.sitl.vehicle import SitlConfig, SitlVehicle


def test_link_flies_the_sitl_vehicle_from_another_thread(udp_port: int) -> None:
    cfg = SitlConfig(world="Env-1", api_port=udp_port, api_local_port=0, gcs_port=None, speedup=1.0)
    with SitlVehicle(cfg) as vehicle:

        async def flight() -> tuple[float, float]:
            async with VehicleLink(LinkConfig(url=f"udpin://0.0.0.0:{udp_port}", connect_timeout_s=10)) as link:
                assert link.sysid == 1

                def broken(*_args: object) -> None:
                    raise RuntimeError("a listener's own bug")

                # a listener that raises costs only itself: the ones after it and the streams go on
                link.text_listeners.append(broken)
                link.text_listeners.append(texts.append)
                link.telemetry_listeners.append(broken)
                link.telemetry_listeners.append(lambda snap: samples.append(snap.position_time))
                await link.wait_until(lambda s: s.armable and s.home_ok, 10, "armable")
                assert (await link.get_param("MIS_TAKEOFF_ALT")) == pytest.approx(2.5)
                await link.set_takeoff_altitude(1.2)
                await link.arm()
                await link.takeoff()
                await link.wait_until(lambda s: s.altitude_m > 1.0, 15, "take-off altitude")
                link.send_velocity(VelocityCommand.zero())
                await asyncio.sleep(0.7)
                await link.start_offboard()
                start = vehicle.state.position
                # the setpoint is set from a plain thread, not the event loop
                worker = threading.Thread(target=link.send_velocity, args=(VelocityCommand(1.0, 0.0, 0.0, 0.0),))
                worker.start()
                worker.join()
                await asyncio.sleep(2.5)
                end = vehicle.state.position
                with pytest.raises(LinkError, match="non-finite"):
                    link.send_velocity(VelocityCommand(float("nan"), 0, 0, 0))
                link.send_velocity(VelocityCommand.zero())
                await link.stop_offboard()
                await link.land()
                await link.wait_until(lambda s: not s.armed, 30, "disarm after landing")
                return (end[0] - start[0], end[1] - start[1])

        texts: list[str] = []
        samples: list[float | None] = []
        dx, dy = asyncio.run(flight())
        assert (dx**2 + dy**2) ** 0.5 > 1.2  # ~2 m at 1 m/s after the acceleration
        assert "Armed by external command" in texts, texts
        assert len(samples) > 50


def test_no_autopilot_is_a_clear_error(udp_port: int) -> None:
    async def connect() -> None:
        async with VehicleLink(LinkConfig(url=f"udpin://0.0.0.0:{udp_port}", connect_timeout_s=1.5)):
            pass

    with pytest.raises(LinkError, match="no autopilot"):
        asyncio.run(connect())


def test_bad_url_is_a_clear_error() -> None:
    async def connect() -> None:
        async with VehicleLink(LinkConfig(url="udpin://:14540", connect_timeout_s=1.0)):
            pass

    with pytest.raises(LinkError, match="udpin://:14540"):
        asyncio.run(connect())


@pytest.mark.parametrize("url", ["udpin://0.0.0.0:14540", "udp://:14540", "udpout://127.0.0.1:14541",
                                 "tcpout://127.0.0.1:5760", "serial:///dev/ttyACM0:57600"])
def test_connection_urls_of_every_scheme_pass_the_shape_check(url: str) -> None:
    assert check_connection_url(url) == url
    assert LinkConfig(url=url).url == url


@pytest.mark.parametrize("url", ["bogus://x", "127.0.0.1:14540", "udpin://", "http://127.0.0.1:14540", ""])
def test_malformed_connection_url_fails_when_configured_naming_it(url: str) -> None:
    with pytest.raises(LinkError, match="not a MAVSDK connection URL") as info:
        LinkConfig(url=url)
    assert repr(url) in str(info.value)


@pytest.mark.parametrize("sysid", [0, 256, -1])
def test_sysid_out_of_the_mavlink_range_is_refused(sysid: int) -> None:
    with pytest.raises(LinkError, match="sysid"):
        LinkConfig(sysid=sysid)

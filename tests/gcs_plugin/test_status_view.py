"""The live status line and the ``--view`` snapshots: pure formatting and composition, and the writers."""

from __future__ import annotations

import io
import logging
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from flight.actions import Action, VelocityCommand
from gcs_plugin.controllers import Decision
from gcs_plugin.pipeline import DecisionRecord, Perceived
from gcs_plugin.status_line import FpsMeter, StatusFields, StatusLogHandler, StatusPrinter, format_status
from gcs_plugin.video import Frame
from gcs_plugin.view_snapshots import HEADER_H, PANEL_H, SnapshotWriter, compose_view


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def _fields(**kw: object) -> StatusFields:
    base: dict[str, object] = {"state": "avoiding", "elapsed_s": 12.34, "fps": 29.76, "latency_ms": 41.2,
                               "action": "LEFT", "battery_pct": 87.4, "steps": 61}
    base.update(kw)
    return StatusFields(**base)  # type: ignore[arg-type]


# ---- status line ---------------------------------------------------------------------------------
def test_format_status_shows_every_field() -> None:
    line = format_status(_fields())
    for part in ("avoiding", "12.3 s", "29.8 fps", "41 ms", "LEFT", "87 %", "steps 61"):
        assert part in line, (part, line)
    assert "\n" not in line and "\r" not in line


def test_format_status_unknowns_are_dashes() -> None:
    line = format_status(StatusFields("connecting"))
    assert "perception - " in line and "latency - " in line and "action -" in line and "battery -" in line
    assert "nan" not in format_status(_fields(fps=float("nan"), battery_pct=float("inf")))


def test_fps_meter_measures_a_rate_over_its_window() -> None:
    meter = FpsMeter(window_s=1.0)
    assert meter.update(0, 0.0) is None
    rates = [meter.update(30 * k, k * 0.1) for k in range(1, 40)]  # 300 per second, sampled at 10 Hz
    assert all(r == pytest.approx(300.0) for r in rates if r is not None)
    stalled = [meter.update(1170, 4.0 + k * 0.1) for k in range(1, 15)]
    assert stalled[-1] == pytest.approx(0.0)
    with pytest.raises(ValueError):
        FpsMeter(window_s=0)


def test_printer_on_a_tty_redraws_in_place_at_most_4_hz() -> None:
    tty = _Tty()
    printer = StatusPrinter(tty)
    assert printer.tty
    written = [printer.update(_fields(steps=k), now=k * 0.05) for k in range(40)]  # 2 s at 20 Hz
    assert 7 <= sum(written) <= 9  # ~4 Hz
    out = tty.getvalue()
    assert "\n" not in out and out.count("\r") == sum(written)
    printer.finish()
    assert tty.getvalue().endswith("\n") and "steps 39" in tty.getvalue()  # the newest one is shown at the end


def test_printer_on_a_tty_shows_a_new_state_at_once() -> None:
    tty = _Tty()
    printer = StatusPrinter(tty)
    assert printer.update(_fields(state="arming"), now=0.0)
    assert not printer.update(_fields(state="arming"), now=0.1)
    assert printer.update(_fields(state="taking off"), now=0.15)
    assert "taking off" in tty.getvalue()


def test_printer_without_a_tty_writes_a_plain_line_every_5_s() -> None:
    pipe = io.StringIO()
    printer = StatusPrinter(pipe)
    assert not printer.tty
    for k in range(121):  # 12 s at 10 Hz
        printer.update(_fields(steps=k), now=k * 0.1)
    lines = pipe.getvalue().splitlines()
    assert len(lines) == 3 and "\r" not in pipe.getvalue()  # at 0, 5 and 10 s
    printer.finish()
    assert "steps 120" in pipe.getvalue().splitlines()[-1]


def test_log_records_do_not_tear_the_status_line() -> None:
    tty = _Tty()
    printer = StatusPrinter(tty)
    logger = logging.getLogger("test_status_view.tear")
    handler = StatusLogHandler(tty, printer)
    logger.addHandler(handler)
    logger.propagate = False
    try:
        printer.update(_fields(), now=0.0)
        logger.warning("supervisor says hover")
    finally:
        logger.removeHandler(handler)
    out = tty.getvalue()
    # the line is erased, the record printed on its own line, then the line drawn again
    assert "\r\x1b[Ksupervisor says hover\n\r" in out and out.rstrip("\x1b[K").endswith("steps 61")


# ---- view snapshots ------------------------------------------------------------------------------
def _arrays(h: int = 240, w: int = 320) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 10.0, (h, w)).astype(np.float32)
    depth[0, 0] = np.inf
    return rgb, depth


def test_compose_view_puts_four_panels_side_by_side() -> None:
    rgb, depth = _arrays()
    q = np.array([1.0, -0.5, 0.25], np.float32)
    att = np.full(10, 0.1, np.float32)
    img = compose_view(rgb, depth, q, att, Action.LEFT, "t 1.0 s")
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.shape[0] == HEADER_H + PANEL_H
    assert img.shape[1] == 320 + 320 + 240 + 240
    np.testing.assert_array_equal(img[HEADER_H + 40:, 100:200], rgb[40:, 100:200])  # the camera, unscaled
    assert not np.array_equal(img, compose_view(rgb, depth, q[::-1].copy(), att, Action.STRAIGHT, "t 1.0 s"))


def test_compose_view_without_q_values_or_attention_and_other_sizes() -> None:
    rgb, depth = _arrays(120, 160)
    img = compose_view(rgb, depth, None, None, None)
    assert img.shape == (HEADER_H + PANEL_H, 320 + 320 + 240 + 240, 3)
    mm = np.full((120, 160), 2500, np.uint16)  # a true-depth frame instead of a colour camera
    assert compose_view(mm, depth, None, None, Action.RIGHT).shape == img.shape
    with pytest.raises(ValueError):
        compose_view(rgb, depth[None], None, None, None)


def _record(t: float, seq: int) -> DecisionRecord:
    rgb, depth = _arrays(120, 160)
    frame = Frame(image=rgb, seq=seq, capture_time=None, receive_time=t - 0.05, receive_wall_time=time.time())
    perceived = Perceived(np.zeros((84, 84), np.float32), depth, frame, t - 0.01)
    decision = Decision(Action.STRAIGHT, np.array([0.1, 0.2, 0.3], np.float32), np.full(10, 0.1, np.float32))
    return DecisionRecord(t, frame, perceived, decision, VelocityCommand.zero(), True, 0.05)


def test_snapshot_writer_writes_about_one_per_second(tmp_path: Path) -> None:
    writer = SnapshotWriter(tmp_path / "view", interval_s=1.0).start()
    t0 = time.monotonic()
    accepted = [writer.offer(_record(t0 + k * 0.2, k)) for k in range(26)]  # 5 s of decisions at 5 Hz
    assert 5 <= sum(accepted) + writer.dropped <= 6 and sum(accepted) >= 2  # one due per second
    writer.close()
    names = sorted(p.name for p in (tmp_path / "view").glob("*.png"))
    assert names[:2] == ["view_00001.png", "view_00002.png"] and len(names) == len(writer.written)


def test_snapshot_writer_never_blocks_when_behind(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import gcs_plugin.view_snapshots as vs

    release = threading.Event()
    real = vs.compose_view

    def slow(*a: object, **k: object) -> np.ndarray:
        release.wait(10)
        return real(*a, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(vs, "compose_view", slow)
    writer = SnapshotWriter(tmp_path / "v", interval_s=0.01, max_pending=1).start()
    t0 = time.monotonic()
    start = time.perf_counter()
    for k in range(50):
        writer.offer(_record(t0 + k * 0.2, k))
    assert time.perf_counter() - start < 0.5, "offer must return at once"
    assert writer.dropped >= 40
    release.set()
    writer.close()
    assert 1 <= len(writer.written) <= 3


def test_snapshot_writer_folder_error(tmp_path: Path) -> None:
    from gcs_plugin.errors import PluginError

    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(PluginError, match="--view"):
        SnapshotWriter(blocker / "sub").start()

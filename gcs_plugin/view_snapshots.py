"""``--view DIR``: numbered PNGs of what the controller saw and thought, about one per second.

Each snapshot is camera | depth | Q-values | attention side by side, so a person can page through a
flight and see why the drone turned. :func:`compose_view` is pure (arrays in, one RGB image out);
:class:`SnapshotWriter` runs it on its own thread behind a small queue and drops snapshots when it
falls behind, so a slow disk can never delay a decision.
"""

from __future__ import annotations

import logging
import queue
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import numpy.typing as npt

from flight.actions import Action
from gcs_plugin.errors import PluginError
from gcs_plugin.folders import folder_problem

if TYPE_CHECKING:
    from gcs_plugin.pipeline import DecisionRecord

log = logging.getLogger(__name__)

U8 = npt.NDArray[np.uint8]

PANEL_H = 240
"""Height of every panel (px)."""
SIDE_W = 240
"""Width of the Q-value and attention panels (px)."""
HEADER_H = 24
MAX_DEPTH_M = 10.0
ACTION_RGB = {Action.STRAIGHT: (40, 160, 40), Action.LEFT: (40, 90, 220), Action.RIGHT: (220, 50, 50)}
"""Bar colours (RGB), the same hues as ``uav-oa sim view``'s trajectories."""
_INK = (20, 20, 20)
_GREY = (150, 150, 150)
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _text(img: U8, text: str, org: tuple[int, int], scale: float = 0.45, color: tuple[int, int, int] = _INK,
          thickness: int = 1) -> None:
    cv2.putText(img, text, org, _FONT, scale, color, thickness, cv2.LINE_AA)


def _fit_height(img: U8, height: int) -> U8:
    h, w = img.shape[:2]
    width = max(1, round(w * height / h))
    resized = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA if h > height else cv2.INTER_LINEAR)
    return np.asarray(resized, dtype=np.uint8)


def _camera_panel(image: npt.NDArray[np.generic]) -> U8:
    if image.ndim == 2:  # a true-depth stream (uint16 mm): no colour camera, show it grey
        g = np.clip(image.astype(np.float32) / (MAX_DEPTH_M * 1000.0) * 255.0, 0, 255).astype(np.uint8)
        rgb: U8 = np.repeat(g[:, :, None], 3, axis=2)
    else:
        rgb = np.asarray(image[:, :, :3]).astype(np.uint8, copy=False)
    panel = _fit_height(np.ascontiguousarray(rgb), PANEL_H)
    _text(panel, "camera", (6, 16), color=(255, 255, 255))
    return panel


def _depth_panel(depth_m: npt.NDArray[np.float32]) -> U8:
    # deferred: matplotlib's colour maps cost 0.18 s of `uav-oa fly` start-up, needed only with --view
    # (measured 2026-12-20); the colouring of `uav-oa sim view` (turbo, 0-10 m)
    from sim.depth_color import depth_to_color

    panel = _fit_height(np.ascontiguousarray(depth_to_color(depth_m, MAX_DEPTH_M)), PANEL_H)
    _text(panel, f"depth (0-{MAX_DEPTH_M:g} m)", (6, 16), color=(255, 255, 255))
    return panel


def _blank(title: str) -> U8:
    panel = np.full((PANEL_H, SIDE_W, 3), 255, np.uint8)
    _text(panel, title, (6, 16))
    return panel


def _q_panel(q_values: npt.NDArray[np.float32] | None, action: Action | None) -> U8:
    panel = _blank("Q-values")
    if q_values is None or np.asarray(q_values).size == 0:
        _text(panel, "n/a (no Q-network)", (40, PANEL_H // 2), color=_GREY)
        return panel
    q = np.asarray(q_values, dtype=np.float64).ravel()
    top, bottom = 40, PANEL_H - 40
    lo, hi = min(0.0, float(np.nanmin(q))), max(0.0, float(np.nanmax(q)))
    span = hi - lo if hi > lo else 1.0

    def y_of(v: float) -> int:
        return round(bottom - (v - lo) / span * (bottom - top))

    zero = y_of(0.0)
    cv2.line(panel, (10, zero), (SIDE_W - 10, zero), _GREY, 1)
    slot = (SIDE_W - 20) // q.size
    for k, v in enumerate(q):
        x0 = 10 + k * slot + slot // 6
        x1 = 10 + (k + 1) * slot - slot // 6
        name = Action(k).name if k < len(Action) else str(k)
        colour = ACTION_RGB.get(Action(k), _GREY) if k < len(Action) else _GREY
        if np.isfinite(v):
            y = y_of(float(v))
            cv2.rectangle(panel, (x0, min(y, zero)), (x1, max(y, zero)), colour, -1)
            _text(panel, f"{v:.2f}", (x0, max(top - 6, min(y, zero) - 4)), 0.4)
        chosen = action is not None and int(action) == k
        _text(panel, name, (x0 - 4, PANEL_H - 16), 0.4 if not chosen else 0.45, _INK, 2 if chosen else 1)
        if chosen:
            cv2.rectangle(panel, (x0 - 3, top - 20), (x1 + 3, bottom + 3), _INK, 1)
    return panel


def _attention_panel(attention: npt.NDArray[np.float32] | None) -> U8:
    panel = _blank("attention (oldest -> newest)")
    if attention is None or np.asarray(attention).size == 0:
        _text(panel, "n/a (no attention)", (45, PANEL_H // 2), color=_GREY)
        return panel
    a = np.nan_to_num(np.asarray(attention, dtype=np.float64).ravel(), nan=0.0)
    top, bottom = 40, PANEL_H - 30
    uniform = 1.0 / a.size
    scale = max(float(a.max()), 2.0 * uniform)  # the axis top: uniform attention fills half of it
    slot = (SIDE_W - 20) / a.size
    for i, w in enumerate(a):
        x0 = round(10 + i * slot + 1)
        x1 = round(10 + (i + 1) * slot - 2)
        y = round(bottom - max(w, 0.0) / scale * (bottom - top))
        cv2.rectangle(panel, (x0, y), (x1, bottom), (90, 60, 160), -1)
    y_uniform = round(bottom - uniform / scale * (bottom - top))
    cv2.line(panel, (10, y_uniform), (SIDE_W - 10, y_uniform), _GREY, 1, cv2.LINE_AA)
    cv2.line(panel, (10, bottom), (SIDE_W - 10, bottom), _GREY, 1)
    _text(panel, f"max {a.max():.2f} at slot {int(a.argmax())}; line: uniform", (10, PANEL_H - 10), 0.38)
    return panel


def compose_view(
    image: npt.NDArray[np.generic],
    depth_m: npt.NDArray[np.float32],
    q_values: npt.NDArray[np.float32] | None,
    attention: npt.NDArray[np.float32] | None,
    action: Action | int | None,
    caption: str = "",
) -> U8:
    """Camera | depth | Q-values | attention as one RGB uint8 image (``HEADER_H + PANEL_H`` high).

    ``image`` is the camera frame (H, W, 3) RGB (or a true-depth frame (H, W) in mm), ``depth_m`` the
    metric depth the controller saw; ``q_values`` (A,) and ``attention`` (L,) may be None (baselines,
    networks without attention). Pure: nothing is written anywhere.
    """
    if np.asarray(image).ndim not in (2, 3) or np.asarray(depth_m).ndim != 2:
        raise ValueError(f"compose_view takes an (H, W[, 3]) image and (H, W) depth, got "
                         f"{np.asarray(image).shape} and {np.asarray(depth_m).shape}")
    act = None if action is None else Action(int(action))
    panels = [_camera_panel(np.asarray(image)), _depth_panel(np.asarray(depth_m, dtype=np.float32)),
              _q_panel(q_values, act), _attention_panel(attention)]
    body = np.concatenate(panels, axis=1)  # (PANEL_H, sum of widths, 3)
    header = np.full((HEADER_H, body.shape[1], 3), 235, np.uint8)
    text = caption + (f"   action {act.name}" if act is not None else "")
    _text(header, text.strip(), (6, 17), 0.5)
    out: U8 = np.ascontiguousarray(np.concatenate([header, body], axis=0))
    return out


@dataclass(frozen=True)
class _Job:
    index: int
    record: DecisionRecord
    elapsed_s: float


class SnapshotWriter:
    """Writes ``view_00001.png``, ... into ``folder`` from decisions, at most one per ``interval_s``.

    :meth:`offer` is called on the decision thread and never blocks: it hands the record to a
    bounded queue (``max_pending``) or drops it. Composing and PNG encoding happen on the writer's
    own thread. ``written`` and ``dropped`` say how it went.
    """

    def __init__(self, folder: Path, interval_s: float = 1.0, max_pending: int = 2) -> None:
        if not interval_s > 0:
            raise ValueError(f"snapshot interval must be > 0 s, got {interval_s}")
        self.folder = folder
        self.interval_s = interval_s
        self._queue: queue.Queue[_Job | None] = queue.Queue(maxsize=max(1, max_pending))
        self._thread: threading.Thread | None = None
        self._last_offer: float | None = None
        self._first: float | None = None
        self._next_index = 1
        self.written: list[Path] = []
        self.dropped = 0
        self.errors = 0

    def start(self) -> SnapshotWriter:
        """Check the folder could be created (a clear error if not) and start the writer thread; the folder
        itself appears with the first snapshot, so a flight that never got to decide leaves none."""
        problem = folder_problem(self.folder)
        if problem is not None:
            raise PluginError(f"--view {self.folder}: cannot create the folder: {problem}")
        self._thread = threading.Thread(target=self._loop, name="view-snapshots", daemon=True)
        self._thread.start()
        return self

    def offer(self, record: DecisionRecord) -> bool:
        """Queue a snapshot of ``record`` if one is due; True when queued (never blocks)."""
        if self._thread is None:
            return False
        if self._first is None:
            self._first = record.time
        if self._last_offer is not None and record.time - self._last_offer < self.interval_s:
            return False
        self._last_offer = record.time  # due or dropped, the next one is an interval later
        try:
            self._queue.put_nowait(_Job(self._next_index, record, record.time - self._first))
        except queue.Full:
            self.dropped += 1
            return False
        self._next_index += 1
        return True

    def close(self, timeout_s: float = 10.0) -> None:
        """Write what is queued, then stop the thread."""
        thread, self._thread = self._thread, None
        if thread is None:
            return
        try:
            self._queue.put(None, timeout=timeout_s)
        except queue.Full:
            log.warning("view snapshots: writer stuck; %s left unwritten", self._queue.qsize())
            return
        thread.join(timeout=timeout_s)

    def _loop(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            r = job.record
            path = self.folder / f"view_{job.index:05d}.png"
            try:
                img = compose_view(r.frame.image, r.perceived.depth_m, r.decision.q_values, r.decision.attention,
                                   r.decision.action, f"t {job.elapsed_s:5.1f} s   frame {r.frame.seq}   "
                                   f"latency {r.latency_s * 1e3:.0f} ms")
                self.folder.mkdir(parents=True, exist_ok=True)
                if not cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
                    raise OSError(f"cv2.imwrite could not write {path}")
                self.written.append(path)
            except Exception as err:  # a snapshot problem must never reach the flight
                self.errors += 1
                if self.errors in (1, 10, 100):
                    log.warning("view snapshot %s failed: %s", path.name, err)

"""The analysis as one JSON object (``--json``) and as a Markdown report file (``--report PATH``).

JSON keys (``null`` where the bag cannot tell): ``bag``, ``ros_version``, ``duration_s``, ``messages``,
``topics`` (kind -> topic used), ``bag_topics`` (topic -> ``{type, count}``), ``skipped`` (list of
strings: what could not be read or was assumed), ``warnings`` (list of strings: doubts about the input, e.g.
metadata that disagrees with the messages or bags far apart in time), ``salvage`` (``null`` unless the bag was
salvaged, else ``{read, expected, lost, source_of_expected}``; ``expected``/``lost`` ``null`` where the total
is unknown), then every field of
:class:`~gcs_plugin.analysis.metrics.BagMetrics` (``path_length_m``, ``wobble_count``, ``energy_wh``,
``energy_wh_per_m``, ``camera_fps``, ``camera_gaps``, ``command_rate_hz``, ``speed_*``, ``altitude_*``,
``rangefinder_*``, ``height_disagreement_*``, ``yaw_rate_histogram``, ``action_histogram``,
``min_clearance_m``, ``collisions``, ``failsafes``, ``latency_ms_*``, ...), ``replay`` (``null`` unless
``--replay``) and ``plots`` (PNG paths written).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bags.reader import TopicSummary
from gcs_plugin.analysis.errors import AnalysisError
from gcs_plugin.analysis.metrics import BagMetrics
from gcs_plugin.analysis.replay import ReplayResult
from gcs_plugin.analysis.series import FlightData


def _clean(value: Any) -> Any:
    """NaN/inf -> None, recursively (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def summary(
    data: FlightData, metrics: BagMetrics, replay: ReplayResult | None = None, plots: Sequence[Path] = ()
) -> dict[str, Any]:
    """The analysis as a JSON-ready dict (see the module docstring)."""
    out: dict[str, Any] = {
        "bag": data.name,
        "ros_version": data.ros_version,
        "topics": dict(sorted(data.kinds.items())),
        "bag_topics": {
            name: {"type": data.topic_types[name], "count": data.topic_counts.get(name, 0)}
            for name in sorted(data.topic_types)
        },
        "skipped": list(data.skipped),
        "warnings": list(data.warnings),
        "salvage": None if data.salvage is None else dict(data.salvage),
    }
    out.update(metrics.to_dict())
    out["replay"] = None if replay is None else replay.to_dict()
    out["plots"] = [str(p) for p in plots]
    cleaned: dict[str, Any] = _clean(out)
    return cleaned


def to_json_line(result: dict[str, Any]) -> str:
    """One line of JSON."""
    return json.dumps(result, separators=(",", ":"), allow_nan=False)


def _fmt(value: Any, unit: str = "", digits: int = 3) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.{digits}f}{unit}"
    return f"{value}{unit}"


def markdown(result: dict[str, Any]) -> str:
    """The Markdown report of a :func:`summary` dict."""
    r = result
    lines = [
        "# Flight bag analysis",
        "",
        f"Bag: `{r['bag']}` (ROS {r['ros_version']}), {r['messages']} messages, "
        f"duration {_fmt(r['duration_s'], ' s')}.",
        "",
        "## Topics",
        "",
        "| topic | type | messages | used as |",
        "| --- | --- | ---: | --- |",
    ]
    used = {name: kind for kind, name in r["topics"].items()}
    for name, info in r["bag_topics"].items():
        lines.append(f"| `{name}` | `{info['type']}` | {info['count']} | {used.get(name, '')} |")
    lines += [
        "",
        "## Flight",
        "",
        "| metric | value |",
        "| --- | --- |",
        f"| flight window (arm to disarm) | {_fmt_window(r)} |",
        f"| path length | {_fmt(r['path_length_m'], ' m')} |",
        f"| path length, 3-D | {_fmt(r.get('path_length_3d_m'), ' m')} |",
        f"| speed mean / max | {_fmt(r['speed_mean_m_s'], ' m/s')} / {_fmt(r['speed_max_m_s'], ' m/s')} |",
        f"| altitude min / mean / max | {_fmt(r['altitude_min_m'], ' m')} / {_fmt(r['altitude_mean_m'], ' m')} / "
        f"{_fmt(r['altitude_max_m'], ' m')} |",
        f"| rangefinder readings, min / median | {_fmt(r.get('rangefinder_readings'))}, "
        f"{_fmt(r.get('rangefinder_min_m'), ' m')} / {_fmt(r.get('rangefinder_median_m'), ' m')} |",
        f"| altitude - rangefinder, p95 / max of the difference | {_fmt(r.get('height_disagreement_p95_m'), ' m')} / "
        f"{_fmt(r.get('height_disagreement_max_m'), ' m')} |",
        f"| energy | {_fmt(r['energy_wh'], ' Wh', 4)} |",
        f"| energy per metre | {_fmt(r['energy_wh_per_m'], ' Wh/m', 4)} |",
        f"| wobbles | {_fmt(r['wobble_count'])} |",
        f"| minimum clearance (depth) | {_fmt(r['min_clearance_m'], ' m')} at {_fmt(r['min_clearance_t_s'], ' s')} |",
        f"| collisions | {_fmt(r['collisions'])} |",
        f"| camera | {_fmt(r['camera_frames'])} frames, {_fmt(r['camera_fps'], ' fps', 1)}, "
        f"{_fmt(r['camera_gaps'])} gaps (longest {_fmt(r['camera_max_gap_s'], ' s')}) |",
        f"| commands | {_fmt(r['commands'])} at {_fmt(r['command_rate_hz'], ' Hz', 1)} |",
        f"| frame -> command latency p50 / p99 / max | {_fmt(r['latency_ms_p50'], ' ms', 1)} / "
        f"{_fmt(r['latency_ms_p99'], ' ms', 1)} / {_fmt(r['latency_ms_max'], ' ms', 1)} |",
        "",
    ]
    if r["action_histogram"]:
        lines += [f"## Actions (from the {r['action_source']})", "", "| action | count |", "| --- | ---: |"]
        lines += [f"| {k} | {v} |" for k, v in r["action_histogram"].items()]
        lines.append("")
    if r["yaw_rate_histogram"]:
        h = r["yaw_rate_histogram"]
        e = h["edges_deg_s"]
        lines += ["## Yaw rate (deg/s, positive = left)", "", "| bin | samples |", "| --- | ---: |"]
        lines += [f"| {e[i]:g} .. {e[i + 1]:g} | {int(c)} |" for i, c in enumerate(h["counts"])]
        lines.append("")
    if r["gaps"]:
        lines += ["## Camera gaps", "", "| at (s) | gap (s) |", "| ---: | ---: |"]
        lines += [f"| {g['t_s']:.3f} | {g['gap_s']:.3f} |" for g in r["gaps"][:50]]
        lines.append("")
    if r["failsafes"]:
        lines += ["## Failsafes", ""]
        lines += [f"- {f['t_s']:.2f} s: {f['message']}" for f in r["failsafes"]]
        lines.append("")
    rp = r.get("replay")
    if rp:
        lines += [
            "## Replay",
            "",
            f"Controller `{rp['controller']}`, depth from {rp['depth_source']}: {rp['decisions']} decisions, "
            f"agreement {_fmt(rp['agreement_pct'], ' %', 1)} over {rp['compared']} compared "
            f"({_fmt(rp['decisions_per_s'], ' decisions/s', 1)}).",
            "",
        ]
        if rp["differences"]:
            lines += ["| t (s) | recorded | replayed |", "| ---: | --- | --- |"]
            lines += [f"| {d['t_s']:.3f} | {d['recorded']} | {d['replayed']} |" for d in rp["differences"]]
            lines.append("")
    if r["plots"]:
        lines += ["## Plots", ""]
        lines += [f"![{Path(p).stem}]({p})" for p in r["plots"]]
        lines.append("")
    lines += ["## Skipped", ""]
    lines += [f"- {s}" for s in r["skipped"]] or ["- nothing"]
    lines.append("")
    return "\n".join(lines)


def write_report(path: Path, result: dict[str, Any]) -> None:
    """Write the Markdown report to ``path`` (its folder is created)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(markdown(result), encoding="utf8")
    except OSError as err:
        raise AnalysisError(f"--report {path}: cannot write: {err}") from err


def listing(name: str, summaries: Sequence[TopicSummary], start_ns: int | None, end_ns: int | None) -> str:
    """``--list``: topics, types, counts, rates and time span, one topic per line."""
    span = "empty bag" if start_ns is None or end_ns is None else (
        f"{start_ns * 1e-9:.3f} .. {end_ns * 1e-9:.3f} s ({(end_ns - start_ns) * 1e-9:.3f} s)"
    )
    width = max((len(s.name) for s in summaries), default=5)
    twidth = max((len(s.msgtype) for s in summaries), default=4)
    lines = [f"{name}: {span}", f"{'topic':<{width}}  {'type':<{twidth}}  {'count':>7}  {'rate':>9}  span"]
    for s in summaries:
        rate = "" if s.rate_hz is None else f"{s.rate_hz:.2f} Hz"
        tspan = "" if s.start_ns is None or s.end_ns is None or start_ns is None else (
            f"{(s.start_ns - start_ns) * 1e-9:.3f} .. {(s.end_ns - start_ns) * 1e-9:.3f} s"
        )
        lines.append(f"{s.name:<{width}}  {s.msgtype:<{twidth}}  {s.message_count:>7}  {rate:>9}  {tspan}")
    return "\n".join(lines)


def _fmt_window(r: dict[str, Any]) -> str:
    w = r.get("flight_window")
    if not w:
        return "the whole bag (no arming recorded)"
    start, end = r["flight_window_s"]
    return f"{start:.1f} .. {end:.1f} s ({w['source']}), {w['left_out_odometry']} odometry messages left out"

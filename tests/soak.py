"""Soak: a long flight at the camera's full rate, in a setup that lasts (issue 18). Not collected by pytest.

``uav-oa sitl`` (Env-5, a ``--battery-capacity-ah`` pack that outlasts the flight, ``--on-collision respawn``
so a crash does not end it) is flown by ``uav-oa fly`` (the shipped depth network and DARQN, the camera's full
rate, a bag) for ``--minutes``. Meanwhile the RSS of both process trees (VmRSS of each process and its
children) is sampled every ``--sample-s`` and, every few minutes, a short in-process ``bench pipeline`` round
(:func:`uav_oa.bench_pipeline.measure_in_process`, the same frames -> Perception.process ->
DecisionLoop.step) measures this machine's pure frame -> command compute in the same window. At the end:

* RSS growth of each process after its first minute (percent; passes under 5 %);
* the flight's decision latency p99 over its last five minutes (from the bag: ``log_time - header.stamp`` of
  the decisions' ``cmd_vel``), against the min..max of the bench rounds' p99;
* respawns (the SITL's "Respawned after collision N" lines) and crashes;
* ``uav-oa analyze --json`` on every bag segment (each must be readable) and on the whole bag.

Everything goes to ``OUT/soak.json`` and ``OUT/soak.png`` (RSS and latency over time), with the processes'
output in ``OUT/*.log``. Exit status 0 when every check passes, 1 when one fails, 2 when the flight could not
be run. Open ports only in a private network namespace::

    unshare -n bash -c 'ip link set lo up; python tests/soak.py --minutes 30 --out soak-30min'
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs_plugin import topics  # noqa: E402
from sim.sitl.px4 import COLLISION_TEXT  # noqa: E402
from uav_oa.sitl_child import READY_MARKERS, sitl_command  # noqa: E402

RESPAWN_MARK = "Respawned after collision"
"""How the SITL's echoed respawn events start (``sim.sitl.px4.respawn_text``)."""
AVOIDING_MARK = "offboard; avoiding"
"""``uav-oa fly``'s log line when avoidance starts."""
RSS_GROWTH_LIMIT_PCT = 5.0
LAST_WINDOW_S = 300.0
"""The flight's latency is judged over its last five minutes."""
WARMUP_S = 60.0
"""RSS growth counts from the first sample this long after a process started."""


# ---- processes -----------------------------------------------------------------------------------
class Child:
    """A ``uav-oa`` process whose stdout and stderr go to files, line by line, through reader threads that
    also count what the soak looks for (``marks``: substring -> count, and the time of the first)."""

    def __init__(self, name: str, cmd: Sequence[str], out_dir: Path, marks: Sequence[str]) -> None:
        self.name = name
        env = dict(os.environ) | {"PYTHONUNBUFFERED": "1",
                                  "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH"))
                                                                if p)}
        self.proc = subprocess.Popen(list(cmd), cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.started = time.monotonic()
        self.counts = dict.fromkeys(marks, 0)
        self.first_seen: dict[str, float] = {}
        self.last_stdout = ""
        self._lock = threading.Lock()
        self._threads = [threading.Thread(target=self._read, args=(stream, out_dir / f"{name}.{suffix}"), daemon=True)
                         for stream, suffix in ((self.proc.stdout, "out.log"), (self.proc.stderr, "err.log"))]
        for t in self._threads:
            t.start()

    def _read(self, stream: IO[str], path: Path) -> None:
        with path.open("w") as f:
            for line in stream:
                f.write(line)
                f.flush()
                self._scan(line.rstrip("\n"), stream is self.proc.stdout)

    def _scan(self, line: str, stdout: bool) -> None:
        with self._lock:
            if stdout and line.strip():
                self.last_stdout = line
            for mark in self.counts:
                if mark in line:
                    self.counts[mark] += 1
                    self.first_seen.setdefault(mark, time.monotonic())

    def count(self, mark: str) -> int:
        with self._lock:
            return self.counts[mark]

    def seen(self, mark: str) -> float | None:
        with self._lock:
            return self.first_seen.get(mark)

    def stop(self, sig: int, wait_s: float) -> int:
        """Send ``sig`` (if still running), wait, then kill; the exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=30)
        for t in self._threads:
            t.join(timeout=5)
        return int(self.proc.returncode)


def _parents() -> dict[int, int]:
    """pid -> parent pid of every process now (from /proc/PID/stat; the name may hold spaces and parens)."""
    out: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        with contextlib.suppress(OSError, ValueError, IndexError):
            out[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
    return out


def _vm_rss_kb(pid: int) -> int:
    with contextlib.suppress(OSError):
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def tree_rss_mb(pid: int, parents: dict[int, int]) -> float:
    """VmRSS of ``pid`` and all its descendants (MB)."""
    tree, frontier = {pid}, [pid]
    while frontier:
        parent = frontier.pop()
        kids = [p for p, pp in parents.items() if pp == parent and p not in tree]
        tree.update(kids)
        frontier.extend(kids)
    return sum(_vm_rss_kb(p) for p in tree) / 1024.0


class Sampler(threading.Thread):
    """RSS of each child's process tree every ``period_s`` (seconds since ``t0``), until stopped."""

    def __init__(self, children: Sequence[Child], t0: float, period_s: float) -> None:
        super().__init__(name="rss-sampler", daemon=True)
        self.children, self.t0, self.period_s = children, t0, period_s
        self.samples: list[dict[str, float | None]] = []
        self.halt = threading.Event()

    def sample(self) -> dict[str, float | None]:
        parents = _parents()
        row: dict[str, float | None] = {"t_s": round(time.monotonic() - self.t0, 2),
                                        "load_1min": round(os.getloadavg()[0], 2)}
        for c in self.children:
            row[f"{c.name}_mb"] = None if c.proc.poll() is not None else round(tree_rss_mb(c.proc.pid, parents), 1)
        return row

    def run(self) -> None:
        while not self.halt.is_set():
            self.samples.append(self.sample())
            self.halt.wait(self.period_s)


# ---- in-process bench rounds -----------------------------------------------------------------------
@dataclass
class BenchRounds:
    """``bench pipeline``'s in-process measurement, loaded once (networks, frames) and run in short rounds."""

    world: str
    frames: int
    warmup: int
    threads: int
    rounds: list[dict[str, Any]] = field(default_factory=list)
    _run: Callable[[], dict[str, Any]] | None = None

    def prepare(self) -> None:
        import tempfile

        import torch

        from flight.camera import CameraModel
        from gcs_plugin.fly import FlyConfig, make_depth_fn
        from uav_oa.bench_frames import render_frames
        from uav_oa.bench_pipeline import control_for_bench, measure_in_process

        torch.set_num_threads(self.threads)
        camera = CameraModel()
        scratch = Path(tempfile.mkdtemp(prefix="uav-oa-soak-"))
        controller, _weights = control_for_bench(None, scratch)
        depth_fn = make_depth_fn(FlyConfig(camera=camera))
        assert depth_fn is not None
        frames = render_frames(self.world, self.frames + self.warmup, camera)
        self._run = lambda: measure_in_process(frames, depth_fn, controller, camera, self.warmup)

    def round(self, t_s: float) -> dict[str, Any]:
        """One round; its wall-clock span too (bag time), so the flight's decisions during it can be told apart."""
        assert self._run is not None, "prepare() first"
        t0, wall0 = time.monotonic(), time.time()
        total = self._run()["stages_ms"]["total"]
        row = {"t_s": round(t_s, 1), "p50_ms": total["p50"], "p99_ms": total["p99"],
               "seconds": round(time.monotonic() - t0, 2), "wall_span": [wall0, time.time()],
               "load_1min": round(os.getloadavg()[0], 2)}
        self.rounds.append(row)
        return row


# ---- the run ---------------------------------------------------------------------------------------
def sitl_args(args: argparse.Namespace) -> list[str]:
    """The demo's loopback SITL, at ``--fps``, with the big pack and respawns."""
    return [*sitl_command(args.world, args.seed, args.api_port, args.video_port), "--fps", f"{args.fps:g}",
            "--battery-capacity-ah", f"{args.battery_ah:g}", "--on-collision", "respawn"]


def fly_args(args: argparse.Namespace, bag: Path) -> list[str]:
    seconds = args.minutes * 60.0
    return [sys.executable, "-m", "uav_oa.cli", "fly", "--url", f"udpin://127.0.0.1:{args.api_port}",
            "--video", f"jpeg+udp://127.0.0.1:{args.video_port}", "--policy", "darqn", "--duration", f"{seconds:g}",
            "--max-flight-time", f"{seconds + 60.0:g}", "--bag", str(bag), "--json", "--quiet"]


def wait_ready(sitl: Child, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and sitl.proc.poll() is None:
        if any(sitl.seen(m) is not None for m in READY_MARKERS):
            return True
        time.sleep(0.2)
    return False


def progress(t0: float, sampler: Sampler, fly: Child, sitl: Child, bench: BenchRounds) -> str:
    last = sampler.samples[-1] if sampler.samples else {}
    state = "avoiding" if fly.seen(AVOIDING_MARK) is not None else "starting"
    p99s = [r["p99_ms"] for r in bench.rounds]
    minutes, seconds = divmod(int(time.monotonic() - t0), 60)
    bench_text = f"bench rounds {len(p99s)}" + (f" (last p99 {p99s[-1]:.1f} ms)" if p99s else "")
    return (f"soak [{minutes:3d}:{seconds:02d}] fly {state}, RSS {last.get('fly_mb')} MB | sitl RSS "
            f"{last.get('sitl_mb')} MB | respawns {sitl.count(RESPAWN_MARK)}, crashes {sitl.count(COLLISION_TEXT)} | "
            f"{bench_text} | load {last.get('load_1min')}")


def fly_and_measure(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """Run SITL, flight, sampler and bench rounds; what happened (processes stopped on return)."""
    t0, wall_t0 = time.monotonic(), time.time()
    bench = BenchRounds(args.bench_world, args.bench_frames, 10, args.bench_threads)
    sitl = Child("sitl", sitl_args(args), out, [RESPAWN_MARK, COLLISION_TEXT, *READY_MARKERS])
    fly: Child | None = None
    sampler: Sampler | None = None
    try:
        if not wait_ready(sitl, 180.0):
            raise RuntimeError(f"the SITL did not come up (see {out / 'sitl.err.log'})")
        fly = Child("fly", fly_args(args, out / "bag"), out, [AVOIDING_MARK, "ending flight"])
        sampler = Sampler([fly, sitl], t0, args.sample_s)
        sampler.start()
        bench.prepare()
        _supervise(args, t0, fly, sitl, sampler, bench)
    finally:
        fly_rc = fly.stop(signal.SIGINT, 120.0) if fly is not None else None
        if sampler is not None:
            sampler.halt.set()
            sampler.join(timeout=30)
        sitl_rc = sitl.stop(signal.SIGTERM, 30.0)
    assert fly is not None and sampler is not None
    avoid_t, end_t = fly.seen(AVOIDING_MARK), fly.seen("ending flight")
    return {
        "wall_t0": wall_t0, "fly_rc": fly_rc, "sitl_rc": sitl_rc, "fly_summary": _json_line(fly.last_stdout),
        "fly_started_s": round(fly.started - t0, 2), "sitl_started_s": round(sitl.started - t0, 2),
        "avoidance_started_s": None if avoid_t is None else round(avoid_t - t0, 2),
        "avoidance_ended_s": None if end_t is None else round(end_t - t0, 2),
        "respawns": sitl.count(RESPAWN_MARK), "crashes": sitl.count(COLLISION_TEXT),
        "samples": sampler.samples, "bench_rounds": bench.rounds,
    }


def _supervise(args: argparse.Namespace, t0: float, fly: Child, sitl: Child, sampler: Sampler,
               bench: BenchRounds) -> None:
    """Until the flight ends: a progress line a minute, a bench round every ``bench_every_s`` of avoidance, and
    an operator stop (SIGINT: fly lands) if the flight overruns its duration by far."""
    seconds = args.minutes * 60.0
    every = min(args.bench_every_s, seconds / 4.0)
    next_progress, deadline, rounds_done = t0 + 60.0, t0 + seconds + 420.0, 0
    while fly.proc.poll() is None:
        now = time.monotonic()
        avoid_t = fly.seen(AVOIDING_MARK)
        if avoid_t is not None and fly.seen("ending flight") is None:
            due = avoid_t + (rounds_done + 1) * every
            if now >= due and now < avoid_t + seconds - 15.0:
                row = bench.round(now - t0)
                rounds_done += 1
                print(f"soak: bench round {rounds_done}: p99 {row['p99_ms']} ms ({row['seconds']} s)", flush=True)
        if now >= next_progress:
            print(progress(t0, sampler, fly, sitl, bench), flush=True)
            next_progress += 60.0
        if now >= deadline:
            print("soak: the flight overran; stopping it (it lands)", flush=True)
            fly.proc.send_signal(signal.SIGINT)
            deadline = math.inf
        if sitl.proc.poll() is not None:
            print(f"soak: the SITL exited ({sitl.proc.returncode}) mid-flight", flush=True)
            fly.proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.5)


def _json_line(line: str) -> dict[str, Any] | None:
    try:
        value = json.loads(line)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


# ---- the verdicts ----------------------------------------------------------------------------------
def rss_growth(samples: list[dict[str, Any]], name: str, started_s: float, ended_s: float | None) -> dict[str, Any]:
    """Growth of ``name``'s RSS from its first sample ``WARMUP_S`` after it started to its last one while the flight
    still avoided (landing and shutdown free memory), and the peak."""
    end = math.inf if ended_s is None else ended_s
    rows = [(r["t_s"], r[f"{name}_mb"]) for r in samples
            if r.get(f"{name}_mb") and started_s + WARMUP_S <= r["t_s"] <= end]
    if len(rows) < 2:
        return {"reference_mb": None, "last_mb": None, "growth_pct": None, "passed": False,
                "note": "fewer than two samples after the first minute"}
    t = np.array([r[0] for r in rows])
    mb = np.array([r[1] for r in rows])
    ref = float(mb[0])
    slope = float(np.polyfit(t, mb, 1)[0]) * 3600.0
    growth = 100.0 * (float(mb[-1]) - ref) / ref
    return {"reference_mb": ref, "reference_t_s": float(t[0]), "last_mb": float(mb[-1]), "last_t_s": float(t[-1]),
            "peak_mb": float(mb.max()), "growth_pct": round(growth, 2),
            "peak_growth_pct": round(100.0 * (float(mb.max()) - ref) / ref, 2),
            "trend_mb_per_hour": round(slope, 1), "passed": growth < RSS_GROWTH_LIMIT_PCT}


def bag_series(bag: Path) -> dict[str, Any]:
    """The decisions' latencies (the supervisor's zero setpoints, stamped at their own send time, left out) and
    the last battery state, read from the bag."""
    from rosbags.highlevel import AnyReader

    log_ns: list[int] = []
    lat_ms: list[float] = []
    battery: float | None = None
    with AnyReader([bag]) as reader:
        wanted = [c for c in reader.connections if c.topic in (topics.CMD_VEL.name, topics.BATTERY.name)]
        for conn, t_ns, raw in reader.messages(connections=wanted):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            if conn.topic == topics.BATTERY.name:
                battery = float(msg.percentage)
                continue
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            if stamp and t_ns > stamp:
                log_ns.append(t_ns)
                lat_ms.append((t_ns - stamp) * 1e-6)
    order = np.argsort(log_ns)
    return {"log_ns": np.asarray(log_ns, np.int64)[order], "latency_ms": np.asarray(lat_ms)[order],
            "battery_end": battery}


def _p99(values: npt.NDArray[np.float64]) -> float | None:
    return round(float(np.percentile(values, 99)), 3) if values.size else None


def last_window_p99(series: dict[str, Any], bench_spans: Sequence[Sequence[float]]) -> dict[str, Any]:
    """p99 of the decisions of the flight's last ``LAST_WINDOW_S``: all of them, and those made while no bench
    round ran (a round takes one of the two cores from the flight; the verdict uses these)."""
    t, lat = series["log_ns"], series["latency_ms"]
    if not lat.size:
        return {"p99_ms": None, "p99_ms_all": None, "decisions": 0, "window_s": 0.0}
    keep = t >= t[-1] - int(LAST_WINDOW_S * 1e9)
    during = np.zeros(t.size, bool)
    for start, end in bench_spans:
        during |= (t >= int(start * 1e9)) & (t <= int(end * 1e9))
    return {"p99_ms": _p99(lat[keep & ~during]), "p99_ms_all": _p99(lat[keep]),
            "p50_ms": round(float(np.median(lat[keep])), 3), "decisions": int(keep.sum()),
            "decisions_during_bench_rounds": int((keep & during).sum()),
            "window_s": round(float(t[-1] - t[keep][0]) * 1e-9, 1), "whole_flight_p99_ms": _p99(lat)}


def analyze(paths: Sequence[Path]) -> dict[str, Any]:
    """``uav-oa analyze PATHS --json`` in this process: exit status, the JSON (None if none) and the last error."""
    from uav_oa.cli import main

    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(["analyze", *map(str, paths), "--json"])
    except Exception as exc:  # a traceback is an unreadable segment too: keep going, say why
        return {"rc": None, "json": None, "error": f"{type(exc).__name__}: {exc}"}
    lines = out.getvalue().strip().splitlines()
    errors = [line for line in err.getvalue().splitlines() if "error" in line]
    return {"rc": rc, "json": _json_line(lines[-1]) if lines else None, "error": errors[-1] if errors else None}


def segments(bag: Path) -> list[Path]:
    """The bag's closed segments, in recording order (``<bag>_<index>.mcap``)."""
    def index(p: Path) -> int:
        match = re.search(r"_(\d+)\.(mcap|db3)$", p.name)
        return int(match.group(1)) if match else -1

    return sorted((p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")), key=index)


def check_segments(bag: Path) -> dict[str, Any]:
    rows = []
    for seg in segments(bag):
        result = analyze([seg])
        j = result["json"] or {}
        rows.append({"segment": seg.name, "readable": result["rc"] == 0 and bool(j), "error": result["error"],
                     "duration_s": j.get("duration_s"), "commands": j.get("commands"),
                     "latency_ms_p99": j.get("latency_ms_p99")})
    return {"count": len(rows), "unreadable": [r["segment"] for r in rows if not r["readable"]],
            "passed": bool(rows) and all(r["readable"] for r in rows), "segments": rows}


def verdicts(run: dict[str, Any], bag: Path) -> dict[str, Any]:
    series = bag_series(bag) if bag.exists() else {"log_ns": np.zeros(0, np.int64), "latency_ms": np.zeros(0),
                                                   "battery_end": None}
    flight = last_window_p99(series, [r["wall_span"] for r in run["bench_rounds"]])
    p99s = [r["p99_ms"] for r in run["bench_rounds"] if r["p99_ms"] is not None]
    spread = {"min_ms": min(p99s) if p99s else None, "max_ms": max(p99s) if p99s else None, "rounds": len(p99s)}
    inside = bool(p99s) and flight["p99_ms"] is not None and spread["min_ms"] <= flight["p99_ms"] <= spread["max_ms"]
    whole: dict[str, Any] = analyze([bag]) if bag.exists() else {"rc": None, "json": None, "error": "no bag"}
    whole_json: dict[str, Any] = whole["json"] or {}
    summary = run["fly_summary"] or {}
    return {
        "rss": {name: rss_growth(run["samples"], name, run[f"{name}_started_s"], run["avoidance_ended_s"])
                for name in ("fly", "sitl")},
        "latency": {"flight_last_5_min": flight, "bench_p99_spread": spread, "flight_p99_within_bench_spread": inside},
        "respawns": run["respawns"], "crashes": run["crashes"],
        "flight": {k: summary.get(k) for k in ("end_reason", "landed", "steps", "duration_s", "latency_ms_p99",
                                                 "collisions", "distance_m")},
        "battery_remaining_end": series["battery_end"],
        "segments": check_segments(bag) if bag.exists() else {"count": 0, "passed": False, "segments": []},
        "whole_bag": {"rc": whole["rc"], "error": whole["error"],
                      "metrics": {k: whole_json.get(k) for k in (
                          "duration_s", "camera_fps", "commands", "latency_ms_p99", "collisions", "energy_wh")}},
        "_series": series,
    }


# ---- output ----------------------------------------------------------------------------------------
def plot(run: dict[str, Any], result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_rss, ax_lat) = plt.subplots(2, 1, figsize=(11, 8), sharex=True)
    rows = run["samples"]
    for name in ("fly", "sitl"):
        pts = [(r["t_s"] / 60.0, r[f"{name}_mb"]) for r in rows if r.get(f"{name}_mb")]
        if pts:
            ax_rss.plot(*zip(*pts, strict=True), marker=".", label=f"uav-oa {name} (process tree)")
    ax_rss.set_ylabel("RSS (MB)")
    ax_rss.set_title("RSS every sample; growth judged from each process's first minute on")
    ax_rss.legend()
    series = result["_series"]
    if series["latency_ms"].size:
        t_min = (series["log_ns"] * 1e-9 - run["wall_t0"]) / 60.0  # bag time is wall-clock time
        lat = series["latency_ms"]
        ax_lat.plot(t_min, lat, ".", markersize=2, alpha=0.3, label="flight decisions (frame received -> command)")
        edges = np.arange(t_min[0], t_min[-1] + 0.5, 0.5)
        mids = [(a + b) / 2 for a, b in itertools.pairwise(edges) if ((t_min >= a) & (t_min < b)).any()]
        p99s = [np.percentile(lat[(t_min >= a) & (t_min < b)], 99) for a, b in itertools.pairwise(edges)
                if ((t_min >= a) & (t_min < b)).any()]
        ax_lat.plot(mids, p99s, "-", color="tab:blue", label="flight p99 per 30 s")
        window = result["latency"]["flight_last_5_min"]
        ax_lat.axvspan(t_min[-1] - window["window_s"] / 60.0, t_min[-1], alpha=0.1, color="tab:orange")
        ax_lat.axhline(window["p99_ms"], color="tab:orange",
                       label=f"flight p99, last 5 min, outside bench rounds: {window['p99_ms']} ms")
    for i, b in enumerate(run["bench_rounds"]):
        start, end = ((w - run["wall_t0"]) / 60.0 for w in b["wall_span"])
        ax_lat.axvspan(start, end, alpha=0.15, color="tab:green")
        ax_lat.plot([(start + end) / 2], [b["p99_ms"]], "s", color="tab:green",
                    label="bench pipeline in-process round (span), p99" if i == 0 else None)
    ax_lat.set_xlabel("minutes since the soak started")
    ax_lat.set_ylabel("latency (ms)")
    ax_lat.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report_lines(result: dict[str, Any]) -> list[str]:
    rss, lat = result["rss"], result["latency"]
    flight, spread = lat["flight_last_5_min"], lat["bench_p99_spread"]
    segs = result["segments"]
    lines = [f"soak: RSS {name}: {r['reference_mb']} -> {r['last_mb']} MB after the first minute, growth "
             f"{r['growth_pct']} % (peak {r.get('peak_growth_pct')} %, trend {r.get('trend_mb_per_hour')} MB/h): "
             f"{'PASS' if r['passed'] else 'FAIL'} (< {RSS_GROWTH_LIMIT_PCT:g} %)" for name, r in rss.items()]
    lines.append(f"soak: decision latency p99 over the flight's last {flight['window_s']} s "
                 f"({flight['decisions']} decisions, the {flight.get('decisions_during_bench_rounds')} made during "
                 f"bench rounds left out): {flight['p99_ms']} ms ({flight['p99_ms_all']} ms with them); bench "
                 f"pipeline rounds' p99 {spread['min_ms']}..{spread['max_ms']} ms ({spread['rounds']} rounds): "
                 f"{'PASS' if lat['flight_p99_within_bench_spread'] else 'FAIL'} (within)")
    lines.append(f"soak: respawns {result['respawns']}, crashes {result['crashes']}; flight {result['flight']}")
    lines.append(f"soak: battery at the end {result['battery_remaining_end']}")
    lines.append(f"soak: bag segments {segs['count']}, unreadable {segs.get('unreadable')}: "
                 f"{'PASS' if segs['passed'] else 'FAIL'}; whole bag {result['whole_bag']}")
    return lines


def passed(result: dict[str, Any]) -> bool:
    return (all(r["passed"] for r in result["rss"].values()) and result["latency"]["flight_p99_within_bench_spread"]
            and result["segments"]["passed"])


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0] if __doc__ else None)
    p.add_argument("--minutes", type=float, default=30.0, help="avoidance time of the flight (default 30)")
    p.add_argument("--out", type=Path, default=None, help="output folder, must not exist (default soak-<time>)")
    p.add_argument("--world", default="Env-5")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fps", type=float, default=30.0, help="the SITL camera's rate (default 30, its full rate)")
    p.add_argument("--battery-ah", type=float, default=12.0,
                   help="the SITL pack (default 12 Ah: the 20 %% floor after ~54 min at hover power)")
    p.add_argument("--sample-s", type=float, default=10.0, help="RSS sampling period")
    p.add_argument("--bench-every-s", type=float, default=180.0,
                   help="a bench round this often during avoidance (at most a quarter of the flight)")
    p.add_argument("--bench-frames", type=int, default=100, help="measured frames per bench round")
    p.add_argument("--bench-threads", type=int, default=1, help="torch threads of the rounds (bench's default)")
    p.add_argument("--bench-world", default="Env-6", help="world the rounds' frames are rendered from (bench's)")
    p.add_argument("--api-port", type=int, default=14670)
    p.add_argument("--video-port", type=int, default=5670)
    args = p.parse_args(argv)
    if not (args.minutes > 0 and math.isfinite(args.minutes)):
        p.error(f"--minutes must be > 0, got {args.minutes}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    out = args.out or Path(f"soak-{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=False)
    print(f"soak: {args.minutes:g} min in {args.world} at {args.fps:g} fps, {args.battery_ah:g} Ah, respawn; "
          f"output in {out}", flush=True)
    try:
        run = fly_and_measure(args, out)
    except RuntimeError as err:
        print(f"soak: {err}", file=sys.stderr)
        return 2
    print("soak: flight over; analysing the bag", flush=True)
    t_analysis = time.monotonic()
    result = verdicts(run, out / "bag")
    print(f"soak: analysed in {time.monotonic() - t_analysis:.0f} s", flush=True)
    plot(run, result, out / "soak.png")
    series = result.pop("_series")
    doc = {"args": {k: str(v) for k, v in vars(args).items()}, **run, **result,
           "passed": passed(result), "decisions_in_bag": int(series["latency_ms"].size)}
    (out / "soak.json").write_text(json.dumps(doc, indent=1, default=str))
    for line in report_lines(result):
        print(line, flush=True)
    print(f"soak: {'PASSED' if doc['passed'] else 'FAILED'}; {out / 'soak.json'}, {out / 'soak.png'}", flush=True)
    return 0 if doc["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())

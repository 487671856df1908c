"""``uav-oa bench pipeline`` on a short run: the contract keys are there and the figures are sane.

Speeds are never asserted (they are measured by the benchmark, on a shared machine); only that each
figure exists, is positive and finite, and that percentiles are ordered.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import pytest

from gcs_plugin.controllers import shipped_weights
from models.shipped import EXPORTS_DIR
from uav_oa.bench_pipeline import UNTRAINED, add_arguments, run


def _positive(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) and x > 0


@pytest.mark.timeout(120)
def test_short_run_reports_the_contract(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--frames", "20", "--warmup", "3", "--duration", "2", "--reference-seconds", "0.3",
                              "--rtp-port", "5634", "--json"])
    assert run(args) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    r = json.loads(lines[0])

    for key in ("latency_ms_p50", "latency_ms_p99", "perception_hz", "glass_to_command_ms_p50",
                "glass_to_command_ms_p99"):
        assert _positive(r[key]), key
    assert r["latency_ms_p99"] >= r["latency_ms_p50"]
    assert r["glass_to_command_ms_p99"] >= r["glass_to_command_ms_p50"]
    assert r["frames"] == 20 and r["threads"] == 1

    stages = r["stages_ms"]
    for name in ("depth", "observation", "control", "total"):
        assert _positive(stages[name]["p50"]) and stages[name]["p99"] >= stages[name]["p50"], name
    assert stages["total"]["p50"] >= stages["depth"]["p50"]  # the total contains the depth stage

    assert _positive(r["baseline"]["ms"])
    assert r["ratios"] and all(_positive(v) for v in r["ratios"].values())
    assert r["ratios"]["latency_p50_over_reference"] == pytest.approx(r["latency_ms_p50"] / r["baseline"]["ms"],
                                                                      rel=1e-2)
    assert set(r["goals"]) == {"p99_le_30ms", "perception_ge_30hz"}
    assert all(isinstance(v, bool) for v in r["goals"].values())
    assert r["goals"]["p99_le_30ms"] == (r["latency_ms_p99"] <= 30.0)

    rtp = r["rtp"]
    assert _positive(rtp["delivered_fps"]) and rtp["decisions"] > 0
    assert rtp["glass_to_command_ms"]["p50"] >= rtp["glass_to_receive_ms"]["p50"]
    expected = str(shipped_weights("darqn")) if shipped_weights("darqn").exists() else UNTRAINED
    assert r["control_weights"] == expected
    assert r["models_dir"] is None and "in_memory" not in r


@pytest.mark.timeout(180)
def test_models_dir_alternates_the_exports_with_the_in_memory_path(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--frames", "12", "--warmup", "2", "--rounds", "2", "--no-rtp", "--reference-seconds",
                              "0.3", "--models", str(EXPORTS_DIR), "--json"])
    assert run(args) == 0
    r = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert r["models_dir"] == str(EXPORTS_DIR) and r["rounds"] == 2 and r["frames"] == 12
    for path in (r, r["in_memory"]):
        assert _positive(path["latency_ms_p50"]) and path["latency_ms_p99"] >= path["latency_ms_p50"]
        assert len(path["rounds_p50_ms"]) == 2 and all(_positive(v) for v in path["rounds_p50_ms"])
        assert _positive(path["stages_ms"]["depth"]["p50"]) and _positive(path["stages_ms"]["control"]["p50"])
    assert r["in_memory"]["weights"][1].endswith("depth_g.pt") and r["depth_weights"] == str(EXPORTS_DIR)


def test_rejects_bad_options() -> None:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    with pytest.raises(ValueError, match="--frames"):
        run(parser.parse_args(["--frames", "0"]))

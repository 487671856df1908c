"""``uav-oa analyze`` as a command: --list, --json (last line), --report (a file, not stdout), --plots, --replay,
and user errors as one line with exit status 2."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import analysis_bags as ab
import numpy as np
import pytest

from flight.actions import Action
from uav_oa.analyze_cli import add_analyze_parser, main_analyze


def analyze(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    parser = argparse.ArgumentParser(prog="uav-oa")
    add_analyze_parser(parser.add_subparsers(dest="command", required=True))
    rc = main_analyze(parser.parse_args(["analyze", *argv]))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("cli")

    class Cycle:
        def __init__(self) -> None:
            self.k = 0

        def reset(self) -> None:
            self.k = 0

        def act(self, observation: object) -> Action:
            self.k += 1
            return Action.STRAIGHT if self.k % 4 else Action.LEFT

    ours = root / "ours"
    ab.our_flight(ours, lambda rgb: np.full(rgb.shape[:2], 3.0, np.float32), Cycle(), seconds=3.0)
    return {"mavros": ab.mavros_bag(root / "mavros.bag"), "ours": ours}


def test_list_prints_topics_types_counts_rates_and_span(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    rc, out, _ = analyze(["--list", str(bags["mavros"])], capsys)
    assert rc == 0
    lines = out.splitlines()
    assert lines[0].endswith("(19.000 s)")
    row = next(line for line in lines if line.startswith("/mavros/setpoint_velocity/cmd_vel"))
    assert row.split()[1:5] == ["geometry_msgs/msg/TwistStamped", str(ab.DECISIONS), "5.00", "Hz"]
    assert "0.000 .. 18.800 s" in row
    assert any(line.startswith("/mavros/altitude") and "mavros_msgs/msg/Altitude" in line for line in lines)


def test_json_is_the_last_line_and_the_report_goes_to_a_file(
    bags: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    report = tmp_path / "r" / "report.md"
    rc, out, _ = analyze([str(bags["mavros"]), "--json", "--report", str(report)], capsys)
    assert rc == 0
    result = json.loads(out.strip().splitlines()[-1])
    assert result["path_length_m"] == pytest.approx(ab.PATH_LENGTH_M)
    assert result["wobble_count"] == ab.WOBBLES
    assert result["energy_wh_per_m"] == pytest.approx(ab.ENERGY_WH / ab.PATH_LENGTH_M)
    assert result["duration_s"] == pytest.approx(19.0)
    assert result["topics"]["pose"] == "/mavros/local_position/pose"
    assert result["skipped"] == [] and result["collisions"] is None
    text = report.read_text()
    assert text.startswith("# Flight bag analysis") and "| path length | 15.000 m |" in text
    assert "# Flight bag analysis" not in out


def test_plots_and_replay_of_our_bag(bags: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plots = tmp_path / "plots"
    rc, out, err = analyze([str(bags["ours"]), "--json", "--plots", str(plots), "--frames", "0.5,1.5",
                            "--replay", "--policy", "straight", "--depth", "recorded", "--no-progress"], capsys)
    assert rc == 0, err
    result = json.loads(out.strip().splitlines()[-1])
    names = sorted(p.name for p in plots.iterdir())
    assert names == ["actions.png", "altitude_speed.png", "frames.png", "q_attention.png", "trajectory.png"]
    assert all((plots / n).read_bytes().startswith(b"\x89PNG") for n in names)
    assert sorted(Path(p).name for p in result["plots"]) == names
    rp = result["replay"]
    hist = result["action_histogram"]
    assert rp["decisions"] == 15 and rp["compared"] == 15
    assert rp["agreement_pct"] == pytest.approx(100 * hist["STRAIGHT"] / 15)
    assert rp["differences_total"] == hist["LEFT"] and rp["differences"][0]["recorded"] == "LEFT"
    assert result["latency_ms_p99"] == pytest.approx(15.0)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["{tmp}/missing.bag"], "missing.bag: no such file or folder"),
        (["{mavros}", "--topic", "battery=/camera/image_raw"], "which analyze cannot use as battery"),
        (["{mavros}", "--topic", "nonsense"], "expected KIND=NAME"),
        (["{mavros}", "--replay"], "--policy darqn needs --checkpoint"),
        (["{mavros}", "--replay", "--policy", "dqn", "--checkpoint", "{tmp}/none.pt"], "no such file"),
        (["{mavros}", "--frames", "a,b"], "expected comma-separated seconds"),
        (["{empty}"], "the bag holds no messages (empty bag)"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(
    argv: list[str], message: str, bags: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = ab.write_ros2(tmp_path / "empty", [("/odom", "nav_msgs/msg/Odometry", [])], "mcap")
    args = [a.format(tmp=tmp_path, mavros=bags["mavros"], empty=empty) for a in argv]
    rc, out, err = analyze(args, capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uav-oa analyze: error: ")
    assert message in lines[0]
    assert "Traceback" not in err and out == ""

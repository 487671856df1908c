"""Splitting real recordings by time, by order or by recording (never by random frame), and the guard that
keeps `depth evaluate --real` off the frames a checkpoint was fine-tuned on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from real_rgbd import INTR, write_pairs, write_tum
from rgbd_bags import rgbd_bag

from models.depth.errors import DepthInputError
from models.depth.real.kinds import open_source
from models.depth.real.split import (
    RealSplit,
    check_not_trained_on,
    parse_split,
    part_indices,
    split_sources,
    trained_recordings,
)

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real-rgbd"


@pytest.mark.parametrize(("text", "split"), [("time:0.5", RealSplit("time", 0.5)),
                                             ("order:0.25", RealSplit("order", 0.25)),
                                             ("recording", RealSplit("recording"))])
def test_split_texts(text: str, split: RealSplit) -> None:
    assert parse_split(text) == split and split.text == text


@pytest.mark.parametrize("text", ["random:0.5", "time", "time:1", "time:0", "order:x", "recording:0.5", "0.5"])
def test_bad_split_texts_are_one_clear_error(text: str) -> None:
    with pytest.raises(DepthInputError, match=rf"--split '{text}': "):
        parse_split(text)


def test_time_split_cuts_the_time_span_and_keeps_order(tmp_path: Path) -> None:
    src = open_source(f"tum:{write_tum(tmp_path / 'office', n=5)},{INTR}")  # stamps t0 + 0.1 k
    assert src.times() is not None
    assert part_indices(src, parse_split("time:0.45"), "train") == [0, 1]  # stamped before t0 + 0.18 s
    assert part_indices(src, parse_split("time:0.45"), "test") == [2, 3, 4]
    assert part_indices(src, parse_split("time:0.7"), "train") == [0, 1, 2]
    assert part_indices(src, parse_split("order:0.4"), "train") == [0, 1]
    assert part_indices(src, parse_split("recording"), "test") == [0, 1, 2, 3, 4]
    (test,) = split_sources([src], parse_split("time:0.45"), "test")
    assert len(test) == 3 and test.pair_name(0) == src.pair_name(2) and test.times() == src.times()[2:]
    assert np.array_equal(test.read(0).depth_m, src.read(2).depth_m, equal_nan=True)


def test_a_bag_splits_by_its_colour_stamps(tmp_path: Path) -> None:
    src = open_source(f"bag:{rgbd_bag(tmp_path / 'flight', n=4)}")  # colour stamped 0, 0.1, 0.2, 0.3 s
    times = src.times()
    assert times is not None and len(times) == 4 and times == sorted(times)
    assert part_indices(src, parse_split("time:0.45"), "train") == [0, 1]
    (test,) = split_sources([src], parse_split("time:0.45"), "test")
    assert [test.read(i).name for i in range(len(test))] == [src.pair_name(2), src.pair_name(3)]


def test_stamps_that_do_not_increase_are_not_times(tmp_path: Path) -> None:
    """As in a recording whose 'timestamps' are per-frame intervals: a time split would interleave the parts."""
    root = write_tum(tmp_path / "office", n=4)
    lines = (root / "associations.txt").read_text().splitlines()
    (root / "associations.txt").write_text("\n".join([lines[0], lines[2], lines[1], lines[3]]) + "\n")
    src = open_source(f"tum:{root},{INTR}")
    with pytest.raises(DepthInputError, match=r"associations.txt: the colour timestamps do not increase down the "
                                              r"list \(pair 3, .*--split order:F"):
        part_indices(src, parse_split("time:0.5"), "train")
    assert part_indices(src, parse_split("order:0.5"), "train") == [0, 1]


def test_a_split_needs_both_parts_and_times_where_it_cuts_by_time(tmp_path: Path) -> None:
    pairs = open_source(f"pairs:{write_pairs(tmp_path / 'p', ('a', 'b'))},{INTR}")
    with pytest.raises(DepthInputError, match="pairs sources record no timestamps; split by order"):
        part_indices(pairs, parse_split("time:0.5"), "train")
    with pytest.raises(DepthInputError, match=r"--split order:0.1 leaves 0 of its 2 pairs to train"):
        part_indices(pairs, parse_split("order:0.1"), "train")


def test_the_guard_refuses_frames_a_checkpoint_trained_on(tmp_path: Path) -> None:
    office = write_tum(tmp_path / "office", n=4)
    other = write_pairs(tmp_path / "other")
    trained = trained_recordings([f"tum:{office},{INTR}"])
    sources = [open_source(f"tum:{office},{INTR}"), open_source(f"{other},{INTR}")]
    split = parse_split("time:0.5")
    check_not_trained_on(sources, trained, split, split, "test", "ft.pt")  # the held-out half: fine
    with pytest.raises(DepthInputError, match=r"ft.pt was fine-tuned on tum:.*office \(--split time:0.5\); score "
                                              r"its held-out pairs only: --split time:0.5 --part test"):
        check_not_trained_on(sources, trained, split, None, "test", "ft.pt")
    with pytest.raises(DepthInputError, match="--part test"):
        check_not_trained_on(sources, trained, split, split, "train", "ft.pt")
    with pytest.raises(DepthInputError, match="--part test"):
        check_not_trained_on(sources, trained, split, parse_split("time:0.3"), "test", "ft.pt")
    with pytest.raises(DepthInputError, match="every pair, --split recording"):
        check_not_trained_on(sources, trained, parse_split("recording"), None, "test", "ft.pt")
    check_not_trained_on(sources[1:], trained, parse_split("recording"), None, "test", "ft.pt")  # another recording


@pytest.mark.skipif(not (REAL / "realsense-office").is_dir(), reason="the real RGB-D development set is not here")
def test_the_real_office_recording_splits_by_its_order_not_its_stamps() -> None:
    """Its associations.txt holds per-frame intervals where the stamps belong; its list is in frame order."""
    src = open_source(f"tum:{REAL / 'realsense-office'},scale=1000,intrinsics=615,615,320,240")
    with pytest.raises(DepthInputError, match="timestamps do not increase"):
        part_indices(src, parse_split("time:0.5"), "train")
    train = part_indices(src, parse_split("order:0.5"), "train")
    test = part_indices(src, parse_split("order:0.5"), "test")
    assert (len(train), len(test)) == (48, 49) and max(train) < min(test)
    names = [src.pair_name(i) for i in range(len(src))]
    assert names == sorted(names)  # rgb00002 ... rgb00194: the list is the capture order

"""`uav-oa depth compare`: the shipping rule's parts 1 and 2 (real pairs rise; the simulated test worlds within
the paired standard error), from per-view delta1 of two real generators on the same views."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from real_rgbd import INTR, write_pairs

from models.depth.checkpoint import generator_checkpoint, generator_from_checkpoint, load_checkpoint, save_atomic
from models.depth.compare import paired_delta1, paired_per_world, score_views, view_hits
from models.depth.dataset import SplitWriter, load_split
from models.depth.networks import GeneratorConfig, UNetGenerator
from uav_oa.cli import main

torch.set_num_threads(1)


def test_view_hits_count_what_the_pooled_metrics_count() -> None:
    true = np.array([[[1.0, 2.0], [np.inf, 20.0]], [[1.0, 1.0], [1.0, 0.1]]])
    pred = np.array([[[1.1, 3.0], [5.0, 5.0]], [[0.0, np.nan], [1.2, 1.0]]])
    hits, pixels = view_hits(pred, true)
    # view 0: 2 scored (inf and 20 m are out), 1.1/1 hits, 3/2 misses; view 1: 3 scored, 0 -> 0.3 and NaN -> 10 miss
    np.testing.assert_array_equal(pixels, [2, 3])
    np.testing.assert_array_equal(hits, [1, 1])


def test_paired_rule_is_one_standard_error_of_the_per_view_differences() -> None:
    pixels = np.full(4, 10.0)
    ref = (np.array([5.0, 6.0, 7.0, 8.0]), pixels)
    same = paired_delta1(ref, ref)
    assert (same.mean_view_diff, same.se, same.within) == (0.0, 0.0, True)
    lower = paired_delta1(ref, (ref[0] - np.array([1.0, 0.0, 1.0, 0.0]), pixels))
    # differences -0.1, 0, -0.1, 0: mean -0.05, sd 0.0577, se 0.0289 -> lower by more than one se
    assert lower.mean_view_diff == pytest.approx(-0.05) and lower.se == pytest.approx(0.057735 / 2, rel=1e-4)
    assert not lower.within and lower.as_dict()["within"] is False
    noisy = paired_delta1(ref, (ref[0] + np.array([-3.0, 3.0, -2.0, 1.0]), pixels))  # mean -0.025, se 0.065
    assert noisy.mean_view_diff < 0 and noisy.within
    with pytest.raises(ValueError, match="same views"):
        paired_delta1(ref, (ref[0], pixels + 1))


def _generator(path: Path, seed: int) -> Path:
    torch.manual_seed(seed)
    return save_atomic(generator_checkpoint(UNetGenerator(GeneratorConfig(input_size=32, base_filters=4)),
                                            {"seed": seed}, half=True), path)


def test_the_per_world_test_names_a_world_that_falls_behind_a_pooled_rise() -> None:
    """Two worlds of four views: the candidate gains 0.3 a view in one and loses 0.1 in the other; pooled it
    rises, and the falling world is named."""
    split = SimpleNamespace(world=np.array([0, 0, 0, 0, 1, 1, 1, 1]), manifest={"worlds": ["Env-1", "Env-6"]})
    pixels = np.full(8, 10.0)
    ref = (np.array([5.0, 5, 5, 5, 6, 6, 6, 6]), pixels)
    cand = (np.array([8.0, 8, 8, 8, 5, 5, 4.5, 5.5]), pixels)
    pooled = paired_delta1(ref, cand)
    each = paired_per_world(split, ref, cand)  # type: ignore[arg-type]
    assert pooled.within and pooled.mean_view_diff > 0
    assert each["Env-1"].within and not each["Env-6"].within
    assert each["Env-6"].mean_view_diff == pytest.approx(-0.1)


def test_compare_cli_scores_both_generators_on_the_same_views(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(0)
    with SplitWriter(tmp_path / "data" / "test", "test", ("Env-1", "Env-2")) as w:
        for k in range(6):
            w.add(rng.integers(0, 255, (32, 32, 3), dtype=np.uint8), rng.uniform(0.5, 9.0, (32, 32)), world=k % 2)
    a, b = _generator(tmp_path / "a.pt", 0), _generator(tmp_path / "b.pt", 1)
    real = f"{write_pairs(tmp_path / 'room')},{INTR}"
    assert main(["depth", "compare", str(b), "--against", str(a), "--data", str(tmp_path / "data"), "--real", real,
                 "--json"]) == 0
    out = capsys.readouterr()
    result = json.loads(out.out)
    sim = result["simulated"]
    assert sim["views"] == 6 and set(sim["worlds"]["candidate"]) == {"Env-1", "Env-2"}
    assert sim["within"] == (sim["mean_view_diff"] >= -sim["se"])
    split = load_split(tmp_path / "data" / "test")
    for key, path in (("against", a), ("candidate", b)):
        hits, pixels = score_views(generator_from_checkpoint(load_checkpoint(path), str(path)), split)
        assert sim[key] == pytest.approx(hits.sum() / pixels.sum())
    assert result["real"]["pairs"] == 2 and isinstance(result["real"]["rises"], bool)
    assert "2. test (6 views)" in out.err and "part 3: uav-oa eval --policy darqn" in out.err
    for world, t in sim["worlds"]["paired"].items():  # each world alone, on its own three views
        assert t["views"] == 3 and t["against"] == pytest.approx(sim["worlds"]["against"][world])
        assert (world in sim["worlds_lower"]) == (not t["within"])
    assert "per world (paired difference, standard error): Env-1 " in out.err
    assert main(["depth", "compare", str(b), "--against", str(b), "--data", str(tmp_path / "data"), "--json"]) == 0
    same = json.loads(capsys.readouterr().out)["simulated"]
    assert (same["mean_view_diff"], same["within"]) == (0.0, True)  # a generator against itself
    assert same["worlds_lower"] == [] and set(same["worlds"]["paired"]) == {"Env-1", "Env-2"}
    assert main(["depth", "compare", str(b)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing to compare on" in err[0]

"""Depth training: a tiny run lowers L1, exact resume, fine-tuning freezes the encoder, shipping."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from models.depth.checkpoint import load_checkpoint
from models.depth.dataset import SplitWriter, load_split
from models.depth.errors import DepthCheckpointError, DepthDatasetError
from models.depth.evaluate import evaluate_generator
from models.depth.networks import DiscriminatorConfig, GeneratorConfig, UNetGenerator
from models.depth.train import (
    TrainConfig,
    _train_command,
    learning_rate,
    ship_generator,
    train,
    training_losses,
)

torch.set_num_threads(1)
GCFG = GeneratorConfig(input_size=32, base_filters=8)
DCFG = DiscriminatorConfig(base_filters=4)


def _synthetic(split_dir: Path, n: int, seed: int, worlds: tuple[str, ...] = ("Synthetic",),
               labels: bool = False) -> Path:
    """Smooth random images whose brightness encodes (log) depth: a mapping a tiny U-Net learns fast;
    ``labels``: the far half of each view labelled wall, the rest floor (sim.surfaces)."""
    rng = np.random.default_rng(seed)
    with SplitWriter(split_dir, split_dir.name, worlds) as w:
        for _ in range(n):
            g = cv2.resize(rng.uniform(0.0, 1.0, (4, 4)).astype(np.float32), (32, 32), interpolation=cv2.INTER_CUBIC)
            g = np.clip(g, 0.0, 1.0)
            depth = 0.3 * (10.0 / 0.3) ** g
            tint = rng.uniform(0.6, 1.0, 3)
            rgb = np.clip(g[..., None] * tint * 255.0, 0, 255).astype(np.uint8)
            surface = np.where(g > 0.5, 3, 1).astype(np.uint8) if labels else None
            w.add(rgb, depth.astype(np.float32), surface=surface)
    return split_dir


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("synthetic")
    _synthetic(root / "train", 64, 0)
    _synthetic(root / "val", 16, 1)
    return root


def _cfg(data: Path, run: Path, steps: int, **kw: object) -> TrainConfig:
    base: dict[str, object] = dict(data_dir=str(data), run_dir=str(run), max_steps=steps, budget_s=600.0,
                                   checkpoint_every_s=600.0, log_every=5, batch_size=8, val_limit=16)
    base.update(kw)
    return TrainConfig(**base)  # type: ignore[arg-type]


def test_tiny_training_lowers_l1(data: Path, tmp_path: Path) -> None:
    torch.manual_seed(0)
    before = evaluate_generator(UNetGenerator(GCFG), load_split(data / "val"))["l1"]
    res = train(_cfg(data, tmp_path / "run", 60, lr=1e-3), GCFG, DCFG, progress=False)
    assert res.step == 60
    assert res.val["l1"] < 0.6 * before
    assert (tmp_path / "run" / "samples" / "latest.png").is_file()
    grid = cv2.imread(str(tmp_path / "run" / "samples" / "latest.png"))
    assert grid is not None
    assert grid.shape[1] == 3 * 32  # RGB | predicted | true
    ckpt = torch.load(res.last, weights_only=True)  # plain tensors and primitives only
    assert ckpt["kind"] == "train" and ckpt["step"] == 60
    assert training_losses(ckpt["history"])["l1"] < 1.0
    lines = (tmp_path / "run" / "log.jsonl").read_text().splitlines()
    assert any('"event": "eval"' in line for line in lines) and len(lines) >= 12


def test_resume_is_exact(data: Path, tmp_path: Path) -> None:
    train(_cfg(data, tmp_path / "a", 6), GCFG, DCFG, progress=False)
    train(_cfg(data, tmp_path / "b", 3), GCFG, DCFG, progress=False)
    res = train(_cfg(data, tmp_path / "b", 6), GCFG, DCFG, progress=False)  # resumes b/last.pt at step 3
    assert res.step == 6
    a = torch.load(tmp_path / "a" / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "b" / "last.pt", weights_only=True)
    for part in ("generator", "discriminator"):
        for k, v in a[part].items():
            assert torch.equal(v, b[part][k]), f"{part}.{k} differs after resume"
    assert torch.equal(a["opt_g"]["state"][0]["exp_avg"], b["opt_g"]["state"][0]["exp_avg"])
    assert torch.equal(a["torch_rng"], b["torch_rng"])


def test_learning_rate_schedule() -> None:
    assert learning_rate(2e-4, 50.0, 100.0, None) == 2e-4  # constant without a decay
    assert learning_rate(2e-4, 40.0, 100.0, 0.5) == 2e-4  # first half: the base rate
    assert learning_rate(2e-4, 75.0, 100.0, 0.5) == pytest.approx(1e-4)  # halfway down
    assert learning_rate(2e-4, 100.0, 100.0, 0.5) == 0.0
    assert learning_rate(2e-4, 150.0, 100.0, 0.5) == 0.0  # past the budget: never negative
    with pytest.raises(ValueError, match="lr_decay_start"):
        TrainConfig(lr_decay_start=1.0)
    with pytest.raises(ValueError, match="not both"):
        TrainConfig(finetune_from="a.pt", init_from="b.pt")


def test_near_weight_changes_the_training_and_is_recorded(data: Path, tmp_path: Path) -> None:
    plain = train(_cfg(data, tmp_path / "plain", 4, seed=3), GCFG, DCFG, progress=False).last
    near = train(_cfg(data, tmp_path / "near", 4, seed=3, near_weight=3.0, near_depth_m=1.0), GCFG, DCFG,
                 progress=False).last
    a, b = torch.load(plain, weights_only=True), torch.load(near, weights_only=True)
    assert b["train_config"]["near_weight"] == 3.0 and b["train_config"]["near_depth_m"] == 1.0
    assert any(not torch.equal(v, b["generator"][k]) for k, v in a["generator"].items())  # the loss saw it
    assert "--near-weight 3 --near-depth-m 1" in _train_command(b["train_config"])
    assert "--near-weight" not in _train_command(a["train_config"])
    with pytest.raises(ValueError, match="near_weight"):
        TrainConfig(near_weight=-1.0)


def test_init_from_a_shipped_generator_trains_every_layer(data: Path, tmp_path: Path) -> None:
    src = train(_cfg(data, tmp_path / "src", 4), GCFG, DCFG, progress=False).last
    shipped = ship_generator(src, tmp_path / "g.pt")  # fp16, no discriminator
    start = load_checkpoint(shipped)["generator"]
    res = train(_cfg(data, tmp_path / "more", 5, init_from=str(shipped), lr=1e-3, lr_decay_start=0.5),
                GeneratorConfig(input_size=64, base_filters=4), DCFG, progress=False)
    ckpt = torch.load(res.last, weights_only=True)
    assert ckpt["generator_config"]["input_size"] == 32  # the architecture comes from the file
    after = ckpt["generator"]
    changed = [k for k in start if start[k].is_floating_point() and not torch.equal(start[k].float(), after[k])]
    assert any(k.startswith("down.") for k in changed) and any(k.startswith("up.") for k in changed)
    lrs = [h["lr"] for h in ckpt["history"] if h.get("event") == "train"]
    assert lrs and all(0.0 <= lr <= 1e-3 for lr in lrs)
    # the first steps, before any training, are near the file's weights: init really loaded them
    w = "down.0.weight" if "down.0.weight" in start else next(k for k in start if k.startswith("down."))
    drift = (after[w] - start[w].float()).abs().max()
    assert drift < (after[w] - UNetGenerator(GCFG).state_dict()[w]).abs().max()


def test_finetune_leaves_frozen_weights_bit_identical(data: Path, tmp_path: Path) -> None:
    src = train(_cfg(data, tmp_path / "src", 4), GCFG, DCFG, progress=False).last
    before = torch.load(src, weights_only=True)["generator"]
    res = train(_cfg(data, tmp_path / "ft", 5, finetune_from=str(src), lr=1e-3), progress=False)
    after = torch.load(res.last, weights_only=True)["generator"]
    enc = [k for k in before if k.startswith("down.")]
    dec = [k for k in before if k.startswith("up.") and before[k].is_floating_point()]
    assert enc and dec
    for k in enc:  # weights and BatchNorm statistics alike
        assert torch.equal(before[k], after[k]), f"frozen {k} changed"
    assert any(not torch.equal(before[k], after[k]) for k in dec)
    # resuming the fine-tuning run keeps the encoder frozen too
    res2 = train(_cfg(data, tmp_path / "ft", 7), progress=False)
    again = torch.load(res2.last, weights_only=True)["generator"]
    assert res2.step == 7 and all(torch.equal(before[k], again[k]) for k in enc)


def test_test_worlds_are_never_trained_on(data: Path, tmp_path: Path) -> None:
    _synthetic(tmp_path / "leak", 8, 2, worlds=("Env-1",))
    cfg = _cfg(data, tmp_path / "run", 2, train_split=str(tmp_path / "leak"))
    with pytest.raises(DepthDatasetError, match="Env-1"):
        train(cfg, GCFG, DCFG, progress=False)


def test_ship_writes_a_small_fp16_generator(data: Path, tmp_path: Path) -> None:
    src = train(_cfg(data, tmp_path / "run", 2), GCFG, DCFG, progress=False).last
    out = ship_generator(src, tmp_path / "depth_g.pt")
    ckpt = load_checkpoint(out, kinds=("generator",))
    assert ckpt["meta"]["step"] == 2 and ckpt["meta"]["seed"] == 0 and "uav-oa train depth" in ckpt["meta"]["command"]
    assert all(v.dtype == torch.float16 for v in ckpt["generator"].values() if v.is_floating_point())
    with pytest.raises(DepthCheckpointError, match="kind"):
        load_checkpoint(out, kinds=("train",))


def test_evaluate_writes_the_papers_table(data: Path, tmp_path: Path) -> None:
    import json

    from models.depth.evaluate import EvalConfig, evaluate, markdown, write_report

    root = tmp_path / "data"
    root.mkdir()
    for name in ("train", "val"):
        (root / name).symlink_to(data / name)
    _synthetic(root / "shift_test", 8, 3)
    _synthetic(root / "test", 8, 4, worlds=("Env-1", "Env-2"), labels=True)
    src = train(_cfg(root, tmp_path / "run", 3), GCFG, DCFG, progress=False).last
    result = evaluate(EvalConfig(checkpoint=str(src), finetuned=None, data_dir=str(root), threads=1), progress=False)
    rows = result["table"]
    assert [r["testing_set"] for r in rows] == ["Depth-* held-out views", "Shift-* held-out views",
                                                "Shift-* held-out views"]
    assert rows[0]["test"]["cgan"] > 0 and rows[0]["train_l1"] is not None and rows[2]["test"] is None
    assert set(result["test_worlds"]["depth"]) == {"Env-1", "all"}  # every synthetic pair is world 0
    assert result["baselines"]["test"]["mean_image"]["n_valid"] > 0
    md, js = write_report(result, tmp_path / "eval")
    assert "| Training set | Testing set |" in md.read_text() and "n/a" in markdown(result)
    assert json.loads(js.read_text())["table"][1]["training_set"] == "Depth-* (same training)"
    env = result["test_worlds"]["depth"]["all"]  # the labelled test split: where the error lies, by surface
    assert 0 < env["delta1_by_surface"]["wall"]["share"] < 1 and env["wall_filled"]["views"] >= 0
    assert "wall-filled views" in md.read_text() and "their ceiling" in md.read_text()
    assert "ceiling" in env["all_wall"]  # over all views only: one world's few walls can beat it by luck
    assert "ceiling" not in result["test_worlds"]["depth"]["Env-1"]["all_wall"]
    assert result["table"][0]["test"]["wall_filled"] is None  # the unlabelled held-out split
    # the sample grid: one row (RGB | predicted | true) per test world present, read back as an image
    import cv2

    from models.depth.evaluate import write_test_world_samples

    png = write_test_world_samples(EvalConfig(checkpoint=str(src), finetuned=None, data_dir=str(root),
                                              out_dir=str(tmp_path / "eval")))
    img = cv2.imread(str(png))
    size = load_split(root / "test").rgb.shape[1]
    assert img is not None and img.shape == (size, 3 * size, 3)  # all synthetic pairs are world 0: one row

"""`uav-oa train depth --finetune --real`: real pairs in the network's camera, the encoder frozen (or not), an
exact resume, and `depth evaluate --real --split ... --part test` on the held-out part only."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from real_rgbd import INTR, write_tum

from flight.camera import CameraModel
from models.depth.checkpoint import generator_checkpoint, load_checkpoint, save_atomic
from models.depth.dataset import SplitWriter
from models.depth.networks import GeneratorConfig, UNetGenerator
from models.depth.real.training_pairs import real_parts
from models.depth.train import TrainConfig, _training_data, real_pair_depth, train
from models.shipped import DEPTH_NAME, shipped_weights
from uav_oa.cli import build_parser, main

torch.set_num_threads(1)
GCFG = GeneratorConfig(input_size=32, base_filters=4)
REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real-rgbd"


@pytest.fixture(scope="module")
def generator_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A generator file as shipped (fp16 weights, no discriminator)."""
    torch.manual_seed(0)
    return save_atomic(generator_checkpoint(UNetGenerator(GCFG), {"seed": 0}, half=True),
                       tmp_path_factory.mktemp("shipped") / "depth_g.pt")


@pytest.fixture(scope="module")
def office(tmp_path_factory: pytest.TempPathFactory) -> str:
    """Six TUM pairs stamped 0.1 s apart: time:0.5 trains the first three."""
    return f"tum:{write_tum(tmp_path_factory.mktemp('real') / 'office', n=6)},{INTR}"


def _cfg(generator_file: Path, office: str, run: Path, steps: int, **kw: object) -> TrainConfig:
    base: dict[str, object] = dict(run_dir=str(run), finetune_from=str(generator_file), real=(office,),
                                   real_split="time:0.5", max_steps=steps, budget_s=600.0, checkpoint_every_s=600.0,
                                   log_every=2, batch_size=4)
    base.update(kw)
    return TrainConfig(**base)  # type: ignore[arg-type]


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return {k: v.float() for k, v in torch.load(path, weights_only=True)["generator"].items() if v.is_floating_point()}


def test_real_pairs_are_the_training_part_in_the_networks_camera(office: str) -> None:
    train_set, fit = real_parts([office], "time:0.5", 32)
    assert train_set.rgb.shape == (6, 32, 32, 3) and fit.rgb.shape == (3, 32, 32, 3)  # 3 pairs, each mirrored
    assert np.array_equal(train_set.rgb[1], train_set.rgb[0][:, ::-1])
    assert train_set.valid is not None and fit.valid is not None
    # a 56-degree camera fills the centre of the 90-degree input: the frame around it is not depth
    assert not train_set.valid[:, 0, 0].any() and train_set.valid[:, 16, 16].all()
    assert (train_set.depth_mm[~train_set.valid] == 0).all()
    assert np.allclose(fit.depth_mm[:, 16, 16], [1000, 2000, 3000])  # pairs 0, 1, 2: 1, 2, 3 m


def test_finetune_freezes_the_encoder_and_resumes_exactly(generator_file: Path, office: str, tmp_path: Path) -> None:
    start = _weights(generator_file)
    part = train(_cfg(generator_file, office, tmp_path / "a", 3), progress=False)
    assert part.step == 3
    resumed = train(_cfg(generator_file, office, tmp_path / "a", 6), progress=False)
    straight = train(_cfg(generator_file, office, tmp_path / "b", 6), progress=False)
    a, b = _weights(resumed.last), _weights(straight.last)
    assert all(torch.equal(a[k], b[k]) for k in a)  # the resumed run is the straight run, bit for bit
    enc = [k for k in start if k.startswith("down.")]
    dec = [k for k in start if k.startswith("up.")]
    assert enc and all(torch.equal(start[k], a[k]) for k in enc)  # weights and BatchNorm statistics
    assert any(not torch.equal(start[k], a[k]) for k in dec)
    ckpt = load_checkpoint(resumed.last)
    assert ckpt["train_config"]["real"] == [office] and ckpt["train_config"]["real_split"] == "time:0.5"
    evals = [h for h in ckpt["history"] if h.get("event") == "eval"]
    assert evals and evals[-1]["split"] == "real-train (time:0.5, fit)" and evals[-1]["n_images"] == 3


def test_freeze_none_trains_the_encoder_too(generator_file: Path, office: str, tmp_path: Path) -> None:
    start = _weights(generator_file)
    res = train(_cfg(generator_file, office, tmp_path / "all", 3, freeze="none", lr=1e-3), progress=False)
    after = _weights(res.last)
    assert any(not torch.equal(start[k], after[k]) for k in start if k.startswith("down."))


def test_cli_finetunes_then_scores_only_the_held_out_part(generator_file: Path, office: str, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    assert build_parser().parse_args(["train", "depth", "--finetune", "--real", office]).finetune == \
        shipped_weights(DEPTH_NAME)  # --finetune alone: the shipped generator
    assert main(["train", "depth", "--finetune", str(generator_file), "--real", office, "--split", "time:0.5",
                 "--run-dir", str(run), "--max-steps", "2", "--batch", "4", "--no-progress", "--json"]) == 0
    capsys.readouterr()
    ckpt, out = str(run / "last.pt"), str(tmp_path / "eval")
    assert main(["depth", "evaluate", "--real", office, "--checkpoint", ckpt, "--out", out, "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("uav-oa: error: ") and "--split time:0.5 --part test" in err[0]
    assert main(["depth", "evaluate", "--real", office, "--checkpoint", ckpt, "--split", "time:0.5", "--part", "train",
                 "--out", out, "--json"]) == 2
    capsys.readouterr()
    assert main(["depth", "evaluate", "--real", office, "--checkpoint", ckpt, "--split", "time:0.5", "--part", "test",
                 "--out", out, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["pairs"] == 3  # pairs 3, 4, 5: stamped in the second half
    assert main(["train", "depth", "--real", office, "--run-dir", str(tmp_path / "x")]) == 2
    assert "add --finetune" in capsys.readouterr().err


def _sim_split(root: Path, n: int) -> Path:
    """A simulated training split of two worlds: a 32 px view at 5 m everywhere, a quarter of each masked."""
    valid = np.ones((32, 32), np.uint8)
    valid[:8] = 0  # not seen (a narrow camera's frame, as a randomised split stores it)
    with SplitWriter(root / "train", "train", ("Depth-01", "Depth-02")) as w:
        for k in range(n):
            w.add(np.full((32, 32, 3), 40 + k, np.uint8), np.full((32, 32), 5.0, np.float32), world=k % 2,
                  extra={"valid": valid})
    return root


def test_mixed_finetune_draws_each_batch_from_real_and_simulated_pairs(generator_file: Path, office: str,
                                                                       tmp_path: Path) -> None:
    data = _sim_split(tmp_path / "sim", 20)
    cfg = _cfg(generator_file, office, tmp_path / "mix", 3, mix_sim=0.5, data_dir=str(data), train_split="train")
    both, sizes, fit, _ = _training_data(cfg, GCFG)
    assert sizes == (6, 20) and len(both.rgb) == 26 and len(fit.rgb) == 3  # checkpoints score the real part only
    assert both.manifest["worlds"][-2:] == ["Depth-01", "Depth-02"] and set(both.world[6:].tolist()) == {1, 2}
    assert both.valid is not None and not both.valid[6:, :8].any() and both.valid[6:, 8:].all()
    part = train(cfg, progress=False)
    resumed = train(replace(cfg, max_steps=5), progress=False)
    straight = train(replace(cfg, run_dir=str(tmp_path / "mix2"), max_steps=5), progress=False)
    a, b = _weights(resumed.last), _weights(straight.last)
    assert part.step == 3 and all(torch.equal(a[k], b[k]) for k in a)
    tc = load_checkpoint(resumed.last)["train_config"]
    assert (tc["mix_sim"], tc["mix_limit"], tc["train_split"]) == (0.5, 4000, "train")
    with pytest.raises(ValueError, match="mix_sim mixes simulated pairs into real ones"):
        TrainConfig(mix_sim=0.5)


@pytest.mark.skipif(not (REAL / "realsense-office").is_dir(), reason="the real RGB-D development set is not here")
def test_the_real_office_first_half_as_training_pairs() -> None:
    src = f"tum:{REAL / 'realsense-office'},scale=1000,intrinsics=615,615,320,240"
    train_set, fit = real_parts([src], "order:0.5", 128, CameraModel())
    assert len(fit.rgb) == 48 and len(train_set.rgb) == 96
    assert fit.valid is not None
    seen = fit.valid.mean()
    assert 0.15 < seen < 0.28  # the 55 x 43 deg image fills 27 % of the 90 x 74 deg input; holes are masked
    depth_m = fit.depth_mm[fit.valid] / 1000.0
    assert 0.3 <= np.median(depth_m) <= 9.0


def test_the_discriminator_never_sees_unknown_depth_as_far() -> None:
    y, fake = torch.full((1, 1, 2, 2), 0.5), torch.full((1, 1, 2, 2), -0.25)
    seen = torch.tensor([[[[1.0, 0.0], [1.0, 1.0]]]])
    assert real_pair_depth(y, fake, seen).flatten().tolist() == [0.5, -0.25, 0.5, 0.5]
    assert real_pair_depth(y, fake, None) is y

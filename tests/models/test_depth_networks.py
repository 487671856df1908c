"""Depth networks: shapes, receptive field, output scaling, the paper-size reference."""

from __future__ import annotations

import math

import pytest
import torch

from models.depth.errors import DepthInputError
from models.depth.networks import (
    DepthScaling,
    DiscriminatorConfig,
    GeneratorConfig,
    PatchDiscriminator,
    UNetGenerator,
    denormalize_depth,
    normalize_depth,
    parameter_count,
    reference_generator_config,
)

torch.set_num_threads(1)


def test_generator_shapes_and_range() -> None:
    gen = UNetGenerator(GeneratorConfig(input_size=64, base_filters=8)).eval()
    assert gen.config.downs == 6 and len(gen.down) == 6 and len(gen.up) == 6
    with torch.no_grad():
        out = gen(torch.rand(2, 3, 64, 64) * 2 - 1)
        depth = gen.predict_depth(torch.rand(2, 3, 64, 64) * 2 - 1)
    assert out.shape == (2, 1, 64, 64)
    assert float(out.abs().max()) < 1.0  # tanh
    assert depth.shape == (2, 64, 64)
    assert float(depth.min()) >= 0.3 - 1e-6 and float(depth.max()) <= 10.0 + 1e-5


def test_default_generator_is_the_128_px_32_filter_unet() -> None:
    gen = UNetGenerator()
    assert gen.config.input_size == 128 and gen.config.base_filters == 32 and gen.config.downs == 7
    # pix2pix unet_128: dropout in the two 8*ngf levels below the innermost
    n_dropout = sum(isinstance(m, torch.nn.Dropout) for m in gen.up.modules())
    assert n_dropout == 2
    with torch.no_grad():
        assert gen.eval()(torch.zeros(1, 3, 128, 128)).shape == (1, 1, 128, 128)


def test_wrong_input_shape_is_a_clear_error() -> None:
    gen = UNetGenerator(GeneratorConfig(input_size=32, base_filters=4))
    with pytest.raises(DepthInputError, match=r"\(B, 3, 32, 32\)"):
        gen(torch.zeros(1, 3, 64, 64))
    with pytest.raises(DepthInputError):
        gen(torch.zeros(1, 1, 32, 32))


def test_discriminator_is_a_70px_patchgan() -> None:
    disc = PatchDiscriminator(DiscriminatorConfig(base_filters=4))
    assert disc.config.receptive_field == 70
    with torch.no_grad():
        assert disc(torch.zeros(2, 3, 128, 128), torch.zeros(2, 1, 128, 128)).shape == (2, 1, 14, 14)
        assert disc(torch.zeros(1, 3, 256, 256), torch.zeros(1, 1, 256, 256)).shape == (1, 1, 30, 30)
    with pytest.raises(DepthInputError):
        disc(torch.zeros(1, 3, 128, 128), torch.zeros(1, 1, 64, 64))


def test_reference_is_the_paper_size_unet_256() -> None:
    cfg = reference_generator_config()
    assert (cfg.input_size, cfg.base_filters, cfg.downs) == (256, 64, 8)
    # parameter count of pix2pix's unet_256 (ngf 64, 3 -> 1 channels), ~54.4 M
    assert 54_000_000 < parameter_count(UNetGenerator(cfg)) < 54_500_000


@pytest.mark.parametrize("scaling", [DepthScaling.LOG, DepthScaling.LINEAR])
def test_depth_scaling_round_trip_and_ends(scaling: DepthScaling) -> None:
    cfg = GeneratorConfig(input_size=32, base_filters=4, scaling=scaling)
    d = torch.tensor([0.3, 1.0, 2.5, 10.0])
    assert torch.allclose(denormalize_depth(normalize_depth(d, cfg), cfg), d, atol=1e-5)
    ends = normalize_depth(torch.tensor([0.1, 0.3, 10.0, 50.0, math.inf, math.nan]), cfg)
    assert torch.allclose(ends, torch.tensor([-1.0, -1.0, 1.0, 1.0, 1.0, 1.0]))
    # the output never leaves the valid range, not even by float32 rounding at the ends
    out = denormalize_depth(torch.linspace(-1.5, 1.5, 10001), cfg)
    assert float(out.min()) >= 0.3 and float(out.max()) <= 10.0


def test_log_scaling_midpoint_is_the_geometric_mean() -> None:
    cfg = GeneratorConfig(input_size=32, base_filters=4)
    assert float(denormalize_depth(torch.tensor(0.0), cfg)) == pytest.approx(math.sqrt(0.3 * 10.0), rel=1e-5)
    lin = GeneratorConfig(input_size=32, base_filters=4, scaling="linear")  # type: ignore[arg-type]
    assert lin.scaling is DepthScaling.LINEAR
    assert float(denormalize_depth(torch.tensor(0.0), lin)) == pytest.approx(5.15, rel=1e-5)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="power of two"):
        GeneratorConfig(input_size=100)
    with pytest.raises(ValueError):
        GeneratorConfig(min_depth_m=5.0, max_depth_m=1.0)

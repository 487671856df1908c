"""The pix2pix networks: a U-Net generator (RGB -> metric depth) and a 70x70 PatchGAN discriminator.

Generator (Isola et al.'s ``unet_N``): ``log2(input_size)`` stride-2 4x4 convolutions down to 1x1,
as many transposed convolutions back up, each decoder level concatenated with the encoder level
of the same size (skip connections). Encoder: LeakyReLU(0.2) -> Conv -> BatchNorm (no norm on the
first and the innermost layer); decoder: ReLU -> ConvTranspose -> BatchNorm -> Dropout(0.5) on the
``input_downs - 5`` levels below the innermost (pix2pix's noise z is this dropout), and
ReLU -> ConvTranspose -> tanh at the top.

Scaling of the output (the contract of every depth checkpoint): the tanh output ``t`` in (-1, 1)
maps to ``u = (t + 1) / 2`` in (0, 1) and then to metres,

* ``log`` (default): ``d = min_m * (max_m / min_m) ** u``, i.e. ``u`` is log depth scaled to the
  valid range, so an L1 step in ``u`` is the same *relative* error at 0.5 m as at 8 m;
* ``linear``: ``d = min_m + u * (max_m - min_m)``.

Either way every prediction lies in the valid range ``[min_m, max_m]`` = 0.3-10 m. True depth is
mapped the same way after clipping to that range (``inf``, "no return within 10 m", reads as 10 m,
as the controller's observation does). The RGB input is ``uint8 / 127.5 - 1``.

Size (measured here, 2 threads, batch 1; see ``uav-oa bench depth``): the default 128x128 input
with 32 base filters runs at ~80 FPS against ~7 FPS for the paper-size ``unet_256`` with 64 filters
(:func:`reference_generator_config`); 128 px is more than the controller needs (its observation is
84x84) and 32 filters keep enough capacity for these worlds while leaving CPU for the controller.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import torch
from torch import nn

from models.depth.errors import DepthInputError


class DepthScaling(enum.StrEnum):
    """How the generator's (0, 1) output maps to metres (see the module docstring)."""

    LOG = "log"
    LINEAR = "linear"


@dataclass(frozen=True)
class GeneratorConfig:
    """The U-Net generator."""

    input_size: int = 128
    """Side of the square RGB input (pixels); a power of two >= 32. Camera frames are resized to it."""
    base_filters: int = 32
    """Filters of the first encoder layer (pix2pix's ngf); deeper layers double up to 8x this."""
    max_filter_mult: int = 8
    """Cap on the filter multiplier (pix2pix: 8)."""
    dropout: float = 0.5
    """Dropout probability in the decoder levels below the innermost (pix2pix's noise z)."""
    scaling: DepthScaling = DepthScaling.LOG
    """Output scaling: ``log`` or ``linear`` (module docstring)."""
    min_depth_m: float = 0.3
    """Nearest depth the network can output (m)."""
    max_depth_m: float = 10.0
    """Farthest depth the network can output (m); true depth beyond it (or ``inf``) is read as this."""

    def __post_init__(self) -> None:
        n = self.input_size
        if n < 32 or n & (n - 1):
            raise ValueError(f"GeneratorConfig.input_size must be a power of two >= 32, got {n}")
        if self.base_filters < 1 or self.max_filter_mult < 1:
            raise ValueError("GeneratorConfig.base_filters and max_filter_mult must be >= 1")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"GeneratorConfig.dropout must be in [0, 1), got {self.dropout}")
        if not 0.0 < self.min_depth_m < self.max_depth_m:
            raise ValueError(f"GeneratorConfig needs 0 < min_depth_m < max_depth_m, got {self.min_depth_m}, "
                             f"{self.max_depth_m}")
        object.__setattr__(self, "scaling", DepthScaling(self.scaling))

    @property
    def downs(self) -> int:
        """Number of stride-2 levels (7 for 128 px, 8 for the paper's 256 px)."""
        return int(math.log2(self.input_size))


@dataclass(frozen=True)
class DiscriminatorConfig:
    """The PatchGAN discriminator on (RGB, depth) pairs."""

    base_filters: int = 32
    """Filters of the first layer (pix2pix's ndf is 64; 32 keeps the 70x70 receptive field at a
    quarter of the cost, which is what makes CPU training affordable)."""
    n_layers: int = 3
    """Stride-2 layers after the first: 3 gives pix2pix's 70x70 receptive field."""

    def __post_init__(self) -> None:
        if self.base_filters < 1 or self.n_layers < 1:
            raise ValueError("DiscriminatorConfig.base_filters and n_layers must be >= 1")

    @property
    def receptive_field(self) -> int:
        """Receptive field (pixels) of one output logit."""
        rf = 1
        # layers from the output back: conv4 s1 (logits), conv4 s1, n_layers + 1 times conv4 s2 (first incl.)
        for stride in [1, 1] + [2] * self.n_layers:
            rf = (rf - 1) * stride + 4
        return rf


def reference_generator_config() -> GeneratorConfig:
    """The paper's size: pix2pix ``unet_256`` with 64 base filters (~54 M parameters)."""
    return GeneratorConfig(input_size=256, base_filters=64)


# ---- scaling ----------------------------------------------------------------------------------


def normalize_depth(depth_m: torch.Tensor, cfg: GeneratorConfig) -> torch.Tensor:
    """Metres -> the generator's output space (-1, 1); ``inf``/NaN and far read as max, near as min."""
    lo, hi = cfg.min_depth_m, cfg.max_depth_m
    d = torch.nan_to_num(depth_m, nan=hi, posinf=hi, neginf=lo).clamp(lo, hi)
    u = torch.log(d / lo) / math.log(hi / lo) if cfg.scaling is DepthScaling.LOG else (d - lo) / (hi - lo)
    return u * 2.0 - 1.0


def denormalize_depth(t: torch.Tensor, cfg: GeneratorConfig) -> torch.Tensor:
    """The generator's output space (-1, 1) -> metres in ``[min_depth_m, max_depth_m]``."""
    lo, hi = cfg.min_depth_m, cfg.max_depth_m
    u = ((t + 1.0) * 0.5).clamp(0.0, 1.0)
    d = lo * torch.exp(u * math.log(hi / lo)) if cfg.scaling is DepthScaling.LOG else lo + u * (hi - lo)
    return d.clamp(lo, hi)  # float32 rounding of exp() gave 10.000001 m at the far end


def normalize_rgb(rgb_u8: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) uint8 (or 0..255 float) -> float in [-1, 1]."""
    return rgb_u8.float() / 127.5 - 1.0


# ---- generator --------------------------------------------------------------------------------


class UNetGenerator(nn.Module):
    """RGB (B, 3, S, S) in [-1, 1] -> normalised depth (B, 1, S, S) in (-1, 1)."""

    def __init__(self, config: GeneratorConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or GeneratorConfig()
        n, ngf = cfg.downs, cfg.base_filters
        chans = [ngf * min(2**i, cfg.max_filter_mult) for i in range(n)]  # encoder output channels
        self.down = nn.ModuleList()
        for i in range(n):
            c_in = 3 if i == 0 else chans[i - 1]
            layers: list[nn.Module] = [] if i == 0 else [nn.LeakyReLU(0.2, inplace=True)]
            norm = 0 < i < n - 1
            layers.append(nn.Conv2d(c_in, chans[i], 4, 2, 1, bias=not norm))
            if norm:
                layers.append(nn.BatchNorm2d(chans[i]))
            self.down.append(nn.Sequential(*layers))
        # decoder level j (0 = innermost) maps to the size of encoder level n-2-j
        n_dropout = max(0, n - 5)
        self.up = nn.ModuleList()
        for j in range(n):
            c_in = chans[n - 1] if j == 0 else 2 * chans[n - 1 - j]
            outermost = j == n - 1
            c_out = 1 if outermost else chans[n - 2 - j]
            layers = [nn.ReLU(inplace=True), nn.ConvTranspose2d(c_in, c_out, 4, 2, 1, bias=outermost)]
            if outermost:
                layers.append(nn.Tanh())
            else:
                layers.append(nn.BatchNorm2d(c_out))
                if 1 <= j <= n_dropout and cfg.dropout > 0:
                    layers.append(nn.Dropout(cfg.dropout))
            self.up.append(nn.Sequential(*layers))
        self.apply(init_weights)

    @property
    def encoder(self) -> nn.ModuleList:
        """The layers fine-tuning freezes: the contracting path, every stride-2 convolution from the input down
        to 1x1 with its BatchNorm (7 levels, 37 % of the parameters at 128 px and 32 filters). The decoder
        reads each level through the skip connections, so a frozen encoder keeps the features, not the depth."""
        return self.down

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        s = self.config.input_size
        if rgb.ndim != 4 or rgb.shape[1] != 3 or rgb.shape[2] != s or rgb.shape[3] != s:
            raise DepthInputError(f"generator expects (B, 3, {s}, {s}), got {tuple(rgb.shape)}")
        skips = []
        h = rgb
        for blk in self.down:
            h = blk(h)
            skips.append(h)  # level i: (B, chans[i], S / 2^(i+1), S / 2^(i+1))
        h = self.up[0](skips[-1])
        for j in range(1, len(self.up)):
            h = self.up[j](torch.cat([skips[-1 - j], h], dim=1))  # (B, 2 chans, ...)
        return h  # (B, 1, S, S)

    def predict_depth(self, rgb: torch.Tensor) -> torch.Tensor:
        """(B, 3, S, S) normalised RGB -> (B, S, S) metres."""
        return denormalize_depth(self(rgb)[:, 0], self.config)


# ---- discriminator ----------------------------------------------------------------------------


class PatchDiscriminator(nn.Module):
    """(RGB (B, 3, S, S), depth (B, 1, S, S)), both in [-1, 1] -> real/fake logits (B, 1, P, P).

    pix2pix's ``NLayerDiscriminator``: Conv4 s2 -> LeakyReLU, ``n_layers - 1`` x (Conv4 s2 -> BN ->
    LeakyReLU), Conv4 s1 -> BN -> LeakyReLU, Conv4 s1 -> one logit per 70x70 patch (n_layers = 3;
    14x14 logits for 128 px, 30x30 for 256 px).
    """

    def __init__(self, config: DiscriminatorConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or DiscriminatorConfig()
        ndf = cfg.base_filters
        layers: list[nn.Module] = [nn.Conv2d(4, ndf, 4, 2, 1), nn.LeakyReLU(0.2, inplace=True)]
        mult = 1
        for i in range(1, cfg.n_layers + 1):
            prev, mult = mult, min(2**i, 8)
            stride = 2 if i < cfg.n_layers else 1
            layers += [nn.Conv2d(ndf * prev, ndf * mult, 4, stride, 1, bias=False), nn.BatchNorm2d(ndf * mult),
                       nn.LeakyReLU(0.2, inplace=True)]
        layers.append(nn.Conv2d(ndf * mult, 1, 4, 1, 1))
        self.net = nn.Sequential(*layers)
        self.apply(init_weights)

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        if rgb.ndim != 4 or depth.ndim != 4 or rgb.shape[1] != 3 or depth.shape[1] != 1:
            raise DepthInputError(f"discriminator expects (B, 3, H, W) and (B, 1, H, W), got {tuple(rgb.shape)}, "
                                  f"{tuple(depth.shape)}")
        if rgb.shape[0] != depth.shape[0] or rgb.shape[2:] != depth.shape[2:]:
            raise DepthInputError(f"RGB {tuple(rgb.shape)} and depth {tuple(depth.shape)} differ in batch or size")
        return self.net(torch.cat([rgb, depth], dim=1))  # (B, 4, H, W) -> (B, 1, P, P)


def init_weights(m: nn.Module) -> None:
    """pix2pix's init: conv weights N(0, 0.02), BatchNorm weight N(1, 0.02), biases 0."""
    if isinstance(m, nn.Conv2d | nn.ConvTranspose2d):
        nn.init.normal_(m.weight, 0.0, 0.02)
        if m.bias is not None:
            nn.init.zeros_(m.bias)
    elif isinstance(m, nn.BatchNorm2d):
        nn.init.normal_(m.weight, 1.0, 0.02)
        nn.init.zeros_(m.bias)


def build_generator(config: GeneratorConfig | None = None) -> UNetGenerator:
    """Our generator (default config)."""
    return UNetGenerator(config)


def build_reference_generator() -> UNetGenerator:
    """The paper-size ``unet_256``/64-filter generator (random weights), for the speed reference."""
    return UNetGenerator(reference_generator_config())


def parameter_count(module: nn.Module) -> int:
    """Number of parameters."""
    return sum(p.numel() for p in module.parameters())

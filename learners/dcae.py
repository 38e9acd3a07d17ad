"""The paper's deep convolutional auto-encoder (section V): a 130x130 crop -> 10 features -> the crop.

Encoder: 2 convolutions of 32 and 16 filters, then fully connected layers of 100 and 10 units.
Decoder: the same in reverse (fully connected 100 and 16*h*w units, transposed convolutions of 32
filters and then the image channels). LeakyReLU follows every hidden layer ("used for all layers");
dropout 0.4 follows the hidden fully connected layers.

The two interface layers are our reading (docs/learners.md, "What brings the features back", has the
measured ablation): the 10 features are linear (``code_activation="linear"``: a LeakyReLU of slope 0.01
there flattens every negative feature, and at short budgets 4 of 10 features died) and the output is a
sigmoid (``output_activation="sigmoid"``: images live in [0, 1]; +1.5-2 dB PSNR). The paper's literal
reading, LeakyReLU on those two as well, is ``DCAEConfig(code_activation="leaky_relu",
output_activation="leaky_relu")``.

Where the paper is silent (all configurable in ``DCAEConfig``):
    kernel 4, stride 2, padding 1 -> 130 -> 65 -> 32, so the code layer sees 16x32x32 values;
    no normalisation layers (``norm="batch"`` adds BatchNorm); LeakyReLU slope 0.01; dropout after
    the two 100-unit layers only (``dropout_layers="all"`` puts it after every hidden layer); inputs
    scaled to [0, 1] (RGB /255, depth by a fitted metre range, see ``learners.data``).

Shapes: images ``(B, C, H, W)`` float in [0, 1] (C = 3 for RGB, 1 for depth); features ``(B, F)``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import torch
from torch import nn

from learners.episodes.errors import UserError
from learners.layers import SubPixelConvTranspose2d

_NORMS = ("none", "batch")
_OUTPUTS = ("leaky_relu", "sigmoid", "none")
_DROPOUT_LAYERS = ("fc", "all")
_CODE_ACTIVATIONS = ("leaky_relu", "linear")


@dataclass(frozen=True)
class DCAEConfig:
    """DCAE architecture; the defaults are the paper's (section V) plus the documented choices above.

    ``DCAEConfig.literal_paper()`` is the paper read literally (LeakyReLU on the features and the output too).
    """

    modality: str = "rgb"
    image_size: int = 130
    conv_channels: tuple[int, ...] = (32, 16)
    kernel_sizes: tuple[int, ...] = (4, 4)
    strides: tuple[int, ...] = (2, 2)
    paddings: tuple[int, ...] = (1, 1)
    fc_sizes: tuple[int, ...] = (100, 10)
    dropout: float = 0.4
    dropout_layers: str = "fc"
    negative_slope: float = 0.01
    norm: str = "none"
    output_activation: str = "sigmoid"
    code_activation: str = "linear"
    fast_deconv: bool = True

    def __post_init__(self) -> None:
        for f in ("conv_channels", "kernel_sizes", "strides", "paddings", "fc_sizes"):
            object.__setattr__(self, f, tuple(int(v) for v in getattr(self, f)))
        if self.modality not in ("rgb", "depth"):
            raise UserError(f"DCAEConfig.modality={self.modality!r}: use 'rgb' (3 channels) or 'depth' (1 channel)")
        n = len(self.conv_channels)
        if n == 0 or any(c <= 0 for c in self.conv_channels):
            raise UserError(f"DCAEConfig.conv_channels={self.conv_channels}: give one positive filter count per "
                             f"convolution, e.g. (32, 16)")
        for f in ("kernel_sizes", "strides", "paddings"):
            if len(getattr(self, f)) != n:
                raise UserError(f"DCAEConfig.{f}={getattr(self, f)} has {len(getattr(self, f))} entries but "
                                 f"conv_channels has {n}; give one per convolution")
        if any(k <= 0 for k in self.kernel_sizes) or any(s <= 0 for s in self.strides) or any(
                p < 0 for p in self.paddings):
            raise UserError("DCAEConfig: kernel sizes and strides must be positive and paddings non-negative")
        if len(self.fc_sizes) == 0 or any(u <= 0 for u in self.fc_sizes):
            raise UserError(f"DCAEConfig.fc_sizes={self.fc_sizes}: give positive unit counts ending with the "
                             f"number of features, e.g. (100, 10)")
        if not 0.0 <= self.dropout < 1.0:
            raise UserError(f"DCAEConfig.dropout={self.dropout}: must be in [0, 1); the paper uses 0.4")
        if self.dropout_layers not in _DROPOUT_LAYERS:
            raise UserError(f"DCAEConfig.dropout_layers={self.dropout_layers!r}: use one of {_DROPOUT_LAYERS}")
        if self.norm not in _NORMS:
            raise UserError(f"DCAEConfig.norm={self.norm!r}: use one of {_NORMS}")
        if self.code_activation not in _CODE_ACTIVATIONS:
            raise UserError(f"DCAEConfig.code_activation={self.code_activation!r}: use one of {_CODE_ACTIVATIONS}")
        if self.output_activation not in _OUTPUTS:
            raise UserError(f"DCAEConfig.output_activation={self.output_activation!r}: use one of {_OUTPUTS}")
        sizes = self.spatial_sizes
        if sizes[-1] < 1:
            raise UserError(f"DCAEConfig: a {self.image_size}px image shrinks to {sizes} through kernels "
                             f"{self.kernel_sizes} / strides {self.strides}; use smaller strides or kernels")

    @classmethod
    def literal_paper(cls, **overrides) -> DCAEConfig:
        """LeakyReLU on every layer, the features and the output included (the ablation's ``paper`` row)."""
        return cls(**{"code_activation": "leaky_relu", "output_activation": "leaky_relu", **overrides})

    @property
    def channels(self) -> int:
        """Image channels: 3 for RGB, 1 for depth."""
        return 3 if self.modality == "rgb" else 1

    @property
    def feature_dim(self) -> int:
        """The number of features (the code layer's width), 10 in the paper."""
        return self.fc_sizes[-1]

    @property
    def spatial_sizes(self) -> tuple[int, ...]:
        """Feature-map side after each convolution, starting with the input side (130, 65, 32)."""
        sizes = [self.image_size]
        for k, s, p in zip(self.kernel_sizes, self.strides, self.paddings, strict=True):
            sizes.append((sizes[-1] + 2 * p - k) // s + 1)
        return tuple(sizes)

    @property
    def code_shape(self) -> tuple[int, int, int]:
        """``(C, H, W)`` of the last feature map, flattened into the first fully connected layer."""
        side = self.spatial_sizes[-1]
        return (self.conv_channels[-1], side, side)

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> DCAEConfig:
        # Checkpoints written before `code_activation` existed had a LeakyReLU on the features.
        d = {"code_activation": "leaky_relu", **d}
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise UserError(f"DCAE config has unknown fields {unknown}; it was written by a newer version of learners")
        return cls(**d)


class DCAE(nn.Module):
    """The deep convolutional auto-encoder. ``forward(x) -> (reconstruction, features)``."""

    def __init__(self, config: DCAEConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or DCAEConfig()
        act = lambda: nn.LeakyReLU(cfg.negative_slope)  # noqa: E731
        drop_all = cfg.dropout_layers == "all" and cfg.dropout > 0

        conv: list[nn.Module] = []
        c_in = cfg.channels
        for c, k, s, p in zip(cfg.conv_channels, cfg.kernel_sizes, cfg.strides, cfg.paddings, strict=True):
            conv += [nn.Conv2d(c_in, c, k, s, p)]
            conv += [nn.BatchNorm2d(c)] if cfg.norm == "batch" else []
            conv += [act()] + ([nn.Dropout(cfg.dropout)] if drop_all else [])
            c_in = c
        self.encoder_conv = nn.Sequential(*conv, nn.Flatten())

        flat = cfg.code_shape[0] * cfg.code_shape[1] * cfg.code_shape[2]
        self.encoder_fc = nn.Sequential(*self._fc_stack([flat, *cfg.fc_sizes], act, last_is_code=True))
        self.decoder_fc = nn.Sequential(
            *self._fc_stack([*reversed(cfg.fc_sizes), flat], act, last_is_code=False),
            nn.Unflatten(1, cfg.code_shape))

        deconv: list[nn.Module] = []
        sizes = cfg.spatial_sizes
        chans = [cfg.channels, *cfg.conv_channels]
        layer = SubPixelConvTranspose2d if cfg.fast_deconv else nn.ConvTranspose2d
        for i in reversed(range(len(cfg.conv_channels))):
            k, s, p = cfg.kernel_sizes[i], cfg.strides[i], cfg.paddings[i]
            out_pad = sizes[i] - ((sizes[i + 1] - 1) * s - 2 * p + k)
            deconv.append(layer(chans[i + 1], chans[i], k, s, p, output_padding=out_pad))
            if i > 0:
                deconv += [nn.BatchNorm2d(chans[i])] if cfg.norm == "batch" else []
                deconv += [act()] + ([nn.Dropout(cfg.dropout)] if drop_all else [])
            elif cfg.output_activation == "leaky_relu":
                deconv.append(act())
            elif cfg.output_activation == "sigmoid":
                deconv.append(nn.Sigmoid())
        self.decoder_conv = nn.Sequential(*deconv)

    def _fc_stack(self, widths: list[int], act, last_is_code: bool) -> list[nn.Module]:
        cfg = self.config
        layers: list[nn.Module] = []
        for i, (a, b) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
            last = i == len(widths) - 2
            layers.append(nn.Linear(a, b))
            if cfg.norm == "batch" and not last:
                layers.append(nn.BatchNorm1d(b))
            if not (last and last_is_code and cfg.code_activation == "linear"):
                layers.append(act())
            # Dropout after hidden FC layers; never on the features, nor on the decoder's map layer
            # unless dropout_layers == "all".
            hidden_fc = not last
            if cfg.dropout > 0 and (hidden_fc or (cfg.dropout_layers == "all" and not last_is_code)):
                layers.append(nn.Dropout(cfg.dropout))
        return layers

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Images ``(B, C, H, W)`` in [0, 1] -> features ``(B, F)``."""
        return self.encoder_fc(self.encoder_conv(x))

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """Features ``(B, F)`` -> reconstructed images ``(B, C, H, W)``."""
        return self.decoder_conv(self.decoder_fc(z))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = self.encode(x)
        return self.decode(z), z

    def mc_features(self, x: torch.Tensor, samples: int) -> torch.Tensor:
        """Features with dropout on in the fully connected head, ``samples`` draws: ``(samples, B, F)``.

        The convolutions run once (they hold no dropout unless ``dropout_layers="all"``, in which
        case they run as the module's mode says), so this costs one trunk pass plus ``samples`` heads.
        """
        return self.mc_features_from_trunk(self.encoder_conv(x), samples)

    def mc_features_from_trunk(self, trunk: torch.Tensor, samples: int) -> torch.Tensor:
        """``mc_features`` given ``encoder_conv(x)`` ``(B, C*h*w)``, for callers that already ran it."""
        was = [m.training for m in self.encoder_fc.modules()]
        try:
            for m in self.encoder_fc.modules():
                m.train(isinstance(m, nn.Dropout))
            rep = trunk.unsqueeze(0).expand(samples, *trunk.shape).reshape(samples * trunk.shape[0], -1)
            return self.encoder_fc(rep).reshape(samples, trunk.shape[0], -1)
        finally:
            for m, w in zip(self.encoder_fc.modules(), was, strict=True):
                m.train(w)

    def layer_table(self) -> list[tuple[str, str, tuple[int, ...]]]:
        """``(module path, layer type, output shape without batch)`` for every layer, in order."""
        rows = []
        x = torch.zeros(2, self.config.channels, self.config.image_size, self.config.image_size)
        was = self.training
        self.eval()
        with torch.no_grad():
            for part in (self.encoder_conv, self.encoder_fc, self.decoder_fc, self.decoder_conv):
                for name, m in part.named_children():
                    x = m(x)
                    rows.append((f"{self._part_name(part)}.{name}", type(m).__name__, tuple(x.shape[1:])))
        self.train(was)
        return rows

    def _part_name(self, part: nn.Module) -> str:
        return next(n for n, m in self.named_children() if m is part)


def to_float_images(batch_uint8: torch.Tensor, channels_last: bool = True) -> torch.Tensor:
    """uint8 ``(B, C, H, W)`` -> float32 in [0, 1], channels-last in memory when asked (faster oneDNN convolutions)."""
    x = batch_uint8.to(torch.float32).mul_(1.0 / 255.0)
    return x.contiguous(memory_format=torch.channels_last) if channels_last else x

"""The networks: a fully-convolutional U-Net body, PickToPlace and the Pick+Place baseline (torch).

    PickToPlace  input (N, 2, 64, 64) = observation + a Gaussian pick channel -> place logits (N, 1, 64, 64)
    PickPlace    input (N, 1, 64, 64) = observation -> pick and place logits (N, 2, 64, 64)

Both share `UNet`: `depth` levels of two 3x3 conv + ReLU blocks, halving the resolution and doubling
the channels (from `width`) at each level, then back up by bilinear upsampling. The paper's code
removed the skip connections from its U-Net ("FCN"); `skips` keeps both variants: False is the
paper's network, True the textbook U-Net. `context` adds a whole-view branch at the bottleneck: its
features averaged and maxed over the image, mixed by a 1x1 layer and added back at every position,
so each pixel's output can depend on the whole cloth (is it smooth yet?) and not only on what its
receptive field covers. Whether to keep smoothing or to fold is such a whole-cloth judgement.
`coverage` adds one more input channel, constant over the image: the cloth's visible coverage
(mask area over the nominal cloth's, `dataset.visible_coverage`), the cue the demonstrator folds
by. Scale augmentation hides it from the image (a cloth at coverage 0.8 scaled by 1.1 looks about as
large as a flat one), so training feeds each sample's unscaled coverage; at test time the network
computes it from the observation (`_Model.inputs`).

Each model carries its `ModelConfig`, so a checkpoint rebuilds itself: `save_checkpoint` writes
{"state_dict", "config", ...extra} atomically, and `load_checkpoint` reads it back with
`torch.load(weights_only=True)` (no pickle of arbitrary objects).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F

from .dataset import HEATMAP_SIGMA, NOMINAL_CLOTH_PIXELS, OBSERVATION_SIZE
from .io import write_atomic

#: Architecture name -> (input channels, output channels).
ARCHITECTURES: dict[str, tuple[int, int]] = {"picktoplace": (2, 1), "pickplace": (1, 2)}


class CheckpointError(ValueError):
    """A checkpoint that is missing, unreadable, or not of the architecture asked for."""


@dataclass(frozen=True)
class ModelConfig:
    """What rebuilds a network: architecture name, body size, skips, image size and heatmap sigma.

    `width` = channels of the first level (64x64); `depth` = times the resolution is halved, so
    `image_size` must be divisible by 2**depth; `context` adds the whole-view branch (`UNet`);
    `coverage` the visible-coverage input channel (module docstring).
    `sigma` (64x64 pixels) is the Gaussian of the pick channel and targets the network was trained
    with; the policy must feed the same.
    """

    architecture: str = "picktoplace"
    width: int = 16
    depth: int = 3
    skips: bool = False
    image_size: int = OBSERVATION_SIZE
    sigma: float = HEATMAP_SIGMA
    context: bool = False
    coverage: bool = False

    def __post_init__(self) -> None:
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"architecture must be one of {sorted(ARCHITECTURES)}, got {self.architecture!r}")
        if int(self.width) < 1 or int(self.depth) < 0:
            raise ValueError(f"width must be >= 1 and depth >= 0, got width={self.width}, depth={self.depth}")
        if int(self.image_size) % (2 ** int(self.depth)):
            raise ValueError(f"image_size {self.image_size} is not divisible by 2**depth = {2 ** int(self.depth)}")
        if not float(self.sigma) > 0:
            raise ValueError(f"sigma must be positive, got {self.sigma}")
        for name in ("context", "coverage"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")

    @property
    def in_channels(self) -> int:
        return ARCHITECTURES[self.architecture][0] + int(self.coverage)

    @property
    def out_channels(self) -> int:
        return ARCHITECTURES[self.architecture][1]

    def to_dict(self) -> dict:
        """JSON-able form (plain str/int/bool/float)."""
        return asdict(self)

    @staticmethod
    def from_dict(data: dict) -> "ModelConfig":
        """Inverse of `to_dict`; raises ValueError naming unknown keys."""
        known = {f.name for f in fields(ModelConfig)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown model config keys {sorted(unknown)}; valid: {sorted(known)}")
        return ModelConfig(**data)


def _block(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, padding=1), nn.ReLU(inplace=True),
                         nn.Conv2d(c_out, c_out, 3, padding=1), nn.ReLU(inplace=True))


class UNet(nn.Module):
    """Fully-convolutional encoder-decoder; output has the input's spatial size.

    With `skips`, each decoder level concatenates the encoder features of its resolution (U-Net);
    without, the decoder sees only the upsampled features (the paper's network). With `context`,
    the bottleneck's features pooled over the whole image (mean and max) pass a 1x1 layer and are
    added back at every position before decoding.
    """

    def __init__(self, in_channels: int, out_channels: int, width: int = 16, depth: int = 3,
                 skips: bool = False, context: bool = False) -> None:
        super().__init__()
        self.skips = bool(skips)
        chans = [width * 2**k for k in range(depth + 1)]
        self.down = nn.ModuleList([_block(in_channels, chans[0])] +
                                  [_block(chans[k], chans[k + 1]) for k in range(depth)])
        self.context = (nn.Sequential(nn.Conv2d(2 * chans[-1], chans[-1], 1), nn.ReLU(inplace=True))
                        if context else None)
        self.up = nn.ModuleList([_block(chans[k + 1] + (chans[k] if skips else 0), chans[k])
                                 for k in reversed(range(depth))])
        self.head = nn.Conv2d(chans[0], out_channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.down[0](x)
        features = [x]
        for block in self.down[1:]:
            x = block(F.max_pool2d(x, 2))
            features.append(x)
        if self.context is not None:
            pooled = torch.cat([x.mean(dim=(2, 3), keepdim=True), x.amax(dim=(2, 3), keepdim=True)], dim=1)
            x = x + self.context(pooled)
        for block, skip in zip(self.up, reversed(features[:-1])):
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = block(torch.cat([x, skip], dim=1) if self.skips else x)
        return self.head(x)


class _Model(nn.Module):
    """A UNet body with its config."""

    architecture = ""

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        config = config or ModelConfig(architecture=self.architecture)
        if config.architecture != self.architecture:
            raise ValueError(f"{type(self).__name__} needs architecture {self.architecture!r}, "
                             f"got a config for {config.architecture!r}")
        self.config = config
        self.body = UNet(config.in_channels, config.out_channels, config.width, config.depth, config.skips,
                         config.context)

    def _check(self, x: torch.Tensor, name: str) -> None:
        s = self.config.image_size
        if x.ndim != 4 or x.shape[1] != 1 or tuple(x.shape[-2:]) != (s, s):
            raise ValueError(f"{name} must be (N, 1, {s}, {s}), got {tuple(x.shape)}")

    def inputs(self, observation: torch.Tensor, pick_map: torch.Tensor | None = None,
               coverage: torch.Tensor | None = None) -> torch.Tensor:
        """The body's input: the observation, the pick channel (PickToPlace), and with
        `config.coverage` a constant plane of each sample's visible coverage: `coverage` (N,) where
        given (training: the unscaled state's), else the observation's own (its cloth pixels, those
        above 0, over `NOMINAL_CLOTH_PIXELS`; `dataset.loader.sample_coverage` counts the same)."""
        parts = [observation] if pick_map is None else [observation, pick_map]
        if coverage is not None and not self.config.coverage:
            raise ValueError("this network has no coverage input (ModelConfig.coverage is False)")
        if self.config.coverage:
            n = observation.shape[0]
            if coverage is None:
                coverage = (observation > 0).sum(dim=(1, 2, 3), dtype=torch.float32) / NOMINAL_CLOTH_PIXELS
            elif tuple(coverage.shape) != (n,):
                raise ValueError(f"coverage must be ({n},), one value per observation, got {tuple(coverage.shape)}")
            plane = coverage.to(device=observation.device, dtype=observation.dtype).reshape(n, 1, 1, 1)
            parts.append(plane.expand(n, 1, *observation.shape[-2:]))
        return torch.cat(parts, dim=1) if len(parts) > 1 else observation


class PickToPlace(_Model):
    """The paper's pick-conditioned network: (observation, pick channel) -> place logits (N, 1, H, W)."""

    architecture = "picktoplace"

    def forward(self, observation: torch.Tensor, pick_map: torch.Tensor,
                coverage: torch.Tensor | None = None) -> torch.Tensor:
        self._check(observation, "observation")
        self._check(pick_map, "pick_map")
        return self.body(self.inputs(observation, pick_map, coverage))


class PickPlace(_Model):
    """The Pick+Place baseline: observation -> (pick logits, place logits) as (N, 2, H, W)."""

    architecture = "pickplace"

    def forward(self, observation: torch.Tensor, coverage: torch.Tensor | None = None) -> torch.Tensor:
        self._check(observation, "observation")
        return self.body(self.inputs(observation, None, coverage))


MODEL_CLASSES: dict[str, type[_Model]] = {"picktoplace": PickToPlace, "pickplace": PickPlace}


def build_model(config: ModelConfig, seed: int | None = None) -> _Model:
    """The network `config` describes; with `seed`, initialised reproducibly without touching the
    global torch RNG."""
    cls = MODEL_CLASSES[config.architecture]
    if seed is None:
        return cls(config)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        return cls(config)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def save_checkpoint(path: str | Path, model: _Model, extra: dict | None = None) -> Path:
    """Write {"state_dict", "config", **extra} to `path` atomically (temp file + os.replace).

    `extra` must hold only what `torch.load(weights_only=True)` reads back: tensors, numbers,
    strings, bools, None, and lists/tuples/dicts of them (e.g. an optimizer's state_dict).
    """
    path = Path(path)
    extra = dict(extra or {})
    clash = {"state_dict", "config"} & set(extra)
    if clash:
        raise ValueError(f"extra may not override {sorted(clash)}")
    payload = {"state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
               "config": model.config.to_dict(), **extra}
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, lambda f: torch.save(payload, f), binary=True)


def read_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """The raw checkpoint dict (weights_only), checked to hold a state_dict and a valid config."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises several types for truncated or foreign files
        raise CheckpointError(f"checkpoint {path} cannot be read (corrupt, truncated or not a torch "
                              f"weights-only file): {type(err).__name__}: {err}") from err
    if not isinstance(data, dict) or "state_dict" not in data or "config" not in data:
        raise CheckpointError(f"checkpoint {path} lacks 'state_dict' and 'config'; is it a handfold checkpoint?")
    return data


def load_checkpoint(path: str | Path, architecture: str | None = None,
                    map_location: str | torch.device = "cpu") -> tuple[_Model, dict]:
    """Rebuild the model saved at `path`; returns (model in eval mode, the whole checkpoint dict).

    Raises CheckpointError for a missing or corrupt file, a config that does not describe a known
    network, or (with `architecture`) a checkpoint of another architecture.
    """
    data = read_checkpoint(path, map_location)
    try:
        config = ModelConfig.from_dict(dict(data["config"]))
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {path} has an invalid model config: {err}") from err
    if architecture is not None and config.architecture != architecture:
        raise CheckpointError(f"checkpoint {path} holds a {config.architecture!r} network, not {architecture!r}")
    model = MODEL_CLASSES[config.architecture](config)
    try:
        model.load_state_dict(data["state_dict"])
    except RuntimeError as err:
        raise CheckpointError(f"checkpoint {path}: weights do not fit its config {config}: {err}") from err
    return model.eval(), data

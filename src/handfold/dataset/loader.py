"""`PickPlaceDataset`: a `torch.utils.data.Dataset` over a stored dataset (imports torch).

Each item is one stored sample, made on the fly into what the networks train on:

    observation (1, 64, 64)  normalised height, 0 off the cloth
    pick_map    (1, 64, 64)  a Gaussian (HEATMAP_SIGMA) at the pick: the network's second input
    target      (1, 64, 64)  a Gaussian at the place, or all zeros for a negative sample
    mask        (1, 64, 64)  the cloth mask (bool)
    pick, place (2,)         (x, y) in 64x64 pixels (a negative's pick is the random one)
    coverage    ()           the visible coverage of the sample's state, its augmentation's scale
                             undone (`visible_coverage`; the input of networks with `coverage`)
    negative    ()           whether the sample is a negative

A negative replaces the demonstrated pick by a random cloth pixel (at least NEGATIVE_MIN_DISTANCE
from it) and the target by zeros, with probability `negative_ratio` (0.5: half of each batch, as the
paper's code). Which items are negatives, and their picks, depend only on (seed, epoch, index), so a
run is reproducible whatever the number of DataLoader workers; call `set_epoch` to draw new ones.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from .build import StoredDataset, load_dataset
from .observation import visible_coverage
from .augment import TRANSFORM_FIELDS
from .heatmaps import HEATMAP_SIGMA, NEGATIVE_MIN_DISTANCE, gaussian_heatmap, random_negative_pick


def sample_coverage(arrays) -> np.ndarray:
    """(N,) float32: each stored sample's visible coverage with its augmentation's image scale undone.

    Cloth pixels are those of the observation above 0, as a network with the coverage input counts
    them at test time (`models._Model.inputs`), not the mask (a depth noise draw can clip a cloth
    pixel's height to 0)."""
    scale = np.asarray(arrays["augmentation"])[:, TRANSFORM_FIELDS.index("scale")] if len(arrays["pick"]) else 1.0
    return visible_coverage(np.asarray(arrays["observation"]) > 0, scale)


class PickPlaceDataset(Dataset):
    """One split of a stored dataset with heatmaps and negatives made per item."""

    def __init__(self, source: str | Path | StoredDataset, split: str = "train", negative_ratio: float = 0.5,
                 sigma: float = HEATMAP_SIGMA, seed: int = 0,
                 negative_min_distance: float = NEGATIVE_MIN_DISTANCE, edge_negatives: float = 0.0) -> None:
        if not 0.0 <= negative_ratio <= 1.0:
            raise ValueError(f"negative_ratio must lie in [0, 1], got {negative_ratio}")
        if not 0.0 <= edge_negatives <= 1.0:
            raise ValueError(f"edge_negatives must lie in [0, 1], got {edge_negatives}")
        stored = source if isinstance(source, StoredDataset) else load_dataset(source)
        arrays = stored[split]
        self.path = stored.path
        self.split = split
        self.manifest = stored.manifest
        self.observation = arrays["observation"]
        self.mask = arrays["mask"]
        self.pick = arrays["pick"]
        self.place = arrays["place"]
        self.coverage = sample_coverage(arrays)
        self.negative_ratio = float(negative_ratio)
        self.sigma = float(sigma)
        self.seed = int(seed)
        self.negative_min_distance = float(negative_min_distance)
        self.edge_negatives = float(edge_negatives)
        self.epoch = 0
        self.size = int(self.observation.shape[-1]) if self.observation.ndim == 3 else 64

    def __len__(self) -> int:
        return int(len(self.pick))

    def set_epoch(self, epoch: int) -> None:
        """Draw a new set of negatives (reproducibly) for epoch `epoch`."""
        self.epoch = int(epoch)

    def is_negative(self, index: int) -> bool:
        return bool(np.random.default_rng([self.seed, self.epoch, index]).random() < self.negative_ratio)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} samples")
        index = int(index) % len(self)
        rng = np.random.default_rng([self.seed, self.epoch, index])
        negative = bool(rng.random() < self.negative_ratio)
        mask = self.mask[index]
        pick = self.pick[index]
        place = self.place[index]
        if negative:
            pick = random_negative_pick(mask, rng, avoid=pick, min_distance=self.negative_min_distance,
                                        edge_share=self.edge_negatives)
            target = np.zeros((self.size, self.size), np.float32)
        else:
            target = gaussian_heatmap(place, self.size, self.sigma)
        return {
            "observation": torch.from_numpy(self.observation[index].astype(np.float32))[None],
            "pick_map": torch.from_numpy(gaussian_heatmap(pick, self.size, self.sigma))[None],
            "target": torch.from_numpy(target)[None],
            "mask": torch.from_numpy(np.ascontiguousarray(mask))[None],
            "pick": torch.from_numpy(np.asarray(pick, np.float32)),
            "place": torch.from_numpy(np.asarray(place, np.float32)),
            "negative": torch.tensor(negative),
            "coverage": torch.tensor(float(self.coverage[index])),
        }

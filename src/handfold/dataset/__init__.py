"""`handfold.dataset`: tracked episodes -> 64x64 observations, labels, augmentation, storage.

The paper's second stage (notebook 02). The pieces, one job each:

- `observation`: `observe(depth, ir, geometry)`, the one observation function of training and test
  time (its `ObservationGeometry`, camera pixel <-> 64x64 pixel <-> table point, is
  `handfold.geometry`'s, exported here too);
- `labels`: pick and place snapped onto the eroded cloth mask, with the distance moved;
- `augment`: rotation, flips, scale, depth scale and noise, one `Transform` for image and actions;
- `heatmaps`: Gaussian targets and pick channels (`HEATMAP_SIGMA`), negative picks;
- `build`: `build_dataset` (split by episode, augmentation, atomic `.npz` + manifest), `load_dataset`;
- `loader`: `PickPlaceDataset`, the torch Dataset (the only part that imports torch, on first use);
- `visuals`: sample grids and before/after augmentation figures (matplotlib).
"""

from .augment import TRANSFORM_FIELDS, AugmentConfig, Transform, augment_action, random_transform
from .build import (DatasetConfig, DatasetError, EpisodeLabels, LabelledAction, StoredDataset, assign_splits,
                    build_dataset, label_episode, load_dataset, load_or_build_dataset, resolve_recording)
from .heatmaps import EDGE_BAND_PX, HEATMAP_SIGMA, NEGATIVE_MIN_DISTANCE, edge_band, gaussian_heatmap, gaussian_heatmaps, random_negative_pick
from .labels import EROSION_PX, eroded, snap_to_mask
from ..geometry import IR_THRESHOLD, OBSERVATION_SIZE, ObservationGeometry
from .observation import HEIGHT_RANGE, NOMINAL_CLOTH_PIXELS, Observation, ObservationError, observe, observe_frame, observe_recording, visible_coverage

__all__ = [
    "AugmentConfig", "DatasetConfig", "DatasetError", "EROSION_PX", "EpisodeLabels", "HEATMAP_SIGMA",
    "HEIGHT_RANGE", "NOMINAL_CLOTH_PIXELS", "IR_THRESHOLD", "LabelledAction", "NEGATIVE_MIN_DISTANCE", "OBSERVATION_SIZE", "Observation",
    "ObservationError", "ObservationGeometry", "PickPlaceDataset", "StoredDataset", "TRANSFORM_FIELDS",
    "load_or_build_dataset",
    "Transform", "assign_splits", "augment_action", "build_dataset", "eroded", "gaussian_heatmap",
    "gaussian_heatmaps", "edge_band", "EDGE_BAND_PX", "label_episode", "load_dataset", "observe", "observe_frame", "observe_recording",
    "random_negative_pick", "random_transform", "resolve_recording", "snap_to_mask", "visible_coverage",
]


def __getattr__(name: str):
    """`PickPlaceDataset` is imported on first use, so `import handfold.dataset` never loads torch."""
    if name == "PickPlaceDataset":
        from .loader import PickPlaceDataset

        return PickPlaceDataset
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

"""The policies: what every policy takes and returns (`Policy`), PickToPlace, the Pick+Place
baseline and Random (torch).

A policy looks at one 64x64 observation and returns a `Decision` (a pick and a place in
observation pixels, with the maps behind them); `act` observes a camera frame, decides and maps
the decision to camera pixels, table points and the paper's grasp width (`PolicyAction`, built
by `policy_action` alone). The evaluation and the robot loop run any `Policy` the same way.

- `PickToPlacePolicy` scores picks on the cloth mask: a pick's score is the place probability the
  network gives it, averaged over the `score_window` x `score_window` square of its place map where
  that average is highest (window 1: the map's peak, the paper's rule), and the policy returns the
  best pick and its place map's argmax. Which picks it scores is a
  search strategy plugged into it: `ExhaustiveSearch` is the reference ("score every pick, take
  the best"; the paper's code scored every 2nd mask pixel, `stride` 2), `CoarseToFineSearch` (the
  default) scores fewer picks and may screen them in bfloat16, and returns a float32-exact local
  maximum. `NeighbourhoodSearch` takes the pick whose
  neighbourhood scores best instead of the best single pick (measured against it in
  docs/design.md, section 8). `benchmarks/policy_latency.py` measures how fast each is and how
  often it agrees with its exhaustive version; `naive_decide` (one pick at a time through the
  whole network) is what the batched scoring is checked against.
- `PickPlacePolicy` is the baseline: one pass gives a pick map and a place map, read
  independently.
- `RandomPolicy` is the floor: a random pick on the cloth, a random place in the workspace.

Ranking uses *logits* (sigmoid is monotonic, and logits do not saturate to ties at 1.0): with
window 1 the map's max logit, with a wider window the logit of the window's mean probability.

Why a window (`SCORE_WINDOW`, 9 by default): a place map's peak rewards a sharp place more than a
likely pick. A short pull's place is sharper than a fold's across the cloth, and a lone pixel can
spike; the mean over a 9 x 9 square (the 2-pixel Gaussian of a demonstrated place lies within
it) counts the probability near the place instead (measured in docs/design.md, section 8).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np
import torch

from .dataset import Observation, gaussian_heatmaps, observe_frame
from .geometry import OBSERVATION_SIZE, CameraModel, ObservationGeometry
from .models import PickPlace, PickToPlace

if TYPE_CHECKING:  # a camera frame of the cloth world, or anything with its depth and IR images
    from .world.camera import Frame


@dataclass(frozen=True)
class Decision:
    """One pick-and-place choice in 64x64 observation pixels (x, y) = (column, row)."""

    pick: np.ndarray  # (2,) int
    place: np.ndarray  # (2,) int: the argmax of the chosen pick's place map
    score: float  # the chosen pick's score: its place map's best window mean (`pick_score`)
    pick_scores: np.ndarray  # (64, 64) float32: each scored pick's score, NaN elsewhere
    # (for the Pick+Place baseline: its pick map's probabilities)
    place_map: np.ndarray  # (64, 64) float32: place probabilities of the chosen pick


@dataclass(frozen=True)
class PolicyAction:
    """A decision mapped to the camera and the table, ready for `world.pick_and_place`."""

    decision: Decision
    observation: Observation
    pick_uv: np.ndarray  # camera pixels (u, v)
    place_uv: np.ndarray
    pick_xy: np.ndarray  # table points (metres)
    place_xy: np.ndarray
    grasp_width: float  # metres, the paper's heuristic (wide near the edge or placing on the cloth)


class Policy(Protocol):
    """What a policy is to the evaluation and the robot loop.

    `size` is the side of the observation it decides on; `decide` takes an `Observation` (or a
    depth array with its `mask`) and raises ValueError for an empty mask; `act` observes a camera
    frame through `camera` and returns the `PolicyAction` that `policy_action` builds.
    """

    @property
    def size(self) -> int: ...

    def decide(self, observation: Observation | np.ndarray, mask: np.ndarray | None = None) -> Decision: ...

    def act(self, frame: "Frame", camera: CameraModel) -> PolicyAction: ...


def policy_action(observation: Observation, decision: Decision, camera: CameraModel) -> PolicyAction:
    """A decision on `observation` (seen through `camera`) as camera pixels, table points on the
    observed surface (what a robot reaching for that pixel touches) and the paper's grasp width on
    the observation's mask."""
    geometry = ObservationGeometry.of(camera, observation.mask.shape[0])
    return PolicyAction(decision, observation, geometry.to_camera(decision.pick), geometry.to_camera(decision.place),
                        geometry.to_table(decision.pick, camera, observation),
                        geometry.to_table(decision.place, camera, observation),
                        geometry.grasp_width(observation.mask, decision.pick, decision.place))


def act_on_frame(policy: Policy, frame: "Frame", camera: CameraModel) -> PolicyAction:
    """Observe a camera `Frame` through `camera`, let `policy` decide, and map its decision
    (`policy_action`)."""
    observation = observe_frame(frame, camera)
    return policy_action(observation, policy.decide(observation), camera)


def candidate_picks(mask: np.ndarray, stride: int = 1) -> np.ndarray:
    """(N, 2) int (x, y) of the mask pixels to score; `stride` > 1 keeps pixels on a stride grid
    (rows and columns divisible by it), falling back to every pixel if that leaves none."""
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be a 2-D image, got shape {mask.shape}")
    if not mask.any():
        raise ValueError("the cloth mask is empty: there is no pick to score")
    if int(stride) < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    ys, xs = np.nonzero(mask)
    if stride > 1:
        keep = (ys % stride == 0) & (xs % stride == 0)
        if keep.any():
            ys, xs = ys[keep], xs[keep]
    return np.stack([xs, ys], axis=1).astype(np.int64)


def mask_edge(mask: np.ndarray, width: int = 1) -> np.ndarray:
    """The mask pixels within `width` 4-neighbour steps of a pixel off the mask (or off the image):
    the cloth's outline (`width` 1) and the rings just inside it."""
    mask = np.asarray(mask, dtype=bool)
    if int(width) < 1:
        raise ValueError(f"width must be >= 1, got {width}")
    interior = mask
    for _ in range(int(width)):
        padded = np.pad(interior, 1)
        interior = padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:] & interior
    return mask & ~interior


def _as_inputs(observation, mask) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(observation, Observation):
        depth, obs_mask = observation.depth, observation.mask
        mask = obs_mask if mask is None else mask
    else:
        depth = observation
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim == 3 and depth.shape[0] == 1:
        depth = depth[0]
    if mask is None:
        raise ValueError("a mask is needed with a plain depth array (or pass an Observation)")
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim == 3 and mask.shape[0] == 1:
        mask = mask[0]
    if depth.ndim != 2 or depth.shape != mask.shape:
        raise ValueError(f"observation and mask must be 2-D images of one size, got {depth.shape} and {mask.shape}")
    return depth, mask


def _decision(picks: np.ndarray, best_logits: torch.Tensor, chosen_logits: torch.Tensor, k: int,
              size: int) -> Decision:
    scores = np.full((size, size), np.nan, np.float32)
    scores[picks[:, 1], picks[:, 0]] = torch.sigmoid(best_logits).cpu().numpy()
    place_map = torch.sigmoid(chosen_logits).cpu().numpy().astype(np.float32)
    flat = int(torch.argmax(chosen_logits))
    place = np.array([flat % size, flat // size], dtype=np.int64)
    return Decision(pick=picks[k].copy(), place=place, score=float(scores[picks[k, 1], picks[k, 0]]),
                    pick_scores=scores, place_map=place_map)


#: The side (pixels) of the square of place probabilities a pick's score averages (`pick_score`).
SCORE_WINDOW = 9
#: The window of the paper's rule: a pick scores its place map's peak.
PEAK_WINDOW = 1


def check_score_window(window: int) -> int:
    """`window` if it is an odd integer >= 1 (a square centred on a pixel); a ValueError otherwise."""
    if not (isinstance(window, (int, np.integer)) and not isinstance(window, bool) and window >= 1
            and window % 2 == 1):
        raise ValueError(f"score window must be an odd integer >= 1 (1: the place map's peak), got {window!r}")
    return int(window)


def window_means(logits: torch.Tensor, window: int = SCORE_WINDOW) -> torch.Tensor:
    """Place logits (n, H, W) as the maps a pick's score is read off (the place stays the logits'
    argmax): with `window` 1 the logits themselves; otherwise each pixel's mean place probability
    over the `window` x `window` square centred on it (zero outside the image)."""
    window = check_score_window(window)
    if window == 1:
        return logits
    return torch.nn.functional.avg_pool2d(torch.sigmoid(logits)[:, None], window, stride=1, padding=window // 2)[:, 0]


def pick_score(logits: torch.Tensor, window: int = SCORE_WINDOW) -> torch.Tensor:
    """The score of each pick from its place logits (n, H, W), as a logit: with `window` 1 the map's
    max logit; otherwise the logit of the best mean place probability over a `window` x `window`
    square (`window_means`), so a pick scores the probability near its place, not one pixel's."""
    best = window_means(logits, window).flatten(1).amax(dim=1)
    return best if window == 1 else torch.logit(best.double(), eps=1e-12).float()


def naive_decide(model: PickToPlace, observation, mask=None, stride: int = 1,
                 score_window: int = SCORE_WINDOW) -> Decision:
    """Reference evaluation: one forward pass per candidate pick (every `stride`-th), full network,
    no batching, each pick scored by `pick_score`. The batched policies are tested against it."""
    depth, mask = _as_inputs(observation, mask)
    size, sigma = model.config.image_size, model.config.sigma
    picks = candidate_picks(mask, stride)
    device = next(model.parameters()).device
    obs = torch.from_numpy(depth)[None, None].to(device)
    best, maps = [], []
    model.eval()
    with torch.no_grad():
        for p in picks:
            pick_map = torch.from_numpy(gaussian_heatmaps(p[None].astype(np.float64), size, sigma))[None].to(device)
            logits = model(obs, pick_map)[0, 0]
            best.append(pick_score(logits[None], score_window)[0])
            maps.append(logits)
    best_t = torch.stack(best)
    k = int(torch.argmax(best_t))
    return _decision(picks, best_t, maps[k], k, size)


def bfloat16_is_fast(device: torch.device) -> bool:
    """Whether this CPU has native bfloat16 matrix units (AMX or AVX512-BF16), where bfloat16
    convolutions run faster than float32 (docs/design.md, section 8). Elsewhere bfloat16 is
    emulated and slower, so the coarse-to-fine search screens in float32."""
    if device.type != "cpu":
        return False
    cpu = torch.cpu
    return bool(getattr(cpu, "_is_amx_tile_supported", lambda: False)()
                or getattr(cpu, "_is_avx512_bf16_supported", lambda: False)())


class PickScorer:
    """PickToPlace's network on one observation: the score (`pick_score` over `score_window`) of
    any set of candidate picks.

    Candidates go through the network `batch_size` at a time, in channels_last memory format (on
    CPU this gives bit-for-bit the logits of one-at-a-time evaluation; the tests check the same pick
    and place), with the observation expanded, not copied. Call under `torch.inference_mode`.
    """

    def __init__(self, model: PickToPlace, depth: np.ndarray, batch_size: int = 32,
                 channels_last: bool = True, score_window: int = SCORE_WINDOW) -> None:
        self.model = model
        self.score_window = check_score_window(score_window)
        self.device = next(model.parameters()).device
        self.size = model.config.image_size
        self.batch_size = int(batch_size)
        self.channels_last = bool(channels_last)
        self.obs = torch.from_numpy(np.asarray(depth, dtype=np.float32))[None, None].to(self.device)

    def score(self, picks: np.ndarray, bfloat16: bool = False) -> tuple[torch.Tensor, int, torch.Tensor]:
        """The score of each pick (a logit, `pick_score`), the index of the first best, and that
        pick's logit map (float32 logits; with `bfloat16`, computed under bfloat16 autocast)."""
        size, sigma = self.size, self.model.config.sigma
        parts, chosen, best_value, best_index = [], None, -np.inf, 0
        for start in range(0, len(picks), self.batch_size):
            chunk = picks[start:start + self.batch_size]
            maps = torch.from_numpy(gaussian_heatmaps(chunk.astype(np.float64), size, sigma))[:, None]
            x = self.model.inputs(self.obs.expand(len(chunk), -1, -1, -1), maps.to(self.device))
            if self.channels_last:
                x = x.contiguous(memory_format=torch.channels_last)
            with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=bfloat16):
                logits = self.model.body(x)[:, 0].float()  # (n, H, W): the network on its input channels
            top = pick_score(logits, self.score_window)
            parts.append(top)
            j = int(torch.argmax(top))
            if float(top[j]) > best_value:  # strict: the first maximum wins, as torch.argmax
                best_value, best_index, chosen = float(top[j]), start + j, logits[j].clone()
        if chosen is None:
            raise ValueError("the network gave no finite place logit for any pick (NaN weights or input?)")
        return torch.cat(parts), best_index, chosen


class PickSearch(Protocol):
    """Which picks a PickToPlace policy scores, and which it returns: a search strategy."""

    name: ClassVar[str]

    def __call__(self, scorer: PickScorer, mask: np.ndarray) -> Decision: ...


@dataclass(frozen=True)
class ExhaustiveSearch:
    """The reference: score every pick on the mask (every `stride`-th row and column with `stride`
    > 1, the paper's validation grid at 2) in float32 and take the best. The same pick and place as
    `naive_decide`."""

    stride: int = 1
    name: ClassVar[str] = "exhaustive"

    def __post_init__(self) -> None:
        if int(self.stride) < 1:
            raise ValueError(f"stride must be >= 1, got {self.stride}")

    def __call__(self, scorer: PickScorer, mask: np.ndarray) -> Decision:
        picks = candidate_picks(mask, self.stride)
        best, k, chosen = scorer.score(picks)
        return _decision(picks, best, chosen, k, scorer.size)


def neighbourhood_mean(scores: np.ndarray, mask: np.ndarray, radius: int) -> np.ndarray:
    """Each mask pixel's mean score over the scored mask pixels within `radius` of it (a
    (2r+1)-square window; unscored pixels are NaN in `scores` and count as absent); -inf off the
    mask and where no pixel of the window is scored."""
    if isinstance(radius, bool) or not (isinstance(radius, (int, np.integer)) and radius >= 0):
        raise ValueError(f"radius must be a whole number >= 0, got {radius!r}")
    mask = np.asarray(mask, dtype=bool)
    scores = np.asarray(scores, dtype=np.float64)
    if scores.shape != mask.shape:
        raise ValueError(f"scores and mask must have one shape, got {scores.shape} and {mask.shape}")
    present = mask & np.isfinite(scores)
    r, (h, w) = int(radius), mask.shape
    value = np.pad(np.where(present, scores, 0.0), r)
    weight = np.pad(present.astype(np.float64), r)
    total, count = np.zeros(mask.shape), np.zeros(mask.shape)
    for dy in range(2 * r + 1):
        for dx in range(2 * r + 1):
            total += value[dy:dy + h, dx:dx + w]
            count += weight[dy:dy + h, dx:dx + w]
    out = np.full(mask.shape, -np.inf)
    usable = mask & (count > 0)
    out[usable] = total[usable] / count[usable]
    return out


@dataclass(frozen=True)
class NeighbourhoodSearch:
    """Take the pick whose neighbourhood scores best, not the best single pick.

    A pick's rank is the mean of the place-map peaks (probabilities) of the mask pixels within
    `radius` pixels of it (a (2r+1)-square window), so a pick that scores high among low
    neighbours (a lone spike) no longer beats a region that scores high throughout. The place is
    the argmax of the chosen pick's own place map.

    With `exhaustive` it scores every pick. Otherwise it scores the stride-2 grid and the pixels
    within `edge_band` of the outline (as `CoarseToFineSearch`), then every pick in the windows of
    the `refine_top` best-ranked picks, then, while the best-ranked pick's window holds an unscored
    pick, that window: the pick it returns has its whole window scored, so its rank is exact. With
    `radius` 0 and `exhaustive` it is `ExhaustiveSearch` (for logits below about 36); with `radius` 0
    alone it is the best pick of the grid and the band, without refinement.
    """

    radius: int = 2
    exhaustive: bool = False
    refine_top: int = 8
    edge_band: int = 2
    name: ClassVar[str] = "neighbourhood"

    def __post_init__(self) -> None:
        for field in ("radius", "refine_top", "edge_band"):
            value = getattr(self, field)
            least = 0 if field == "radius" else 1
            if isinstance(value, bool) or not (isinstance(value, (int, np.integer)) and value >= least):
                raise ValueError(f"{field} must be a whole number >= {least}, got {value!r}")

    def __call__(self, scorer: PickScorer, mask: np.ndarray) -> Decision:
        picks = candidate_picks(mask)  # row-major, as the exhaustive search, so ties break alike
        index = np.full(mask.shape, -1, np.int64)
        index[picks[:, 1], picks[:, 0]] = np.arange(len(picks))
        logits = torch.full((len(picks),), -torch.inf)
        scored = np.zeros(len(picks), bool)
        peaks = np.full(mask.shape, np.nan)
        r = int(self.radius)

        def score(rows: np.ndarray) -> None:
            todo = np.unique(rows[~scored[rows]])
            if len(todo):
                top, _, _ = scorer.score(picks[todo])
                logits[todo] = top.cpu()
                scored[todo] = True
                # probabilities in float64: distinct logits below about 36 stay distinct (above, they round to 1)
                peaks[picks[todo, 1], picks[todo, 0]] = torch.sigmoid(top.double()).cpu().numpy()

        def window(rows: np.ndarray) -> np.ndarray:
            offsets = np.array([(dx, dy) for dy in range(-r, r + 1) for dx in range(-r, r + 1)])
            xy = (picks[rows][:, None, :] + offsets[None]).reshape(-1, 2)
            inside = (xy >= 0).all(axis=1) & (xy < np.array(mask.shape[::-1])).all(axis=1)
            found = index[xy[inside, 1], xy[inside, 0]]
            return found[found >= 0]

        def ranking() -> np.ndarray:
            ranks = neighbourhood_mean(peaks, mask, r)[picks[:, 1], picks[:, 0]]
            return np.argsort(-ranks, kind="stable")  # ties: row-major order

        if self.exhaustive:
            score(np.arange(len(picks)))
        else:
            coarse = candidate_picks(mask, 2)
            edge = np.argwhere(mask_edge(mask, self.edge_band))[:, ::-1]
            score(np.concatenate([index[coarse[:, 1], coarse[:, 0]], index[edge[:, 1], edge[:, 0]]]))
            score(window(ranking()[:self.refine_top]))
            while True:
                around = window(ranking()[:1])
                if scored[around].all():
                    break
                score(around)
        k = int(ranking()[0])
        _, _, chosen = scorer.score(picks[[k]])
        rows = np.nonzero(scored)[0]
        return _decision(picks[rows], logits[rows], chosen, int(np.searchsorted(rows, k)), scorer.size)


SCREENS = ("auto", "float32", "bfloat16")


@dataclass(frozen=True)
class CoarseToFineSearch:
    """Score under half of the picks and return a float32-exact local maximum of the scores.

    It scores the picks on a stride-2 grid and every pixel within `edge_band` pixels of the cloth's
    outline, then the full-resolution neighbours of the `refine_top` best, then climbs: while the
    best pick so far has a mask neighbour not yet scored, it scores those. The band is there
    because demonstrated picks lie on the cloth's edge (snapped 1-2 px inside it) and a trained
    network's best pick is often a lone spike there (docs/design.md, section 8).

    `screen` is the precision of that search: "bfloat16" (what "auto" picks on a CPU with native
    bfloat16 units, `bfloat16_is_fast`) screens faster; the `verify_top` best screened picks are then
    re-scored in float32 and the climb is repeated on float32 scores, so the returned pick is a
    float32-exact local maximum with its float32 place map. Picks scored only in the screen keep
    their bfloat16 scores in `Decision.pick_scores`; unscored picks are NaN there, so figures of the
    pick map over the whole cloth use `ExhaustiveSearch`. It is approximate only in which picks it
    looks at: on another CPU "auto" may choose float32 and, rarely, another of near-tied picks.
    """

    refine_top: int = 32
    screen: str = "auto"
    verify_top: int = 16
    edge_band: int = 2
    name: ClassVar[str] = "coarse-to-fine"

    def __post_init__(self) -> None:
        if int(self.refine_top) < 1:
            raise ValueError(f"refine_top must be >= 1, got {self.refine_top}")
        if self.screen not in SCREENS:
            raise ValueError(f"screen must be one of {SCREENS}, got {self.screen!r}")
        if int(self.verify_top) < 1:
            raise ValueError(f"verify_top must be >= 1, got {self.verify_top}")
        if int(self.edge_band) < 1:
            raise ValueError(f"edge_band must be >= 1, got {self.edge_band}")

    def precision(self, device: torch.device) -> str:
        """The precision it screens in on `device`: `screen`, with "auto" resolved."""
        if self.screen != "auto":
            return self.screen
        return "bfloat16" if bfloat16_is_fast(device) else "float32"

    def __call__(self, scorer: PickScorer, mask: np.ndarray) -> Decision:
        picks = candidate_picks(mask)  # row-major, as the exhaustive search, so ties break alike
        index = np.full(mask.shape, -1, np.int64)
        index[picks[:, 1], picks[:, 0]] = np.arange(len(picks))

        def neighbours(rows: np.ndarray) -> np.ndarray:
            xy = picks[rows][:, None, :] + np.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)])[None]
            xy = xy.reshape(-1, 2)
            inside = (xy >= 0).all(axis=1) & (xy < np.array(mask.shape[::-1])).all(axis=1)
            found = index[xy[inside, 1], xy[inside, 0]]
            return found[found >= 0]

        screen = self.precision(scorer.device)
        screened = _Scores(scorer, picks, bfloat16=screen == "bfloat16")
        coarse = candidate_picks(mask, 2)
        edge = np.argwhere(mask_edge(mask, self.edge_band))[:, ::-1]
        screened.score(np.concatenate([index[coarse[:, 1], coarse[:, 0]], index[edge[:, 1], edge[:, 0]]]))
        screened.score(neighbours(screened.ranking()[:self.refine_top]))
        screened.climb(neighbours)
        if screen == "float32":
            final = screened
        else:  # verify in float32: the best screened picks, then climb on exact scores
            final = _Scores(scorer, picks, bfloat16=False)
            final.score(screened.ranking()[:self.verify_top])
            final.climb(neighbours)
        best = int(torch.argmax(final.values))
        chosen = final.leaders.get(best)
        if chosen is None:  # the best pick led no batch of its own: its map, from one more pass
            _, _, chosen = scorer.score(picks[[best]])
        values = torch.where(torch.from_numpy(final.scored), final.values, screened.values)
        rows = np.nonzero(screened.scored | final.scored)[0]
        return _decision(picks[rows], values[rows], chosen, int(np.searchsorted(rows, best)), scorer.size)


class _Scores:
    """The coarse-to-fine search's book of scored picks, in one precision."""

    def __init__(self, scorer: PickScorer, picks: np.ndarray, bfloat16: bool) -> None:
        self.scorer, self.picks, self.bfloat16 = scorer, picks, bfloat16
        self.values = torch.full((len(picks),), -torch.inf)
        self.scored = np.zeros(len(picks), bool)
        self.leaders: dict[int, torch.Tensor] = {}  # the place map of each batch's best pick

    def score(self, candidates: np.ndarray) -> None:
        todo = np.unique(candidates[~self.scored[candidates]])
        if len(todo):
            top, k, chosen = self.scorer.score(self.picks[todo], self.bfloat16)
            self.values[todo] = top.cpu()
            self.scored[todo] = True
            self.leaders[int(todo[k])] = chosen

    def ranking(self) -> np.ndarray:
        """Scored picks, best first (ties: row-major order)."""
        order = torch.argsort(self.values, descending=True, stable=True).numpy()
        return order[: int(self.scored.sum())]

    def climb(self, neighbours) -> None:
        """Score the best pick's neighbours until they are all scored: a local maximum."""
        while True:
            best = int(torch.argmax(self.values))  # the first maximum in row-major order
            around = neighbours(np.array([best]))
            if self.scored[around].all():
                return
            self.score(around)


class PickToPlacePolicy:
    """PickToPlace's policy: the best-scoring pick on the cloth and the argmax of its place map.

    `search` is the strategy that chooses which picks to score and which to take
    (`CoarseToFineSearch()` by default, `ExhaustiveSearch()` for the reference,
    `NeighbourhoodSearch()` for the best neighbourhood of picks); `score_window` is the square a
    pick's score averages its place probabilities over (`pick_score`; 1: the paper's peak).
    `batch_size` picks go through the network at once; `channels_last` (default) halves the CPU
    time. Small batches beat large ones on a 2-core CPU (the activations stay in cache;
    docs/design.md, section 8); on a GPU, pass a larger batch. The device is the model's.
    """

    def __init__(self, model: PickToPlace, search: PickSearch | None = None, batch_size: int = 32,
                 channels_last: bool = True, score_window: int = SCORE_WINDOW) -> None:
        if not isinstance(model, PickToPlace):
            raise TypeError(f"PickToPlacePolicy needs a PickToPlace network, got {type(model).__name__}")
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if search is not None and not callable(search):
            raise TypeError(f"search must be a search strategy such as ExhaustiveSearch(), got {search!r}")
        self.model = model.eval()
        self.search: PickSearch = pick_search(DEFAULT_PICK_RULE) if search is None else search
        self.batch_size = int(batch_size)
        self.channels_last = bool(channels_last)
        self.score_window = check_score_window(score_window)
        self.device = next(model.parameters()).device

    @property
    def size(self) -> int:
        return self.model.config.image_size

    def _scorer(self, observation, mask) -> tuple[PickScorer, np.ndarray]:
        depth, mask = _as_inputs(observation, mask)
        if depth.shape != (self.size, self.size):
            raise ValueError(f"observation must be {self.size}x{self.size}, got {depth.shape}")
        return PickScorer(self.model, depth, self.batch_size, self.channels_last, self.score_window), mask

    def decide(self, observation: Observation | np.ndarray, mask: np.ndarray | None = None,
               search: PickSearch | None = None) -> Decision:
        """The pick and place for a 64x64 observation (an `Observation`, or a depth array + `mask`),
        found by the policy's search (or `search`). Raises ValueError for an empty mask."""
        with torch.inference_mode():
            scorer, mask = self._scorer(observation, mask)
            return (self.search if search is None else search)(scorer, mask)

    def place_given(self, observation: Observation | np.ndarray, pick, mask: np.ndarray | None = None) -> Decision:
        """The place for a pick chosen elsewhere (a demonstrator's, a user's click): the argmax of that
        pick's place map. `pick` is (x, y) in observation pixels, rounded, and must lie on the mask.

        This is the network's place prediction on its own, without its pick rule: what
        `handfold.evaluation.diagnostics` and the evaluation's "human_pick" method measure. The
        decision's `pick_scores` hold only this pick's score.
        """
        with torch.inference_mode():
            scorer, mask = self._scorer(observation, mask)
            xy = np.rint(np.asarray(pick, dtype=np.float64)).astype(np.int64).reshape(-1)
            if xy.shape != (2,) or not (0 <= xy[0] < self.size and 0 <= xy[1] < self.size):
                raise ValueError(f"pick must be one (x, y) pixel inside the {self.size}x{self.size} observation, "
                                 f"got {pick}")
            if not mask[xy[1], xy[0]]:
                raise ValueError(f"pick {tuple(int(v) for v in xy)} is off the cloth mask")
            best, k, chosen = scorer.score(xy[None])
        return _decision(xy[None], best, chosen, k, self.size)

    def act(self, frame: "Frame", camera: CameraModel) -> PolicyAction:
        """Observe a camera `Frame` through `camera`, decide, and map the action (`policy_action`)."""
        return act_on_frame(self, frame, camera)


class PickPlacePolicy:
    """The Pick+Place baseline's policy: one forward pass gives a pick map and a place map.

    The pick is the pick map's argmax; one predicted off the cloth is moved to the nearest mask pixel
    (the paper's rule). The place is the place map's argmax, chosen independently of the pick: this
    is what the baseline lacks, and why its pick and place need not correspond.
    """

    def __init__(self, model: PickPlace) -> None:
        if not isinstance(model, PickPlace):
            raise TypeError(f"PickPlacePolicy needs a PickPlace network, got {type(model).__name__}")
        self.model = model.eval()
        self.device = next(model.parameters()).device

    @property
    def size(self) -> int:
        return self.model.config.image_size

    def decide(self, observation: Observation | np.ndarray, mask: np.ndarray | None = None) -> Decision:
        """The pick and place for a 64x64 observation (an `Observation`, or a depth array + `mask`).
        Raises ValueError for an empty mask."""
        depth, mask = _as_inputs(observation, mask)
        if depth.shape != (self.size, self.size):
            raise ValueError(f"observation must be {self.size}x{self.size}, got {depth.shape}")
        on_cloth = candidate_picks(mask)  # raises for an empty mask
        with torch.inference_mode():
            logits = self.model(torch.from_numpy(depth)[None, None].to(self.device))[0].float().cpu().numpy()
        pick_logits, place_logits = logits[0], logits[1]
        flat = int(np.argmax(pick_logits))
        pick = np.array([flat % self.size, flat // self.size], dtype=np.int64)
        if not mask[pick[1], pick[0]]:
            pick = on_cloth[int(np.argmin(np.sum((on_cloth - pick) ** 2, axis=1)))].copy()
        flat = int(np.argmax(place_logits))
        place = np.array([flat % self.size, flat // self.size], dtype=np.int64)
        pick_map = (1.0 / (1.0 + np.exp(-pick_logits))).astype(np.float32)
        place_map = (1.0 / (1.0 + np.exp(-place_logits))).astype(np.float32)
        return Decision(pick=pick, place=place, score=float(pick_map[pick[1], pick[0]]),
                        pick_scores=pick_map, place_map=place_map)

    def act(self, frame: "Frame", camera: CameraModel) -> PolicyAction:
        """Observe a camera `Frame` through `camera`, decide, and map the action (`policy_action`)."""
        return act_on_frame(self, frame, camera)


class RandomPolicy:
    """The floor: a uniformly random pick on the cloth mask and a uniformly random place anywhere in
    the 64x64 workspace, mapped to the table as the learned policies' are. Seeded."""

    def __init__(self, seed: int, size: int = OBSERVATION_SIZE) -> None:
        self.rng = np.random.default_rng(seed)
        self._size = int(size)

    @property
    def size(self) -> int:
        return self._size

    def decide(self, observation: Observation | np.ndarray, mask: np.ndarray | None = None) -> Decision:
        """A random pick on the observation's mask and a random place anywhere (64x64 pixels)."""
        _, mask = _as_inputs(observation, mask)
        picks = candidate_picks(mask)  # raises ValueError for an empty mask
        pick = picks[int(self.rng.integers(len(picks)))].copy()
        place = self.rng.integers(0, self.size, size=2).astype(np.int64)
        uniform = np.full((self.size, self.size), 1.0 / mask.sum(), np.float32)
        pick_scores = np.where(mask, uniform, np.nan).astype(np.float32)
        place_map = np.full((self.size, self.size), 1.0 / self.size**2, np.float32)
        return Decision(pick=pick, place=place, score=float(pick_scores[pick[1], pick[0]]),
                        pick_scores=pick_scores, place_map=place_map)

    def act(self, frame: "Frame", camera: CameraModel) -> PolicyAction:
        """Observe a camera `Frame` through `camera`, decide, and map the action (`policy_action`)."""
        return act_on_frame(self, frame, camera)


#: The pick rules by name (`pick_search`): what `handfold evaluate --pick-rule` chooses from.
PICK_RULES = ("coarse-to-fine", "neighbourhood", "exhaustive")
#: The rule a `PickToPlacePolicy` picks by unless it is given a search.
DEFAULT_PICK_RULE = "coarse-to-fine"


def check_pick_rule(rule: str) -> str:
    """`rule` if it names one of `PICK_RULES`; a ValueError otherwise."""
    if rule not in PICK_RULES:
        raise ValueError(f"pick rule must be one of {', '.join(PICK_RULES)}, got {rule!r}")
    return rule


def pick_search(rule: str) -> PickSearch:
    """The search strategy of a PickToPlace pick rule named in `PICK_RULES`, with its defaults."""
    searches = {"coarse-to-fine": CoarseToFineSearch, "neighbourhood": NeighbourhoodSearch,
                "exhaustive": ExhaustiveSearch}
    return searches[check_pick_rule(rule)]()


def make_policy(model: PickToPlace | PickPlace, search: PickSearch | None = None,
                score_window: int | None = None) -> Policy:
    """The policy that goes with `model`'s architecture; `search` and `score_window` are a
    PickToPlace network's search strategy and pick score (None: the defaults; a Pick+Place network
    has neither: a TypeError if one is given)."""
    if isinstance(model, PickPlace):
        if search is not None or score_window is not None:
            raise TypeError("a Pick+Place network reads its pick off its pick map: it takes no search strategy "
                            "or score window")
        return PickPlacePolicy(model)
    return PickToPlacePolicy(model, search, score_window=SCORE_WINDOW if score_window is None else score_window)

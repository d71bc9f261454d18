"""The policies: PickToPlace scores every pick on the cloth and places where its place map peaks;
the Pick+Place baseline reads a pick and a place off its two maps (torch).

For each candidate pick p on the cloth mask the network gives a place map; p's score is that map's
maximum probability (sigmoid of the logits), and the policy returns the best pick and its argmax
place. The paper's code scored every 2nd mask pixel in batches of 1000; here every mask pixel at
full 64x64 resolution (a `stride` of 2 reproduces the paper's, and is what validation uses).

Fast: candidates go through the network in batches, in channels_last memory format, under
`torch.inference_mode`; on CPU this gives bit-for-bit the logits of one-at-a-time evaluation
(measured; the tests check the same pick and place). On top, the default coarse-to-fine search
(`Policy`) scores under half of the picks, and on a CPU with native bfloat16 units it screens them
in bfloat16 and re-scores the best in float32, so the answer it returns is float32-exact. It is
approximate only in which picks it looks at; `benchmarks/policy_latency.py` measures how often it
agrees with the exhaustive search on validation observations. Splitting the first conv into an
observation part computed once plus a per-pick Gaussian response would save ~1% of the work (the
first conv is 0.6 M of the width-8 network's ~51 M multiply-adds per pick), so it is left out.
Ranking uses the max *logit* (sigmoid is monotonic, and logits do not saturate to ties at 1.0).
`naive_decide` is the straightforward one-pick-at-a-time evaluation it is measured against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .dataset import Observation, ObservationGeometry, gaussian_heatmaps, observe_frame
from .models import PickPlace, PickToPlace


@dataclass(frozen=True)
class Decision:
    """One pick-and-place choice in 64x64 observation pixels (x, y) = (column, row)."""

    pick: np.ndarray  # (2,) int
    place: np.ndarray  # (2,) int
    score: float  # max place probability of the chosen pick
    pick_scores: np.ndarray  # (64, 64) float32: each scored pick's max place probability, NaN elsewhere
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
    flat = int(np.argmax(chosen_logits.cpu().numpy()))
    place = np.array([flat % size, flat // size], dtype=np.int64)
    return Decision(pick=picks[k].copy(), place=place, score=float(scores[picks[k, 1], picks[k, 0]]),
                    pick_scores=scores, place_map=place_map)


def naive_decide(model: PickToPlace, observation, mask=None, stride: int = 1) -> Decision:
    """Reference evaluation: one forward pass per candidate pick, full network, no batching."""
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
            best.append(logits.max())
            maps.append(logits)
    best_t = torch.stack(best)
    k = int(torch.argmax(best_t))
    return _decision(picks, best_t, maps[k], k, size)


SEARCHES = ("exhaustive", "coarse-to-fine")
SCREENS = ("auto", "float32", "bfloat16")


def bfloat16_is_fast(device: torch.device) -> bool:
    """Whether this CPU has native bfloat16 matrix units (AMX or AVX512-BF16), where bfloat16
    convolutions run 2-3x faster than float32 (measured, width-8 network). Elsewhere bfloat16 is
    emulated and slower, so the coarse-to-fine search screens in float32."""
    if device.type != "cpu":
        return False
    cpu = torch.cpu
    return bool(getattr(cpu, "_is_amx_tile_supported", lambda: False)()
                or getattr(cpu, "_is_avx512_bf16_supported", lambda: False)())


class Policy:
    """Batched evaluation of a PickToPlace network over the picks on the cloth.

    `search="exhaustive"` scores every mask pixel (every `stride`-th with `stride` > 1) in float32:
    exact, the same pick and place as `naive_decide`. `search="coarse-to-fine"` (the default) scores
    the picks on a stride-2 grid and every pixel within `edge_band` pixels of the cloth's outline,
    then the full-resolution neighbours of the `refine_top` best, then climbs: while the best pick so
    far has a mask neighbour not yet scored, it scores those. Why the band: the demonstrated picks lie
    on the cloth's edge (snapped 1-2 px inside it), and a trained network's best pick is often a lone
    spike there, above neighbours that score 10x lower; with the outline alone the search missed
    2 of 110 validation observations, with a 2-px band none (of 260, in simulation on exact scores).

    `screen` is the precision of that search: "bfloat16" (what "auto" picks on a CPU with AMX or
    AVX512-BF16) runs 2x faster; the `verify_top` best screened picks are then re-scored in float32
    and the climb is repeated on float32 scores, so the returned pick is a float32-exact local
    maximum with its float32 place map. Picks scored only in the screen keep their bfloat16 scores
    in `Decision.pick_scores` (close, not exact: a trained net's logits moved by up to 0.7).
    "float32" screens in float32. Unscored picks are NaN in `Decision.pick_scores`, so figures of
    the pick map over the whole cloth use the exhaustive search. On another CPU "auto" may choose
    float32 and, rarely, another of near-tied picks.

    `batch_size` picks go through the network at once; `channels_last` (default) halves the CPU
    time. Small batches (16-32) beat large ones on a 2-core CPU (the activations stay in cache;
    width-8 network, flat cloth: 0.58 s at 32 vs 0.71 s at 128). On a GPU, pass a larger batch. The
    device is the model's.
    """

    def __init__(self, model: PickToPlace, batch_size: int = 32, stride: int = 1,
                 channels_last: bool = True, search: str = "coarse-to-fine", refine_top: int = 32,
                 screen: str = "auto", verify_top: int = 16, edge_band: int = 2) -> None:
        if not isinstance(model, PickToPlace):
            raise TypeError(f"Policy needs a PickToPlace network, got {type(model).__name__}")
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if search not in SEARCHES:
            raise ValueError(f"search must be one of {SEARCHES}, got {search!r}")
        if int(refine_top) < 1:
            raise ValueError(f"refine_top must be >= 1, got {refine_top}")
        if screen not in SCREENS:
            raise ValueError(f"screen must be one of {SCREENS}, got {screen!r}")
        if int(verify_top) < 1:
            raise ValueError(f"verify_top must be >= 1, got {verify_top}")
        if int(edge_band) < 1:
            raise ValueError(f"edge_band must be >= 1, got {edge_band}")
        self.model = model.eval()
        self.batch_size = int(batch_size)
        self.stride = int(stride)
        self.channels_last = bool(channels_last)
        self.search = search
        self.refine_top = int(refine_top)
        self.verify_top = int(verify_top)
        self.edge_band = int(edge_band)
        self.device = next(model.parameters()).device
        if screen == "auto":
            screen = "bfloat16" if bfloat16_is_fast(self.device) else "float32"
        #: the precision the coarse-to-fine search screens picks in (float32 verifies the best)
        self.screen = screen

    @property
    def size(self) -> int:
        return self.model.config.image_size

    def _score(self, obs: torch.Tensor, picks: np.ndarray,
               bfloat16: bool = False) -> tuple[torch.Tensor, int, torch.Tensor]:
        """Max place logit of each pick, the index of the first best, and that pick's logit map
        (float32 logits; with `bfloat16`, computed under bfloat16 autocast)."""
        size, sigma = self.size, self.model.config.sigma
        parts, chosen, best_value, best_index = [], None, -np.inf, 0
        for start in range(0, len(picks), self.batch_size):
            chunk = picks[start:start + self.batch_size]
            maps = torch.from_numpy(gaussian_heatmaps(chunk.astype(np.float64), size, sigma))[:, None]
            x = torch.cat([obs.expand(len(chunk), -1, -1, -1), maps.to(self.device)], dim=1)
            if self.channels_last:
                x = x.contiguous(memory_format=torch.channels_last)
            with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=bfloat16):
                logits = self.model.body(x)[:, 0].float()  # (n, H, W): the network on its 2-channel input
            top = logits.flatten(1).amax(dim=1)
            parts.append(top)
            j = int(torch.argmax(top))
            if float(top[j]) > best_value:  # strict: the first maximum wins, as torch.argmax
                best_value, best_index, chosen = float(top[j]), start + j, logits[j].clone()
        if chosen is None:
            raise ValueError("the network gave no finite place logit for any pick (NaN weights or input?)")
        return torch.cat(parts), best_index, chosen

    def decide(self, observation, mask=None, stride: int | None = None, search: str | None = None) -> Decision:
        """The pick and place for a 64x64 observation (an `Observation`, or a depth array + `mask`).

        `stride` > 1 scores only the picks on that grid, exhaustively (the paper's validation);
        `search` overrides the policy's. Raises ValueError for an empty mask.
        """
        depth, mask = _as_inputs(observation, mask)
        if depth.shape != (self.size, self.size):
            raise ValueError(f"observation must be {self.size}x{self.size}, got {depth.shape}")
        stride = self.stride if stride is None else int(stride)
        search = self.search if search is None else search
        if search not in SEARCHES:
            raise ValueError(f"search must be one of {SEARCHES}, got {search!r}")
        with torch.inference_mode():
            obs = torch.from_numpy(depth)[None, None].to(self.device)
            if search == "exhaustive" or stride > 1:
                picks = candidate_picks(mask, stride)
                best, k, chosen = self._score(obs, picks)
                return _decision(picks, best, chosen, k, self.size)
            return self._coarse_to_fine(obs, mask)

    def place_given(self, observation: "Observation | np.ndarray", pick, mask: np.ndarray | None = None) -> Decision:
        """The place for a pick chosen elsewhere (a demonstrator's, a user's click): the argmax of that
        pick's place map. `pick` is (x, y) in observation pixels, rounded, and must lie on the mask.

        This is the network's place prediction on its own, without its pick rule: what
        `handfold.evaluation.diagnostics` and the evaluation's "human_pick" method measure. The
        decision's `pick_scores` hold only this pick's score.
        """
        depth, mask = _as_inputs(observation, mask)
        if depth.shape != (self.size, self.size):
            raise ValueError(f"observation must be {self.size}x{self.size}, got {depth.shape}")
        xy = np.rint(np.asarray(pick, dtype=np.float64)).astype(np.int64).reshape(-1)
        if xy.shape != (2,) or not (0 <= xy[0] < self.size and 0 <= xy[1] < self.size):
            raise ValueError(f"pick must be one (x, y) pixel inside the {self.size}x{self.size} observation, got {pick}")
        if not mask[xy[1], xy[0]]:
            raise ValueError(f"pick {tuple(int(v) for v in xy)} is off the cloth mask")
        with torch.inference_mode():
            obs = torch.from_numpy(depth)[None, None].to(self.device)
            best, k, chosen = self._score(obs, xy[None])
        return _decision(xy[None], best, chosen, k, self.size)

    def _coarse_to_fine(self, obs: torch.Tensor, mask: np.ndarray) -> Decision:
        picks = candidate_picks(mask)  # row-major, as the exhaustive search, so ties break alike
        index = np.full(mask.shape, -1, np.int64)
        index[picks[:, 1], picks[:, 0]] = np.arange(len(picks))

        def neighbours(rows: np.ndarray) -> np.ndarray:
            xy = picks[rows][:, None, :] + np.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)])[None]
            xy = xy.reshape(-1, 2)
            inside = (xy >= 0).all(axis=1) & (xy < np.array(mask.shape[::-1])).all(axis=1)
            found = index[xy[inside, 1], xy[inside, 0]]
            return found[found >= 0]

        screened = _Scores(self, obs, picks, bfloat16=self.screen == "bfloat16")
        coarse = candidate_picks(mask, 2)
        edge = np.argwhere(mask_edge(mask, self.edge_band))[:, ::-1]
        screened.score(np.concatenate([index[coarse[:, 1], coarse[:, 0]], index[edge[:, 1], edge[:, 0]]]))
        screened.score(neighbours(screened.ranking()[:self.refine_top]))
        screened.climb(neighbours)
        if self.screen == "float32":
            final = screened
        else:  # verify in float32: the best screened picks, then climb on exact scores
            final = _Scores(self, obs, picks, bfloat16=False)
            final.score(screened.ranking()[:self.verify_top])
            final.climb(neighbours)
        best = int(torch.argmax(final.values))
        chosen = final.leaders.get(best)
        if chosen is None:  # the best pick led no batch of its own: its map, from one more pass
            _, _, chosen = self._score(obs, picks[[best]])
        values = torch.where(torch.from_numpy(final.scored), final.values, screened.values)
        rows = np.nonzero(screened.scored | final.scored)[0]
        return _decision(picks[rows], values[rows], chosen, int(np.searchsorted(rows, best)), self.size)

    def act(self, frame, camera) -> PolicyAction:
        """Observe a cloth-world `Frame` through `camera`, decide, and map the action to camera pixels
        and table points (on the cloth's observed surface) for `world.pick_and_place`."""
        return act_on_frame(self, frame, camera)


class _Scores:
    """The coarse-to-fine search's book of scored picks, in one precision."""

    def __init__(self, policy: Policy, obs: torch.Tensor, picks: np.ndarray, bfloat16: bool) -> None:
        self.policy, self.obs, self.picks, self.bfloat16 = policy, obs, picks, bfloat16
        self.values = torch.full((len(picks),), -torch.inf)
        self.scored = np.zeros(len(picks), bool)
        self.leaders: dict[int, torch.Tensor] = {}  # the place map of each batch's best pick

    def score(self, candidates: np.ndarray) -> None:
        todo = np.unique(candidates[~self.scored[candidates]])
        if len(todo):
            top, k, chosen = self.policy._score(self.obs, self.picks[todo], self.bfloat16)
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

    def decide(self, observation, mask=None, stride: int | None = None) -> Decision:
        """The pick and place for a 64x64 observation (an `Observation`, or a depth array + `mask`).

        `stride` is accepted for the `Policy` interface and ignored (one pass scores every pixel).
        Raises ValueError for an empty mask.
        """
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

    def act(self, frame, camera) -> PolicyAction:
        """As `Policy.act`: observe, decide, and map the action to camera pixels and table points."""
        return act_on_frame(self, frame, camera)


def make_policy(model: PickToPlace | PickPlace, **options) -> "Policy | PickPlacePolicy":
    """The policy that goes with `model`'s architecture (`options` go to `Policy`)."""
    if isinstance(model, PickPlace):
        return PickPlacePolicy(model)
    return Policy(model, **options)


def act_on_frame(policy, frame, camera) -> PolicyAction:
    """Observe a cloth-world `Frame` through `camera`, let `policy` (anything with `decide` and
    `size`) decide, and map its decision to camera pixels, table points and the paper's grasp width."""
    observation = observe_frame(frame, camera)
    decision = policy.decide(observation)
    geometry = ObservationGeometry.of(camera, policy.size)
    pick_uv = geometry.to_camera(decision.pick)
    place_uv = geometry.to_camera(decision.place)
    pick_xy = geometry.to_table(decision.pick, camera, observation)
    place_xy = geometry.to_table(decision.place, camera, observation)
    return PolicyAction(decision, observation, pick_uv, place_uv, pick_xy, place_xy,
                        decision_grasp_width(observation, decision, geometry, camera))


def decision_grasp_width(observation: Observation, decision: Decision, geometry: ObservationGeometry,
                         camera) -> float:
    """The paper's grasp width on the 64x64 mask (imports the cloth world only here)."""
    from .world.actions import paper_grasp_width

    config = getattr(camera, "config", None)
    if config is None or not hasattr(config, "fx"):
        raise TypeError(f"need a handfold.world.Camera to size the grasp, got {type(camera).__name__}")
    pixel_size = geometry.crop[2] / geometry.size * float(config.distance) / float(config.fx)  # metres per 64x64 px
    pick_rc = (int(decision.pick[1]), int(decision.pick[0]))
    place_rc = (int(decision.place[1]), int(decision.place[0]))
    return float(paper_grasp_width(observation.mask, pick_rc, place_rc, pixel_size))

"""The scripted demonstrator: the "human" of the cloth world.

With privileged access to the particles it does what the paper's demonstrator does with one hand:
smooth the crumpled cloth, then fold it in half twice (corner to opposite corner, then the new two
ends together) into the small triangle, within 15 actions.

- **Smoothing**: find the largest patch of the cloth that already lies flat on the table the right
  side up (bottom layer, faces not turned over) and fit the flat square to it; the flaps folded over
  it and the bunched parts then belong where that square puts them. Pull a visible particle lying
  far from its place to where it belongs (top-layer pinch or wide grasp), or take a tucked-under
  corner together with what covers it. Like a person it looks a little ahead: it tries its few best
  candidates (plus a whole-cloth fit's) on a copy of the cloth and keeps the one that covers most;
  when none helps it looks at other misplaced spots and pulls a little past the place. Two moves
  no pull can make are also tried: when the cloth was folded over a flap lying beneath it, the
  other side up, it is laid back across the crease in one long move; and a flap tucked under the
  cloth is freed in two (fold back the layer over it so that the flap comes up on top, then pull
  towards the square again, which brings the flap out), planned together on copies of the cloth.
- **Folding**: once the cloth is smooth (or only two actions remain), pinch a corner and lay it on
  the opposite one (aiming also at where that corner belongs in the fitted square, in case it is
  curled), then lay one of the two remaining ends on the other, trying both, with a wide all-layer
  grasp. Each fold tries place points near the ideal one on a copy of the cloth and keeps the one
  whose silhouette best matches the ideal (the big triangle; then, as the camera sees it, the small
  goal triangle with both corner pairs together), as a person adjusts a fold by eye. A smooth
  cloth is folded from a random corner; an imperfect one (smoothing ran out of actions or stalled)
  from the corner whose double fold, previewed, comes out best.

Which corner, which candidate and small grasp offsets are drawn from a seeded generator, so the
demonstrations vary like a human's but repeat exactly for a seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .actions import NARROW_GRASP, WIDE_GRASP
from .metrics import best_iou, fold_polygons
from .physics import ClothState
from .world import ClothWorld

SMOOTH_COVERAGE = 0.975
#: Coverage that laying the cloth back across a flap beneath it must add beyond the best pull.
UNDER_GAIN = 0.01
#: Hidden, misplaced particles that make a tucked flap worth two moves to free.
TUCK_PARTICLES = 15
#: A two-move plan for a tucked flap is looked for when the best pull adds less coverage than this,
#: and taken when it reaches this much more than the best pull.
UNCOVER_WHEN, UNCOVER_GAIN = 0.03, 0.02
#: How far (metres) the layer over a tucked flap is folded back to bring the flap up on top.
UNCOVER_DISTANCES = (0.09, 0.12)
#: Place points a fold tries around the ideal one: insets towards the source corner and sideways
#: offsets (metres).
FOLD_PLACES = ((0.0, 0.01, 0.02, 0.03, 0.04), (-0.01, 0.0, 0.01))


@dataclass(frozen=True)
class Action:
    """One pick-and-place in table coordinates (metres), with its grasp width and purpose."""

    pick: np.ndarray
    place: np.ndarray
    grasp_width: float
    phase: str  # "smooth", "fold1" or "fold2"

    def to_dict(self) -> dict:
        return {"pick": self.pick.tolist(), "place": self.place.tolist(),
                "grasp_width": self.grasp_width, "phase": self.phase}


def fit_flat(rest_xy: np.ndarray, xy: np.ndarray, margin: float) -> np.ndarray:
    """Where each particle would lie in the flat cloth best matching `xy` (orthogonal Procrustes).

    Reflection is allowed (the cloth may lie either side up); the flat cloth is then shifted so
    that it lies within |x|, |y| <= `margin` metres (on the table).
    """
    p = rest_xy - rest_xy.mean(axis=0)
    centre = xy.mean(axis=0)
    q = xy - centre
    u, _, vt = np.linalg.svd(p.T @ q)
    rot = u @ vt
    target = p @ rot + centre
    lo, hi = target.min(axis=0), target.max(axis=0)
    shift = np.clip(0.0, -margin - lo, margin - hi)
    return target + shift


def kabsch(source: np.ndarray, target: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Proper rotation `rot` and shift `t` minimising sum w |source @ rot + t - target|^2."""
    w = np.ones(len(source)) if weights is None else weights
    w = w / w.sum()
    ms, mt = w @ source, w @ target
    h = (source - ms).T @ ((target - mt) * w[:, None])
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    rot = u @ np.diag([1.0, d]) @ vt
    return rot, mt - ms @ rot


def face_orientation(rest_xy: np.ndarray, xy: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per particle: mean signed area of its faces now over their rest area (+1 flat face up, -1 flipped)."""
    def cross(q):
        a, b, c = q[faces[:, 0]], q[faces[:, 1]], q[faces[:, 2]]
        return (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    ratio = cross(xy) / cross(rest_xy)
    total = np.zeros(len(xy))
    count = np.zeros(len(xy))
    for k in range(3):
        np.add.at(total, faces[:, k], ratio)
        np.add.at(count, faces[:, k], 1.0)
    return total / np.maximum(count, 1.0)


def flat_fits(rest_xy: np.ndarray, grid_shape: tuple[int, int], positions: np.ndarray, faces: np.ndarray,
              floor: float, margin: float, min_patch: int = 12) -> list[tuple[int, np.ndarray]]:
    """Flat targets that keep a flat, bottom-layer patch of the cloth where it lies, largest first.

    A person smoothing a cloth leaves the part that already lies flat on the table alone and moves
    the flaps folded over it (their faces are turned over) and the bunched parts back into the square
    that patch belongs to. For each side up, the largest patch of particles that lie on the table (below `floor`) with
    their faces that side up (at least `min_patch` of them) gives one target: the flat square
    through that patch (rigidly fitted), shifted to lie within |x|, |y| <= `margin`. Returns
    (patch size, target) pairs, at most one per side, largest patch first.
    """
    xy = positions[:, :2]
    orient = face_orientation(rest_xy, xy, faces)
    low = positions[:, 2] < floor
    fits = []
    for sign in (1.0, -1.0):
        ok = (low & (orient * sign > 0.7)).reshape(grid_shape).astype(np.uint8)
        n, labels = cv2.connectedComponents(ok, connectivity=4)
        if n <= 1:
            continue
        sizes = np.bincount(labels.ravel())[1:]
        k = int(np.argmax(sizes)) + 1
        if sizes[k - 1] < min_patch:
            continue
        patch = labels.ravel() == k
        src = rest_xy * np.array([sign, 1.0])
        rot, t = kabsch(src[patch], xy[patch])
        target = src @ rot + t
        lo, hi = target.min(axis=0), target.max(axis=0)
        fits.append((int(sizes[k - 1]), target + np.clip(0.0, -margin - lo, margin - hi)))
    return sorted(fits, key=lambda f: -f[0])


def top_down_mask(positions: np.ndarray, faces: np.ndarray, pixel: float = 0.0025, half: float = 0.2) -> np.ndarray:
    """The cloth's silhouette seen straight from above, pixels of `pixel` metres (privileged, cheap)."""
    n = int(round(2 * half / pixel))
    img = np.zeros((n, n), dtype=np.uint8)
    uv = ((positions[:, :2] + half) / pixel * 4).round().astype(np.int32)
    cv2.fillPoly(img, list(uv[faces]), 1, lineType=cv2.LINE_8, shift=2)
    return img.astype(bool)


def top_down_area(positions: np.ndarray, faces: np.ndarray) -> int:
    """Cloth area seen from above, in 2.5 mm pixels (a cheap, privileged coverage)."""
    return int(np.count_nonzero(top_down_mask(positions, faces)))


def visible(positions: np.ndarray, radius: float, tolerance: float) -> np.ndarray:
    """Particles not covered by another layer: none higher within `radius` horizontally."""
    xy, z = positions[:, :2], positions[:, 2]
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
    higher = (d < radius) & (z[None, :] > z[:, None] + tolerance)
    return ~higher.any(axis=1)


def mirror(xy: np.ndarray, source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ideal fold bringing `source` onto `target`: mirrored positions and which particles move."""
    mid = (source + target) / 2
    normal = (target - mid) / np.linalg.norm(target - mid)
    side = (xy - mid) @ normal
    moved = side < 0
    out = xy.copy()
    out[moved] = xy[moved] - 2 * side[moved, None] * normal
    return out, moved


class ScriptedDemonstrator:
    """Privileged expert that smooths and double-folds the cloth of a `ClothWorld`."""

    def __init__(self, world: ClothWorld, seed: int, max_actions: int = 15,
                 smooth_coverage: float = SMOOTH_COVERAGE, candidates: int = 4, base_candidates: int = 3, hidden_candidates: int = 2,
                 under_candidates: int = 2, uncover_picks: int = 3) -> None:
        self.world = world
        self.rng = np.random.default_rng(seed)
        self.max_actions = max_actions
        self.smooth_coverage = smooth_coverage
        self.candidates = candidates
        self.base_candidates = base_candidates
        self.hidden_candidates = hidden_candidates
        self.under_candidates = under_candidates
        self.uncover_picks = uncover_picks
        #: grasp widths tried for the first fold: a corner pinch lays the flap down mirrored best
        self.fold1_widths: tuple[float, ...] = (NARROW_GRASP,)
        topo = world.topology
        self._flat_area = top_down_area(world.sim.flat_state().positions, world.faces)
        self._corners = topo.corners()
        self._boundary = topo.boundary()
        self.actions_taken = 0
        self.phase = "smooth"
        self._fold_pair: tuple[int, int] | None = None
        #: the second fold planned with the first: (cloth the first should leave, action)
        self._planned_fold2: tuple[np.ndarray, Action] | None = None
        #: the second move of a two-move plan to free a tucked flap: (cloth the first should leave, action)
        self._planned_smooth: tuple[np.ndarray, Action] | None = None
        w, l = world.config.cloth.width / 2, world.config.cloth.length / 2
        square = np.array([[-w, -l], [w, -l], [w, l], [-w, l]])
        #: the ideal silhouette after the first fold (the big triangle)
        self._half_goal = fold_polygons([square], square[0], square[2])

    # ------------------------------------------------------------- helpers
    def coverage(self, state: ClothState) -> float:
        return top_down_area(state.positions, self.world.faces) / self._flat_area

    def _simulate(self, action: Action, state: ClothState | None = None) -> ClothState:
        return self.world.preview(action.pick, action.place, action.grasp_width, state)

    def _seen(self, positions: np.ndarray) -> np.ndarray:
        """Which particles the camera can see (no other layer above them)."""
        cfg = self.world.config.cloth
        return visible(positions, cfg.spacing * 0.9, cfg.thickness * 0.5)

    def _flats(self, positions: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """`flat_fits` of this world's cloth, kept on the table with a 1 cm margin."""
        cfg = self.world.config
        topo = self.world.topology
        return flat_fits(topo.rest_xy, topo.grid_shape, positions, self.world.faces,
                         self.world.sim.radius + 0.5 * cfg.cloth.thickness, cfg.table.half - 0.01)

    def _jitter(self, xy: np.ndarray, sigma: float = 0.003) -> np.ndarray:
        half = self.world.config.table.half - 0.005
        return np.clip(xy + self.rng.normal(0.0, sigma, 2), -half, half)

    # ------------------------------------------------------------- policy
    def done(self) -> bool:
        return self.phase == "done" or self.actions_taken >= self.max_actions

    def next_action(self) -> Action | None:
        """The demonstrator's next action for the world's current cloth (None when finished)."""
        if self.done():
            return None
        state = self.world.state
        left = self.max_actions - self.actions_taken
        if self.phase == "smooth" and (self.coverage(state) >= self.smooth_coverage or left <= 2):
            self.phase = "fold1"
            self._planned_smooth = None
        if self.phase == "smooth":
            return self._smoothing_action(state)
        return self._fold_action(state)

    def step(self) -> Action | None:
        """Choose and execute the next action on the world; returns it (None when finished)."""
        action = self.next_action()
        if action is None:
            return None
        self.world.pick_and_place(action.pick, action.place, action.grasp_width)
        self.advance(action)
        return action

    def advance(self, action: Action) -> None:
        """Count `action` (planned by `next_action`) as done on the world's cloth, however it was
        executed: one action fewer left, and after a fold the next phase."""
        self.actions_taken += 1
        if action.phase == "fold1":
            self.phase = "fold2"
        elif action.phase == "fold2":
            self.phase = "done"

    def _smoothing_action(self, state: ClothState) -> Action:
        cfg = self.world.config
        topo = self.world.topology
        planned = self._planned_smooth
        self._planned_smooth = None
        if planned is not None and np.array_equal(planned[0], state.positions):
            return planned[1]
        pos = state.positions
        margin = cfg.table.half - 0.01
        seen = self._seen(pos)
        flats = self._flats(pos)
        base = flats[0][1] if flats else None
        fits = []
        if base is not None:
            fits.append((base, self.base_candidates))
        fits.append((fit_flat(topo.rest_xy, pos[:, :2], margin), self.candidates - (self.base_candidates if base is not None else 0)))
        moves = []
        for target, count in fits:
            moves += self._pulls(pos, seen, target, count)
        if base is not None and self.hidden_candidates > 0:
            # a corner or edge tucked under another layer: take it together with what covers it
            error = np.linalg.norm(pos[:, :2] - base, axis=1) * np.where(self._boundary, 1.5, 1.0)
            hidden = np.argsort(-np.where(seen, -1.0, error))[: self.hidden_candidates]
            moves += [(int(k), base[k], (WIDE_GRASP,)) for k in hidden if not seen[k] and error[k] > 0.02]
        current = self.coverage(state)
        best, best_cov = self._best_move(pos, moves)
        if len(flats) > 1 and self.under_candidates > 0:
            # a flap lying flat under the cloth, the other side up: the cloth may have been folded
            # over it, and laying the cloth back across the crease smooths it in one long move. Such
            # a move is taken only when it clearly beats the best other move.
            flip, flip_cov = self._best_move(pos, self._pulls(pos, seen, flats[1][1], self.under_candidates))
            if flip_cov > best_cov + UNDER_GAIN:
                best, best_cov = flip, flip_cov
        left = self.max_actions - self.actions_taken
        if best_cov < current + 0.003 and left > 3:
            # nothing obvious helps: look further, at misplaced spots away from those tried, and
            # pull the worst one a little past its place (the cloth drags back as it is let go)
            target = base if base is not None else fits[0][0]
            error = np.linalg.norm(pos[:, :2] - target, axis=1) * np.where(self._boundary, 1.5, 1.0)
            tried = [k for k, _, _ in moves]
            extra = []
            for k in np.argsort(-np.where(seen, error, -1.0)):
                if len(extra) >= self.candidates or error[k] < 0.005 or not seen[k]:
                    break
                near = [j for j in tried + extra if np.linalg.norm(pos[j, :2] - pos[k, :2]) < 0.03]
                if not near:
                    extra.append(int(k))
            retry = [(k, target[k], (NARROW_GRASP, WIDE_GRASP)) for k in extra]
            k0 = moves[0][0]
            retry.append((k0, target[k0] + 0.3 * (target[k0] - pos[k0, :2]), (NARROW_GRASP, WIDE_GRASP)))
            action, cov = self._best_move(pos, retry)
            if cov > best_cov:
                best, best_cov = action, cov
        if base is not None and best_cov < current + UNCOVER_WHEN and left > 4:
            # pulls gain little: a flap may be tucked under the cloth, which takes two moves to free
            plan = self._uncover(state, seen, base)
            if plan is not None and plan[3] > best_cov + UNCOVER_GAIN:
                first, after, second, _ = plan
                self._planned_smooth = (after.positions.copy(), second)
                return first
        if best_cov < current + 0.003 and current >= 0.9:
            # smoothing has stalled on a nearly flat cloth: fold rather than waste actions
            self.phase = "fold1"
            return self._fold_action(state)
        return best

    def _pulls(self, pos: np.ndarray, seen: np.ndarray, target: np.ndarray, count: int) -> list:
        """Up to `count` pulls of the visible particles lying farthest from their `target` place."""
        if count <= 0:
            return []
        error = np.linalg.norm(pos[:, :2] - target, axis=1)
        score = np.where(seen, error * np.where(self._boundary, 1.5, 1.0), -1.0)
        order = np.argsort(-score)[: count * 3]
        picks = [int(k) for k in order if score[k] > 0][:count] or [int(np.argmax(score))]
        return [(k, target[k], (NARROW_GRASP, WIDE_GRASP)) for k in picks]

    def _best_move(self, pos: np.ndarray, moves: list,
                   state: ClothState | None = None) -> tuple[Action | None, float]:
        """Of (particle, goal, widths) moves, the pull whose preview covers most, and that coverage.

        Previewed on the world's cloth, or on `state` (whose positions `pos` are) to look ahead.
        """
        best, best_cov = None, -1.0
        half = self.world.config.table.half - 0.005
        for k, goal, widths in moves:
            for width in widths:
                action = Action(self._jitter(pos[k, :2]), np.clip(self._jitter(goal, 0.002), -half, half),
                                width, "smooth")
                cov = self.coverage(self._simulate(action, state))
                if cov > best_cov:
                    best, best_cov = action, cov
        return best, best_cov

    def _uncover(self, state: ClothState, seen: np.ndarray,
                 base: np.ndarray) -> tuple[Action, ClothState, Action, float] | None:
        """Two moves for a flap tucked under the cloth: fold back the layer over it, then pull it out.

        A pull cannot free a tucked flap: the fingers take the layer above, or every layer, and the
        flap is dragged along beneath. A person first folds the covering layer back from the crease,
        away from where the flap belongs, so that the flap comes up on top, and then pulls it out to
        its place, which unfolds the layer again. The flap is the largest connected patch of hidden
        particles lying over 2 cm from their place; the second move is the best pull towards the
        square refitted after the first (usually the flap's). Both moves are previewed; returns
        the first, the cloth it leads to, the second and the coverage they reach (None when no
        large flap is hidden).
        """
        pos = state.positions
        cfg = self.world.config
        error = np.linalg.norm(pos[:, :2] - base, axis=1)
        hidden = (~seen & (error > 0.02)).reshape(self.world.topology.grid_shape).astype(np.uint8)
        n, labels = cv2.connectedComponents(hidden, connectivity=8)
        if n <= 1:
            return None
        sizes = np.bincount(labels.ravel())[1:]
        flap = np.flatnonzero(labels.ravel() == int(np.argmax(sizes)) + 1)  # the largest hidden flap
        if flap.size < TUCK_PARTICLES:
            return None
        out = (base[flap] - pos[flap, :2]).mean(axis=0)
        if np.linalg.norm(out) < 0.01:
            return None
        out /= np.linalg.norm(out)
        gap = np.linalg.norm(pos[:, None, :2] - pos[None, flap, :2], axis=2).min(axis=1)
        cover = np.flatnonzero(seen & (gap < 1.5 * cfg.cloth.spacing))
        if cover.size == 0:
            return None
        # the covering layer at the crease: the visible particles over the flap lying furthest out
        crease = cover[np.argsort(-(pos[cover, :2] @ out))[: self.uncover_picks]]
        half = cfg.table.half - 0.005
        firsts = []
        for k in crease:
            for distance in UNCOVER_DISTANCES:
                for width in (NARROW_GRASP, WIDE_GRASP):
                    action = Action(self._jitter(pos[k, :2]), np.clip(pos[k, :2] - distance * out, -half, half),
                                    width, "smooth")
                    after = self._simulate(action, state)
                    shown = self._seen(after.positions)
                    firsts.append((int(np.count_nonzero(shown[flap])), len(firsts), action, after, shown))
        best = None
        for _, _, first, after, aseen in sorted(firsts, key=lambda f: f[:2], reverse=True)[:2]:
            apos = after.positions
            flats = self._flats(apos)
            if not flats:
                continue
            second, cov = self._best_move(apos, self._pulls(apos, aseen, flats[0][1], self.base_candidates), after)
            if second is not None and (best is None or cov > best[3]):
                best = (first, after, second, cov)
        return best

    def _fold_action(self, state: ClothState) -> Action:
        if self.phase == "fold1":
            return self._first_fold(state)
        planned = self._planned_fold2
        if planned is not None and np.array_equal(planned[0], state.positions):
            return planned[1]
        b, d = self._fold_pair
        # either remaining end may go onto the other: a person takes whichever lies better
        pairs = [(b, d), (d, b)] if self.rng.random() < 0.5 else [(d, b), (b, d)]
        return self._best_fold(state, "fold2", pairs)[0]

    def _first_fold(self, state: ClothState) -> Action:
        """The first fold: from a random corner of a smooth cloth, from the best corner of an imperfect one.

        A cloth left at 80-93% coverage (a corner tucked under, a curled edge: smoothing ran out of
        actions or stalled) folds well from some corners and badly from others, as the defect ends
        up inside the triangle or on its outline. A person then looks for the corner to start from;
        here each corner's best first fold is followed by its best second fold on a copy of the
        cloth, and the corner whose double fold matches the goal best is taken. Its second fold is
        kept and replayed when the cloth lands as previewed.
        """
        c = self._corners
        if self.coverage(state) >= self.smooth_coverage:
            start = int(self.rng.integers(4))
            self._fold_pair = (c[(start + 1) % 4], c[(start + 3) % 4])
            return self._best_fold(state, "fold1", [(c[start], c[(start + 2) % 4])])[0]
        best = None
        for start in self.rng.permutation(4):
            rest = (c[(start + 1) % 4], c[(start + 3) % 4])
            first, after, _ = self._best_fold(state, "fold1", [(c[start], c[(start + 2) % 4])])
            order = [rest, rest[::-1]] if self.rng.random() < 0.5 else [rest[::-1], rest]
            second, _, score = self._best_fold(after, "fold2", order)
            if best is None or score > best[0]:
                best = (score, first, rest, after, second)
        _, first, self._fold_pair, after, second = best
        self._planned_fold2 = (after.positions.copy(), second)
        return first

    def _best_fold(self, state: ClothState, phase: str,
                   pairs: list[tuple[int, int]]) -> tuple[Action, ClothState, float]:
        """Best fold laying a source corner on its target, for (source, target) corner `pairs`.

        Place points near the ideal one (`FOLD_PLACES`) are tried on a copy of `state` and judged by
        eye, as the metric judges: the silhouette against the ideal one (the big triangle after the
        first fold; after the second, the goal triangle as the camera sees it, which must also bring
        both corner pairs together). Returns the action, the cloth it leads to and its score.
        """
        pos = state.positions
        cfg = self.world.config
        half = cfg.table.half - 0.005
        if phase == "fold1":
            widths, goal = self.fold1_widths, self._half_goal
            flats = self._flats(pos)
            flat = flats[0][1] if flats else None
        else:
            widths, goal, flat = (WIDE_GRASP,), self.world.goal, None
        aims = []
        for source, target in pairs:
            aims.append((source, pos[target, :2]))
            if flat is not None and np.linalg.norm(flat[target] - pos[target, :2]) > 0.004:
                # also aim at where the opposite corner belongs, in case it is tucked or curled
                aims.append((source, flat[target]))
        best: tuple = (None, None, -math.inf)
        for source, dst in aims:
            src = pos[source, :2]
            direction = (src - dst) / np.linalg.norm(src - dst)
            lateral = np.array([-direction[1], direction[0]])
            for width in widths:
                for inset in FOLD_PLACES[0]:
                    for offset in FOLD_PLACES[1]:
                        place = np.clip(dst + inset * direction + offset * lateral, -half, half)
                        action = Action(src.copy(), place, width, phase)
                        after = self.world.preview(action.pick, action.place, width, state)
                        if phase == "fold1":
                            score = best_iou(top_down_mask(after.positions, self.world.faces), goal, 0.0025).iou
                        else:
                            seen = self.world.measure(state=after)
                            score = seen.iou - (0.0 if seen.folded else 1.0)
                        if score > best[2]:
                            best = (action, after, score)
        return best

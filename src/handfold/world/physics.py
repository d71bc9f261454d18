"""Position-based dynamics of a cloth on a table, compiled with numba.

The cloth is a grid of particles joined by stretch, shear and bend distance constraints, solved
Gauss-Seidel style a few times per 1/240 s substep. Particles of different layers keep at least one
cloth thickness apart through a spatial hash, so folds stack into layers; contact with the table
and between layers carries position-based Coulomb friction. Grasped particles have zero inverse
mass and follow the gripper kinematically.

Kernels are compiled once and cached next to this file (`cache=True`), so only the very first
import on a machine pays the 2-4 s compile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .config import ClothConfig, SimConfig

STRETCH, SHEAR, BEND = 0, 1, 2


@dataclass(frozen=True)
class Topology:
    """The fixed structure of a cloth grid: rest shape and constraints."""

    grid_shape: tuple[int, int]
    rest_xy: np.ndarray  # (N, 2) metres, centred at the origin
    grid_ij: np.ndarray  # (N, 2) int, (row along the length, column along the width)
    edge_a: np.ndarray  # (E,) int
    edge_b: np.ndarray  # (E,) int
    edge_rest: np.ndarray  # (E,) metres
    edge_kind: np.ndarray  # (E,) STRETCH / SHEAR / BEND

    @property
    def n_particles(self) -> int:
        return self.rest_xy.shape[0]

    def corners(self) -> np.ndarray:
        """Particle indices of the four corners, counter-clockwise from (-x, -y)."""
        ny, nx = self.grid_shape
        return np.array([0, nx - 1, ny * nx - 1, (ny - 1) * nx])

    def boundary(self) -> np.ndarray:
        """Boolean mask of particles on the cloth's outer edge."""
        ny, nx = self.grid_shape
        i, j = self.grid_ij[:, 0], self.grid_ij[:, 1]
        return (i == 0) | (j == 0) | (i == ny - 1) | (j == nx - 1)


def build_topology(cloth: ClothConfig) -> Topology:
    """Lay out the particle grid and its stretch, shear and bend constraints."""
    ny, nx = cloth.grid_shape
    s = cloth.spacing
    jj, ii = np.meshgrid(np.arange(nx), np.arange(ny))
    grid_ij = np.stack([ii.ravel(), jj.ravel()], axis=1).astype(np.int64)
    rest_xy = np.stack([(jj.ravel() - (nx - 1) / 2) * s, (ii.ravel() - (ny - 1) / 2) * s], axis=1)
    index = np.arange(ny * nx).reshape(ny, nx)
    pairs: list[tuple[np.ndarray, np.ndarray, int]] = [
        (index[:, :-1], index[:, 1:], STRETCH),
        (index[:-1, :], index[1:, :], STRETCH),
        (index[:-1, :-1], index[1:, 1:], SHEAR),
        (index[:-1, 1:], index[1:, :-1], SHEAR),
        (index[:, :-2], index[:, 2:], BEND),
        (index[:-2, :], index[2:, :], BEND),
    ]
    a = np.concatenate([p[0].ravel() for p in pairs])
    b = np.concatenate([p[1].ravel() for p in pairs])
    kind = np.concatenate([np.full(p[0].size, p[2]) for p in pairs]).astype(np.int64)
    rest = np.linalg.norm(rest_xy[a] - rest_xy[b], axis=1)
    return Topology((ny, nx), rest_xy, grid_ij, a.astype(np.int64), b.astype(np.int64), rest, kind)


def per_iteration_stiffness(stiffness: float, iterations: int) -> float:
    """Stiffness per solver pass so that `iterations` passes give `stiffness` overall."""
    return 1.0 - (1.0 - stiffness) ** (1.0 / iterations)


@njit(cache=True)
def _hash_cell(cx: int, cy: int, cz: int, size: int) -> int:
    h = (cx * 73856093) ^ (cy * 19349663) ^ (cz * 83492791)
    return h & (size - 1)


@njit(cache=True)
def _build_hash(p, cell_size, cells, start, entries):
    n = p.shape[0]
    size = start.shape[0] - 1
    for k in range(size + 1):
        start[k] = 0
    for a in range(n):
        cx = int(math.floor(p[a, 0] / cell_size))
        cy = int(math.floor(p[a, 1] / cell_size))
        cz = int(math.floor(p[a, 2] / cell_size))
        cells[a, 0] = cx
        cells[a, 1] = cy
        cells[a, 2] = cz
        start[_hash_cell(cx, cy, cz, size) + 1] += 1
    for k in range(size):
        start[k + 1] += start[k]
    fill = start[:size].copy()
    for a in range(n):
        h = _hash_cell(cells[a, 0], cells[a, 1], cells[a, 2], size)
        entries[fill[h]] = a
        fill[h] += 1


@njit(cache=True)
def _find_pairs(p, grid_ij, reach, cells, start, entries, pair_a, pair_b):
    """Candidate self-collision pairs: particles of non-adjacent grid cells closer than `reach`.

    Found once per substep from the hash (cell size = `reach`), then reused by every solver pass.
    Returns the number of pairs written (capped at the buffers' length).
    """
    n = p.shape[0]
    size = start.shape[0] - 1
    cap = pair_a.shape[0]
    r2 = reach * reach
    count = 0
    for a in range(n):
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                for oz in range(-1, 2):
                    cx = cells[a, 0] + ox
                    cy = cells[a, 1] + oy
                    cz = cells[a, 2] + oz
                    h = _hash_cell(cx, cy, cz, size)
                    for k in range(start[h], start[h + 1]):
                        b = entries[k]
                        if b <= a:
                            continue
                        if cells[b, 0] != cx or cells[b, 1] != cy or cells[b, 2] != cz:
                            continue
                        if abs(grid_ij[a, 0] - grid_ij[b, 0]) <= 1 and abs(grid_ij[a, 1] - grid_ij[b, 1]) <= 1:
                            continue
                        dx = p[a, 0] - p[b, 0]
                        dy = p[a, 1] - p[b, 1]
                        dz = p[a, 2] - p[b, 2]
                        if dx * dx + dy * dy + dz * dz < r2 and count < cap:
                            pair_a[count] = a
                            pair_b[count] = b
                            count += 1
    return count


@njit(cache=True)
def _solve_self_collision(p, x, w, dmin, mu, pair_a, pair_b, n_pairs, apply_friction):
    d2min = dmin * dmin
    for k in range(n_pairs):
        a = pair_a[k]
        b = pair_b[k]
        wsum = w[a] + w[b]
        if wsum == 0.0:
            continue
        dx = p[a, 0] - p[b, 0]
        dy = p[a, 1] - p[b, 1]
        dz = p[a, 2] - p[b, 2]
        dist2 = dx * dx + dy * dy + dz * dz
        if dist2 >= d2min:
            continue
        dist = math.sqrt(dist2)
        if dist < 1e-9:
            dx, dy, dz, dist = 0.0, 0.0, 1.0, 1.0
            pen = dmin
        else:
            pen = dmin - dist
        nx_, ny_, nz_ = dx / dist, dy / dist, dz / dist
        ca = w[a] / wsum * pen
        cb = w[b] / wsum * pen
        p[a, 0] += ca * nx_
        p[a, 1] += ca * ny_
        p[a, 2] += ca * nz_
        p[b, 0] -= cb * nx_
        p[b, 1] -= cb * ny_
        p[b, 2] -= cb * nz_
        if apply_friction:
            # relative displacement over this substep, tangential part, limited by mu * penetration
            rx = (p[a, 0] - x[a, 0]) - (p[b, 0] - x[b, 0])
            ry = (p[a, 1] - x[a, 1]) - (p[b, 1] - x[b, 1])
            rz = (p[a, 2] - x[a, 2]) - (p[b, 2] - x[b, 2])
            rn = rx * nx_ + ry * ny_ + rz * nz_
            tx, ty, tz = rx - rn * nx_, ry - rn * ny_, rz - rn * nz_
            tl = math.sqrt(tx * tx + ty * ty + tz * tz)
            if tl > 1e-12:
                scale = min(1.0, mu * pen / tl)
                fa = w[a] / wsum * scale
                fb = w[b] / wsum * scale
                p[a, 0] -= fa * tx
                p[a, 1] -= fa * ty
                p[a, 2] -= fa * tz
                p[b, 0] += fb * tx
                p[b, 1] += fb * ty
                p[b, 2] += fb * tz


@njit(cache=True)
def _substeps(
    x, v, w, pin_idx, pin_path, tether_a, tether_b, tether_rest, edge_a, edge_b, edge_rest, edge_k, grid_ij,
    n_stretch, strain_limit, n_steps, iterations, dt, gravity, damping, radius, dmin, mu_table, mu_self, vmax,
    cells, start, entries, pair_a, pair_b, settle_speed, settle_window,
):
    """Advance `n_steps` substeps; pinned particles follow `pin_path[step]`.

    With `settle_speed > 0` the loop stops early once the fastest particle stays below that speed
    for `settle_window` consecutive substeps. Returns the number of substeps taken, or -1 if the
    state became non-finite (the caller raises).
    """
    n = x.shape[0]
    p = np.empty_like(x)
    pen = np.zeros(n)
    decay = math.exp(-damping * dt)
    calm = 0
    for step in range(n_steps):
        for a in range(n):
            if w[a] > 0.0:
                v[a, 2] -= gravity * dt
                speed = 0.0
                for c in range(3):
                    v[a, c] *= decay
                    speed += v[a, c] * v[a, c]
                speed = math.sqrt(speed)
                if speed > vmax:
                    for c in range(3):
                        v[a, c] *= vmax / speed
            for c in range(3):
                p[a, c] = x[a, c] + v[a, c] * dt
            pen[a] = 0.0
        if pin_path.shape[0] > 0:
            row = min(step, pin_path.shape[0] - 1)
            for k in range(pin_idx.shape[0]):
                for c in range(3):
                    p[pin_idx[k], c] = pin_path[row, k, c]
        reach = 1.25 * dmin
        _build_hash(p, reach, cells, start, entries)
        n_pairs = _find_pairs(p, grid_ij, reach, cells, start, entries, pair_a, pair_b)
        for it in range(iterations):
            for e in range(edge_a.shape[0]):
                a = edge_a[e]
                b = edge_b[e]
                wsum = w[a] + w[b]
                if wsum == 0.0:
                    continue
                dx = p[a, 0] - p[b, 0]
                dy = p[a, 1] - p[b, 1]
                dz = p[a, 2] - p[b, 2]
                dist = math.sqrt(dx * dx + dy * dy + dz * dz)
                if dist < 1e-12:
                    continue
                corr = edge_k[e] * (dist - edge_rest[e]) / (wsum * dist)
                p[a, 0] -= w[a] * corr * dx
                p[a, 1] -= w[a] * corr * dy
                p[a, 2] -= w[a] * corr * dz
                p[b, 0] += w[b] * corr * dx
                p[b, 1] += w[b] * corr * dy
                p[b, 2] += w[b] * corr * dz
            for k in range(tether_a.shape[0]):
                a = tether_a[k]
                b = tether_b[k]
                dx = p[a, 0] - p[b, 0]
                dy = p[a, 1] - p[b, 1]
                dz = p[a, 2] - p[b, 2]
                dist = math.sqrt(dx * dx + dy * dy + dz * dz)
                if dist > tether_rest[k]:
                    f = (dist - tether_rest[k]) / dist
                    p[a, 0] -= f * dx
                    p[a, 1] -= f * dy
                    p[a, 2] -= f * dz
            _solve_self_collision(p, x, w, dmin, mu_self, pair_a, pair_b, n_pairs, it == iterations - 1)
            for a in range(n):
                if w[a] > 0.0 and p[a, 2] < radius:
                    pen[a] += radius - p[a, 2]
                    p[a, 2] = radius
        for a in range(n):
            if pen[a] > 0.0:
                tx = p[a, 0] - x[a, 0]
                ty = p[a, 1] - x[a, 1]
                tl = math.sqrt(tx * tx + ty * ty)
                if tl > 1e-12:
                    scale = min(1.0, mu_table * pen[a] / tl)
                    p[a, 0] -= scale * tx
                    p[a, 1] -= scale * ty
        # strain limiting after friction, so static friction cannot lock a stretch in place
        for e in range(n_stretch):
            a = edge_a[e]
            b = edge_b[e]
            wsum = w[a] + w[b]
            if wsum == 0.0:
                continue
            dx = p[a, 0] - p[b, 0]
            dy = p[a, 1] - p[b, 1]
            dz = p[a, 2] - p[b, 2]
            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
            longest = edge_rest[e] * (1.0 + strain_limit)
            if dist > longest:
                corr = (dist - longest) / (wsum * dist)
                p[a, 0] -= w[a] * corr * dx
                p[a, 1] -= w[a] * corr * dy
                p[a, 2] -= w[a] * corr * dz
                p[b, 0] += w[b] * corr * dx
                p[b, 1] += w[b] * corr * dy
                p[b, 2] += w[b] * corr * dz
        fastest = 0.0
        for a in range(n):
            if p[a, 2] < radius and w[a] > 0.0:
                p[a, 2] = radius
            speed = 0.0
            for c in range(3):
                vc = (p[a, c] - x[a, c]) / dt
                if not math.isfinite(vc):
                    return -1
                v[a, c] = vc
                x[a, c] = p[a, c]
                speed += vc * vc
            if w[a] > 0.0 and speed > fastest:
                fastest = speed
        if settle_speed > 0.0:
            if math.sqrt(fastest) < settle_speed:
                calm += 1
                if calm >= settle_window:
                    return step + 1
            else:
                calm = 0
    return n_steps


class ClothState:
    """Positions and velocities of every particle; copyable for exact replays."""

    __slots__ = ("positions", "velocities")

    def __init__(self, positions: np.ndarray, velocities: np.ndarray | None = None) -> None:
        self.positions = np.ascontiguousarray(positions, dtype=np.float64)
        self.velocities = (
            np.zeros_like(self.positions) if velocities is None else np.ascontiguousarray(velocities, dtype=np.float64)
        )

    def copy(self) -> "ClothState":
        return ClothState(self.positions.copy(), self.velocities.copy())


class SimulationError(RuntimeError):
    """The simulation produced a non-finite state."""


class ClothSim:
    """Steps a cloth state in time; holds the compiled solver's scratch buffers."""

    def __init__(self, cloth: ClothConfig, sim: SimConfig) -> None:
        self.cloth = cloth
        self.sim = sim
        self.topology = build_topology(cloth)
        n = self.topology.n_particles
        k = np.array(
            [
                per_iteration_stiffness(cloth.stretch_stiffness, sim.iterations),
                per_iteration_stiffness(cloth.shear_stiffness, sim.iterations),
                per_iteration_stiffness(cloth.bend_stiffness, sim.iterations),
            ]
        )
        self.edge_k = k[self.topology.edge_kind]
        self._n_stretch = int(np.count_nonzero(self.topology.edge_kind == STRETCH))
        if not np.all(self.topology.edge_kind[: self._n_stretch] == STRETCH):
            raise AssertionError("stretch constraints must come first in the topology")
        self._cells = np.zeros((n, 3), dtype=np.int64)
        table = 1 << int(math.ceil(math.log2(4 * n)))
        self._start = np.zeros(table + 1, dtype=np.int64)
        self._entries = np.zeros(n, dtype=np.int64)
        self._pair_a = np.zeros(24 * n, dtype=np.int64)
        self._pair_b = np.zeros(24 * n, dtype=np.int64)
        self.radius = cloth.thickness / 2
        self.vmax = sim.max_speed_factor * cloth.thickness / sim.dt

    def flat_state(self, center: tuple[float, float] = (0.0, 0.0), angle: float = 0.0, flip: bool = False) -> ClothState:
        """The cloth lying flat on the table, centred at `center` (m), turned by `angle` (rad)."""
        xy = self.topology.rest_xy.copy()
        if flip:
            xy[:, 0] = -xy[:, 0]
        c, s = math.cos(angle), math.sin(angle)
        rot = np.array([[c, -s], [s, c]])
        xy = xy @ rot.T + np.asarray(center, dtype=np.float64)
        z = np.full((xy.shape[0], 1), self.radius)
        return ClothState(np.hstack([xy, z]))

    def run(
        self,
        state: ClothState,
        n_steps: int,
        pinned: np.ndarray | None = None,
        pin_path: np.ndarray | None = None,
        settle: bool = False,
    ) -> int:
        """Advance `state` in place by up to `n_steps` substeps; returns the substeps taken.

        `pinned` are particle indices moved kinematically along `pin_path` (steps, len(pinned), 3);
        past its end they hold the last row. With `settle`, stops early once the cloth is at rest.
        """
        w = np.ones(self.topology.n_particles)
        tether_a = tether_b = np.zeros(0, dtype=np.int64)
        tether_rest = np.zeros(0)
        if pinned is None or len(pinned) == 0:
            pin_idx = np.zeros(0, dtype=np.int64)
            path = np.zeros((0, 0, 3))
        else:
            pin_idx = np.asarray(pinned, dtype=np.int64)
            path = np.ascontiguousarray(pin_path, dtype=np.float64)
            if path.ndim != 3 or path.shape[1:] != (pin_idx.size, 3):
                raise ValueError(f"pin_path must have shape (steps, {pin_idx.size}, 3), got {path.shape}")
            w[pin_idx] = 0.0
            tether_a, tether_b, tether_rest = self._tethers(pin_idx)
        taken = _substeps(
            state.positions, state.velocities, w, pin_idx, path, tether_a, tether_b, tether_rest,
            self.topology.edge_a, self.topology.edge_b, self.topology.edge_rest, self.edge_k, self.topology.grid_ij,
            self._n_stretch, self.sim.strain_limit, int(n_steps), self.sim.iterations, self.sim.dt, self.sim.gravity, self.sim.air_damping,
            self.radius, self.cloth.thickness, self.cloth.table_friction, self.cloth.self_friction, self.vmax,
            self._cells, self._start, self._entries, self._pair_a, self._pair_b,
            self.sim.settle_speed if settle else 0.0, 10,
        )
        if taken < 0:
            raise SimulationError("the cloth simulation produced a non-finite state; the action was not applied")
        return taken

    def _tethers(self, pinned: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each free particle tied to its nearest pinned particle (in the rest shape)."""
        rest = self.topology.rest_xy
        free = np.setdiff1d(np.arange(len(rest)), pinned)
        d = np.linalg.norm(rest[free, None, :] - rest[None, pinned, :], axis=2)
        nearest = np.argmin(d, axis=1)
        return free, pinned[nearest], d[np.arange(len(free)), nearest] * 1.01

    def settle(self, state: ClothState) -> int:
        """Let the released cloth come to rest (or run out of settling time)."""
        return self.run(state, self.sim.settle_max_steps, settle=True)

    def edge_strain(self, state: ClothState, kind: int = STRETCH) -> np.ndarray:
        """Relative elongation (length / rest - 1) of every constraint of one kind."""
        t = self.topology
        sel = t.edge_kind == kind
        d = np.linalg.norm(state.positions[t.edge_a[sel]] - state.positions[t.edge_b[sel]], axis=1)
        return d / t.edge_rest[sel] - 1.0

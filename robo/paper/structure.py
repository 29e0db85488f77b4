r"""What B1 must show of B2 and B3 for its cross numbers, and block layouts built of walls.

The printed cross numbers of B1 (Tables (1), (2)) are :math:`\pi_1^*`'s and
:math:`\pi_1^{rand*}`'s utilities in B2 and B3. Extended (Sect. 5), B1's policy acts
uniformly on every state of a partner world X that B1 does not show, and as B1's optimal
actions on the states it shows; every other state of B1 is irrelevant to those numbers. So
for the set K of X's states that a layout shows, its cross number in X lies between the
means of two MDPs on X, uniform outside K and choosing the worst (best) action on K:
:math:`V_{min}(K) \le V \le V_{max}(K)` whatever B1's actions on K are (a mixed choice at a
state cannot beat the best of its pure actions). :func:`admissible` keeps the layouts whose
intervals hold every printed cross number: the *interval test*, a necessary condition.

:func:`required_states` asks the converse question of a partner: which of its states every
B1 must show, and with which actions, to reach a printed number.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from robo.blockworld.realization import Realization, realize
from robo.blockworld.simulator import N_CELLS, SIZE
from robo.blockworld.symmetry import CELL_PERMUTATIONS, mirror_states, transform
from robo.engine.distributed import Engine, read_chunks, run_chunks, run_key, sessions
from robo.formalism.mdp import GAMMA
from robo.paper.recover import MIRROR, TARGET, Settings
from robo.paper.screen import BAND, BATCH, STAGES, Observed, occupancy, scan_settings, screen_layouts

CROSS = {"B2": ("pi1_in_B2", "pi1_rand_in_B2"), "B3": ("pi1_in_B3", "pi1_rand_in_B3")}  # B1's numbers per partner


def controlled_bounds(m: Realization, known: np.ndarray, allowed: np.ndarray | None = None, gamma: float = GAMMA,
                      accuracy: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """``(Vmax, Vmin)`` in realization ``m`` for each row of ``known`` ``(B, n)`` (bool over ``m``'s states).

    States outside ``known`` act uniformly; inside, the best (worst) of the ``allowed`` actions
    ``(B, n, A)`` (default all). Value iteration on all ``B`` problems at once, to ``accuracy`` in
    the sup norm; returns the means over ``m``'s states, shape ``(B,)`` each.
    """
    known = np.atleast_2d(np.asarray(known, bool))
    B, n = known.shape
    n_actions = m.P.shape[0]
    allowed = np.ones((B, n, n_actions), bool) if allowed is None else np.asarray(allowed, bool)
    P = sp.csr_matrix(m.P.reshape(n_actions * n, n))
    r = m.r  # (A, n)
    out = []
    pen = np.where(allowed.transpose(2, 1, 0), 0.0, -np.inf)  # (A, n, B)
    for sign in (1.0, -1.0):
        v = np.zeros((n, B))
        for _ in range(100_000):
            q = r[:, :, None] + gamma * (P @ v).reshape(n_actions, n, B)  # (A, n, B)
            best = (sign * q + pen).max(0) * sign
            new = np.where(known.T, best, q.mean(0))
            done = np.abs(new - v).max(initial=0.0) < accuracy
            v = new
            if done:
                break
        out.append(v.mean(0))
    return out[0], out[1]


def below(m: Realization, known: np.ndarray, threshold, gamma: float = GAMMA, max_iterations: int = 2000,
          check_every: int = 5) -> np.ndarray:
    """Whether ``Vmax(known) < threshold`` is proven, for each row of ``known`` ``(B, n)``; shape ``(B,)``.

    Value iteration of the controlled MDP (best action on ``known``, uniform elsewhere) from an upper bound
    of its fixed point, ``V*`` of ``m`` (plus a margin for round-off): every iterate's mean bounds
    ``Vmax`` from above, and, the Bellman operator being a ``gamma``-contraction, the iterate minus
    ``gamma / (1 - gamma)`` times the last step bounds it from below. A row is decided when either bound
    crosses ``threshold``; a row still undecided after ``max_iterations`` counts as not below.
    """
    known = np.atleast_2d(np.asarray(known, bool))
    B, n = known.shape
    threshold = np.broadcast_to(np.asarray(threshold, float), (B,))
    n_actions = m.P.shape[0]
    P = sp.csr_matrix(m.P.reshape(n_actions * n, n))
    r = m.r[:, :, None]  # (A, n, 1)
    star = np.zeros(n)
    while True:  # V* of m, to round-off: an upper bound of every controlled value
        new = (m.r + gamma * (P @ star).reshape(n_actions, n)).max(0)
        if np.abs(new - star).max(initial=0.0) < 1e-12:
            break
        star = new
    out = np.zeros(B, bool)
    rows = np.arange(B)
    v = np.repeat((star + 1e-9)[:, None], B, 1)
    mask = known.T.copy()  # (n, B)
    for it in range(1, max_iterations + 1):
        q = r + gamma * (P @ v).reshape(n_actions, n, v.shape[1])
        new = np.where(mask, q.max(0), q.mean(0))
        if it % check_every and it < max_iterations:
            v = new
            continue
        step = np.abs(new - v).max(0)
        v = new
        upper = v.mean(0)
        lower = upper - gamma / (1 - gamma) * step
        proven = upper < threshold[rows]
        out[rows[proven]] = True
        decided = proven | (lower >= threshold[rows])
        if decided.all() or it == max_iterations:
            break
        keep = ~decided
        rows, v, mask = rows[keep], v[:, keep], mask[:, keep]
    return out


def fatal_sets(m: Realization, threshold: float, max_size: int = 3, gamma: float = GAMMA,
               batch: int = 4000) -> list[tuple[int, ...]]:
    """Every set ``M`` of at most ``max_size`` of ``m``'s states (positions in ``m.states``) that a world must
    show one of: ``Vmax(S - M) < threshold``, and no smaller such set inside it. Smallest first."""
    import itertools
    n = m.n_states
    found: list[tuple[int, ...]] = []
    for size in range(1, max_size + 1):
        hit = {f for f in found}
        candidates = [c for c in itertools.combinations(range(n), size)
                      if not any(sub in hit for k in range(1, size) for sub in itertools.combinations(c, k))]
        for lo in range(0, len(candidates), batch):
            part = np.array(candidates[lo:lo + batch], np.int64).reshape(-1, size)
            known = np.ones((len(part), n), bool)
            known[np.arange(len(part))[:, None], part] = False
            found += [tuple(int(x) for x in c) for c in part[below(m, known, threshold, gamma)]]
    return found


# --- The interval test, as certificates a layout must hit ------------------------------------------

@dataclass(frozen=True, eq=False)
class Certificates:
    """The fatal sets of each partner world, in both its chiralities, and what they were derived for.

    ``sets[name]`` holds, per chirality (as given, mirrored), the realization's states ``(n,)`` and a
    bool matrix ``(F, n)``, one row per fatal set (:func:`fatal_sets`). A layout passes a partner when,
    in one chirality, it shows a state of every fatal set; it passes when it passes every partner.
    """

    sets: dict
    thresholds: dict
    max_size: int

    def admit(self, obs: Observed) -> np.ndarray:
        """Which of the observed layouts pass, shape ``(W,)``."""
        W = obs.offsets.size - 1
        world = np.repeat(np.arange(W), obs.n_states)
        out = np.ones(W, bool)
        for chiralities in self.sets.values():
            passes = np.zeros(W, bool)
            for states, fatal in chiralities:
                if not len(fatal):
                    passes[:] = True
                    break
                index = np.full(int(max(states.max(), obs.states.max(initial=0))) + 1, -1)
                index[states] = np.arange(states.size)
                pos = index[obs.states]
                shown = np.zeros((W, states.size), np.float32)
                shown[world[pos >= 0], pos[pos >= 0]] = 1.0
                passes |= ((shown @ fatal.T.astype(np.float32)) > 0).all(1)
            out &= passes
        return out

    def summary(self) -> dict:
        """How many fatal sets of each size each partner has (in the chirality given)."""
        return {name: {"threshold": self.thresholds[name], "states": int(ch[0][0].size),
                       "fatal_sets_by_size": {str(k): int((ch[0][1].sum(1) == k).sum())
                                              for k in range(1, self.max_size + 1)}}
                for name, ch in self.sets.items()}


def thresholds(band: float = 0.002) -> dict:
    """Per partner, the least ``Vmax`` a B1 must reach there: the larger of its two printed numbers minus ``band``.

    The lower end of each interval never binds: every printed cross number lies above its partner's random
    utility, which bounds ``Vmin`` from above whatever B1 shows.
    """
    return {name: max(TARGET[k].published for k in keys) - band for name, keys in CROSS.items()}


def certificates(partners: dict, band: float = 0.002, max_size: int = 4, settings: Settings = Settings(),
                 limits: dict | None = None) -> Certificates:
    """The fatal sets (:func:`fatal_sets`) of each partner world (``{"B2": World, "B3": World}``), for B1.

    The thresholds are :func:`thresholds` of ``band``, or ``limits`` by partner."""
    limit = thresholds(band) if limits is None else limits
    sets = {}
    for name, world in partners.items():
        m = realize(world, settings.options, settings.reward)
        fatal = fatal_sets(m, limit[name], max_size, settings.gamma)
        matrix = np.zeros((len(fatal), m.n_states), bool)
        for i, f in enumerate(fatal):
            matrix[i, list(f)] = True
        mirrored = realize(transform(world, MIRROR), settings.options, settings.reward)
        image = mirror_states(m.states, settings.options.sensor_range)  # the mirror's states, in m's order
        order = np.searchsorted(mirrored.states, image)
        if not np.array_equal(mirrored.states[order], image):  # pragma: no cover - the symmetry of Robo
            raise RuntimeError(f"the mirror image of {name} shows other states than the mirrored ones")
        mirror_matrix = np.zeros_like(matrix)
        mirror_matrix[:, order] = matrix
        sets[name] = ((m.states.copy(), matrix), (mirrored.states.copy(), mirror_matrix))
    return Certificates(sets, {n: limit[n] for n in partners}, max_size)


# --- Layouts built of walls --------------------------------------------------------------------------

def _bit(cells) -> np.uint64:
    return np.bitwise_or.reduce(np.uint64(1) << (np.uint64(N_CELLS - 1) - np.asarray(cells, np.uint64)))


def lines(stride: int = 1, min_length: int = 2) -> np.ndarray:
    """Every row or column segment of at least ``min_length`` blocks, ``stride`` cells apart, as masks (sorted)."""
    out = []
    for length in range(min_length, SIZE + 1):
        for a in range(SIZE):
            for b in range(SIZE - stride * (length - 1)):
                run = b + stride * np.arange(length)
                out += [_bit(a * SIZE + run), _bit(run * SIZE + a)]
    return np.unique(np.array(out, np.uint64))


def cells_of_masks(masks: np.ndarray) -> np.ndarray:
    """``occupied[m, cell]`` of 64-bit masks (cell ``c`` at bit ``63 - c``), shape ``(M, 64)``."""
    masks = np.ascontiguousarray(np.asarray(masks, np.uint64).astype(">u8"))
    return np.unpackbits(masks.view(np.uint8).reshape(-1, 8), axis=1).astype(bool)


def masks_of_cells(occupied: np.ndarray) -> np.ndarray:
    """The inverse of :func:`cells_of_masks`."""
    return np.ascontiguousarray(np.packbits(np.asarray(occupied, bool), axis=1)).view(">u8").ravel().astype(np.uint64)


@lru_cache(maxsize=1)
def _byte_images() -> np.ndarray:
    """``T[g, b, v]``: the image under element ``g`` of the cells that byte ``b`` of a mask holds when it is ``v``."""
    bits = np.uint64(1) << (np.uint64(N_CELLS - 1) - np.arange(N_CELLS, dtype=np.uint64))
    table = np.zeros((len(CELL_PERMUTATIONS), 8, 256), np.uint64)
    for byte in range(8):
        for v in range(1, 256):
            cells = [N_CELLS - 1 - (8 * byte + bit) for bit in range(8) if v >> bit & 1]
            table[:, byte, v] = np.bitwise_or.reduce(bits[CELL_PERMUTATIONS[:, cells]], axis=1)
    return table


def _bytes(masks: np.ndarray) -> list[np.ndarray]:
    return [((masks >> np.uint64(8 * b)) & np.uint64(255)).astype(np.intp) for b in range(8)]


def canonical_masks(masks: np.ndarray) -> np.ndarray:
    """Each layout's least image under the symmetry of the square (:func:`robo.paper.recover.canonical`), as a mask."""
    masks = np.asarray(masks, np.uint64)
    table, parts = _byte_images(), _bytes(masks)
    best = masks.copy()
    for g in range(1, len(table)):
        image = table[g, 0][parts[0]]
        for b in range(1, 8):
            image |= table[g, b][parts[b]]
        np.maximum(best, image, out=best)
    return best


_POPCOUNT = np.array([bin(v).count("1") for v in range(256)], np.int64)


def block_counts(masks: np.ndarray) -> np.ndarray:
    return sum(_POPCOUNT[p] for p in _bytes(np.asarray(masks, np.uint64)))


@dataclass(frozen=True)
class Kind:
    """Layouts made of ``walls`` walls (rows or columns of 2 or more consecutive blocks), ``dotted`` dotted
    rows (2 or more blocks one cell apart) and ``blocks`` single blocks, wherever they fall."""

    walls: int
    blocks: int = 0
    dotted: int = 0

    @property
    def name(self) -> str:
        parts = [(self.walls, "wall"), (self.dotted, "dotted row"), (self.blocks, "single block")]
        return " + ".join(f"{k} {w}{'s' if k > 1 else ''}" for k, w in parts if k) or "empty"

    def layouts(self) -> np.ndarray:
        """Every layout of this kind, one per symmetry class (its canonical mask), sorted."""
        pieces = [lines(1)] * self.walls + [lines(2)] * self.dotted + [_singles()] * self.blocks
        classes = np.zeros(1, np.uint64)
        for piece in pieces:  # a class's canonical image extended by every piece covers every class extended
            classes = np.unique(canonical_masks((classes[:, None] | piece[None, :]).ravel()))
        return classes


@lru_cache(maxsize=1)
def _singles() -> np.ndarray:
    return np.uint64(1) << np.arange(N_CELLS, dtype=np.uint64)


# The structured search's layouts beyond the exhaustive bound: walls and rows, with a few blocks scattered
KINDS = (Kind(1, 0), Kind(1, 1), Kind(1, 2), Kind(1, 3), Kind(2, 0), Kind(2, 1), Kind(3, 0),
         Kind(0, 0, 2), Kind(1, 0, 1), Kind(0, 1, 2))


def structured_layouts(kinds=KINDS, min_blocks: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """The layouts of ``kinds`` with at least ``min_blocks`` blocks, one per class: ``(masks, kind)``, each
    class counted once, under the first kind that makes it; sorted by kind, then by mask."""
    seen = np.zeros(0, np.uint64)
    masks, kind = [], []
    for i, k in enumerate(kinds):
        m = k.layouts()
        m = m[block_counts(m) >= min_blocks]
        m = m[~np.isin(m, seen)]
        seen = np.union1d(seen, m)
        masks.append(m)
        kind.append(np.full(m.size, i, np.int64))
    return np.concatenate(masks), np.concatenate(kind)


# --- The structured search: those layouts, pruned by the certificates, screened, in resumable chunks -------

LAYOUTS_PER_CHUNK = 20_000


def _rows(occupied: np.ndarray) -> np.ndarray:
    """Occupancy rows of one block count -> rows of sorted cell numbers."""
    k = int(occupied[0].sum()) if len(occupied) else 0
    return np.nonzero(occupied)[1].reshape(len(occupied), k)


def structured_chunk(certificates: Certificates, masks: np.ndarray, optimal: float, random: float, band: float,
                     settings: Settings, batch: int) -> dict:
    """One chunk of the structured search: its layouts (masks) pruned by ``certificates``, then screened."""
    import time
    start, cpu = time.perf_counter(), time.process_time()
    occupied = cells_of_masks(masks)
    counts = occupied.sum(1)
    tm: dict = {}
    found = []
    for k in np.unique(counts):
        part = masks[counts == k]
        s = screen_layouts(_rows(occupied[counts == k]), optimal, random, band, settings, batch, tm,
                           admit=certificates.admit)
        found.append({"masks": masks_of_cells(occupancy(s["cells"]).reshape(-1, N_CELLS)) if len(s["cells"])
                      else part[:0], **{x: s[x] for x in ("optimal", "random", "n_states")}})
    out = {x: np.concatenate([f[x] for f in found]) for x in found[0]}
    return {**out, "classes": len(masks), "admitted": tm.get("admitted", 0), "stage1": tm.get("stage1", 0),
            "timings": np.array([tm.get(x, 0.0) for x in (*STAGES, "prune")]),
            "seconds": time.perf_counter() - start, "cpu_seconds": time.process_time() - cpu}


def structured_settings(partners: dict, optimal: float, random: float, band: float, settings: Settings,
                        kinds, min_blocks: int, max_size: int, n_layouts: int, layouts_per_chunk: int,
                        batch: int) -> dict:
    return {**scan_settings(0, optimal, random, band, settings, layouts_per_chunk, batch), "kind": "structured",
            "worlds": n_layouts, "blocks": None, "kinds": [k.name for k in kinds], "min_blocks": min_blocks,
            "partners": {n: [list(c) for c in w.blocks] for n, w in sorted(partners.items())},
            "fatal_set_size": max_size}


def structured_search(partners: dict, optimal: float, random: float, band: float = BAND,
                      settings: Settings = Settings(), kinds=KINDS, min_blocks: int = 7, max_size: int = 4,
                      engine: Engine = Engine(), runs: Path | str | None = None,
                      layouts_per_chunk: int = LAYOUTS_PER_CHUNK, batch: int = BATCH) -> dict:
    """Every layout of ``kinds`` with at least ``min_blocks`` blocks, pruned by the interval test's certificates
    for the ``partners`` (B2 and B3) and screened on B1's own numbers, in resumable chunks.

    Returns the survivors (``masks``, ``blocks``, ``optimal``, ``random``, ``n_states``), the coverage
    (``kinds``: per kind its name and classes by block count; ``classes``, ``admitted`` by the certificates,
    ``stage1`` past the bounded random screen), the certificates' summary, CPU seconds by stage, and the
    run's ``cost`` and ``sessions``.
    """
    from robo.engine.cache import cached
    masks, kind = cached(structured_layouts, kinds=tuple(kinds), min_blocks=min_blocks)
    certs = cached(certificates, partners=dict(sorted(partners.items())), band=band, max_size=max_size,
                   settings=settings)
    key = structured_settings(partners, optimal, random, band, settings, kinds, min_blocks, max_size, masks.size,
                              layouts_per_chunk, batch)
    if engine.run_dir is None and runs is not None:
        engine = replace(engine, run_dir=Path(runs) / run_key(key))
    bounds = [(lo, min(lo + layouts_per_chunk, masks.size)) for lo in range(0, masks.size, layouts_per_chunk)]
    tasks = [(masks[lo:hi], optimal, random, band, settings, batch) for lo, hi in bounds]
    cost = run_chunks(key, tasks, structured_chunk, engine, shared=lambda run_dir: (certs,))
    chunks = list(read_chunks(cost.run_dir, len(bounds)))
    out = {x: np.concatenate([c[x] for c in chunks]) for x in ("masks", "optimal", "random", "n_states")}
    order = np.argsort(out["masks"])[::-1]  # in class order (the largest mask is the least layout)
    out = {x: v[order] for x, v in out.items()}
    counts = block_counts(masks)
    kind_of = dict(zip(masks.tolist(), kind.tolist()))
    coverage = [{"name": k.name, "classes": int((kind == i).sum()),
                 "by_blocks": {str(b): int(((kind == i) & (counts == b)).sum()) for b in np.unique(counts[kind == i])}}
                for i, k in enumerate(kinds)]
    timings = np.sum([c["timings"] for c in chunks], axis=0)
    return {**out, "blocks": [[[int(x) // SIZE, int(x) % SIZE] for x in np.flatnonzero(row)]
                              for row in cells_of_masks(out["masks"])],
            "kind": [kinds[kind_of[int(m)]].name for m in out["masks"]],
            "kinds": coverage, "classes": int(masks.size), "min_blocks": min_blocks,
            "admitted": int(sum(int(c["admitted"]) for c in chunks)),
            "stage1": int(sum(int(c["stage1"]) for c in chunks)),
            "certificates": certs.summary(), "timings": dict(zip((*STAGES, "prune"), timings.tolist())),
            "task_seconds": float(sum(float(c["seconds"]) for c in chunks)),
            "cpu_seconds": float(sum(float(c["cpu_seconds"]) for c in chunks)),
            "cost": cost, "sessions": sessions(cost.run_dir)}

"""The straightforward numpy implementation of the two-block experiment: the benchmarks' baseline.

What one writes first, and what the benchmarks measure robo against: realizations
built pose by pose in Python, value iteration one world at a time, and, for
each world, one batched ``numpy.linalg.solve`` of all the policies evaluated
in it. It shares no code with robo (the simulator, the reward, the symmetry
are written again here from Sects. 3, 5, 6 and 9 with robo's default
readings), so it also checks robo's numbers.

Worlds are tuples of blocked cells ``row * 8 + col``; states are sensor
readings ``(forward, left, right, back)``, numbered in base 6 as in robo.
"""
from __future__ import annotations

import itertools
import time

import numpy as np

GAMMA, ACCURACY, TIE_TOLERANCE = 0.95, 1e-6, 1e-9
SENSOR_RANGE, FAR, N_SPACE = 5, 3, 6 ** 4
DIRECTIONS = ((-1, 0), (0, 1), (1, 0), (0, -1))  # N, E, S, W
SENSOR_TURNS = (0, -1, 1, 2)  # forward, left, right, back
ACTION_TURNS = (0, -1, 1)  # forward, left, right: turn, then move one cell


def all_worlds(n_blocks: int) -> list[tuple[int, ...]]:
    return list(itertools.combinations(range(64), n_blocks))


def _blocked(world: set, row: int, col: int) -> bool:
    return not (0 <= row < 8 and 0 <= col < 8) or row * 8 + col in world


def _reading(world: set, row: int, col: int, heading: int) -> tuple[int, ...]:
    out = []
    for turn in SENSOR_TURNS:
        dr, dc = DIRECTIONS[(heading + turn) % 4]
        value = 0
        for d in range(1, SENSOR_RANGE + 1):
            if _blocked(world, row + d * dr, col + d * dc):
                value = SENSOR_RANGE + 1 - d
                break
        out.append(value)
    return tuple(out)


def _move(world: set, row: int, col: int, heading: int, action: int):
    h = (heading + ACTION_TURNS[action]) % 4
    dr, dc = DIRECTIONS[h]
    if _blocked(world, row + dr, col + dc):
        return (row, col, h), True  # bump: the turn happens, the move does not
    return (row + dr, col + dc, h), False


def _reward(s, s_next, bumped: bool) -> float:
    d = sum(s_next) - sum(s)
    if d < -1 or all(x <= FAR for x in s_next):
        return 1.0
    if d > 0 or bumped:
        return -1.0
    return 0.0


def realization(world) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(codes, P[a, s, s'], r[a, s])`` of one world, pose by pose.

    S_E is the readings of the reachable poses; P and r average over them.
    """
    world = set(world)
    poses = [(r, c, h) for r in range(8) for c in range(8) if r * 8 + c not in world for h in range(4)]
    successors = {p: [_move(world, *p, a) for a in range(3)] for p in poses}
    reachable = sorted({q for p in poses for q, _ in successors[p]})
    reading = {p: _reading(world, *p) for p in poses}
    states = sorted({reading[p] for p in reachable})
    index = {s: i for i, s in enumerate(states)}
    n = len(states)
    P, r, count = np.zeros((3, n, n)), np.zeros((3, n)), np.zeros(n)
    for p in reachable:
        s = index[reading[p]]
        count[s] += 1
        for a, (q, bumped) in enumerate(successors[p]):
            P[a, s, index[reading[q]]] += 1
            r[a, s] += _reward(reading[p], reading[q], bumped)
    codes = np.array([((f * 6 + left) * 6 + right) * 6 + b for f, left, right, b in states])
    return codes, P / count[:, None], r / count


def value_iteration(P, r, gamma=GAMMA, accuracy=ACCURACY):
    """Sweeps from v = 0 until one changes v by less than ``accuracy``; returns ``(v, sweeps)``."""
    v = np.zeros(P.shape[1])
    for k in range(1, 100_000):
        new = (r + gamma * P @ v).max(0)
        if np.abs(new - v).max() < accuracy:
            return new, k
        v = new
    raise RuntimeError("value iteration did not converge")


def random_optimal_policy(P, r, gamma=GAMMA):
    """Uniform over A*(s): V* by value iteration, polished by policy iteration, ties within 1e-9."""
    v, _ = value_iteration(P, r, gamma)
    greedy = (r + gamma * P @ v).argmax(0)
    states = np.arange(P.shape[1])
    while True:
        v = np.linalg.solve(np.eye(states.size) - gamma * P[greedy, states], r[greedy, states])
        q = r + gamma * P @ v
        tol = TIE_TOLERANCE * max(1.0, np.abs(v).max())
        better = q.max(0) > v + tol
        if not better.any():
            mask = (q >= q.max(0) - tol).T.astype(float)
            return mask / mask.sum(1, keepdims=True)
        greedy = np.where(better, q.argmax(0), greedy)


def extend(codes, policy) -> np.ndarray:
    """The policy on the whole state action space: uniform where the world showed nothing."""
    out = np.full((N_SPACE, 3), 1 / 3)
    out[codes] = policy
    return out


def evaluate_in_world(policies, codes, P, r, gamma=GAMMA, batch=256) -> np.ndarray:
    """``V(pi)`` of every extended policy ``(K, |S|, A)`` in one world, by batched dense solves."""
    n = codes.size
    out = np.empty(len(policies))
    for b in range(0, len(policies), batch):
        pi = policies[b:b + batch][:, codes]  # (k, n, A)
        P_pi = np.einsum("ksa,ast->kst", pi, P)
        r_pi = np.einsum("ksa,as->ks", pi, r)
        out[b:b + batch] = np.linalg.solve(np.eye(n) - gamma * P_pi, r_pi[..., None])[..., 0].mean(1)
    return out


def _images(world) -> list[tuple[int, ...]]:
    """The world's 8 images under the symmetries of the square."""
    out = []
    for mirror in (False, True):
        cells = [(c // 8, 7 - c % 8 if mirror else c % 8) for c in world]
        for _ in range(4):
            out.append(tuple(sorted(r * 8 + c for r, c in cells)))
            cells = [(c, 7 - r) for r, c in cells]
    return out


def run(n_blocks: int = 2, symmetry: bool = True, evaluate_worlds=None) -> dict:
    """The whole experiment, stage by stage.

    With ``symmetry``, one policy per class of the symmetry of the square is
    trained and evaluated in every world, and each world takes its class's
    value. ``evaluate_worlds`` (indices) restricts the cross-evaluation to a
    sample of worlds, for timing only. Returns the stage times (seconds), the
    utilities (NaN where not computed) and |S_E| of every world.
    """
    worlds = all_worlds(n_blocks)
    times = {}
    t = time.perf_counter()
    models = [realization(w) for w in worlds]
    times["build"] = time.perf_counter() - t

    t = time.perf_counter()
    if symmetry:
        canonical = [min(_images(w)) for w in worlds]
        first = {}
        for i, key in enumerate(canonical):
            first.setdefault(key, i)
        trained = sorted(first.values())
    else:
        trained = list(range(len(worlds)))
    policies = np.array([extend(models[i][0], random_optimal_policy(models[i][1], models[i][2])) for i in trained])
    times["solve"] = time.perf_counter() - t

    t = time.perf_counter()
    cols = range(len(worlds)) if evaluate_worlds is None else evaluate_worlds
    U = np.full((len(trained), len(worlds)), np.nan)
    for j in cols:
        U[:, j] = evaluate_in_world(policies, *models[j])
    times["cross-evaluation"] = time.perf_counter() - t

    u_trained = U.mean(1)
    if symmetry:
        position = {i: k for k, i in enumerate(trained)}
        utility = np.array([u_trained[position[first[key]]] for key in canonical])
    else:
        utility = u_trained
    return {"times": times, "utility": utility, "n_states": np.array([m[0].size for m in models]),
            "worlds": worlds, "U": U, "trained": np.array(trained), "pairs": len(trained) * len(cols),
            "policies": len(trained)}

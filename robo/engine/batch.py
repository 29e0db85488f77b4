"""The formalism of :mod:`robo.formalism.mdp` and :mod:`robo.formalism.policies`, batched over a family.

A family's realizations are solved as one MDP, their disjoint union, whose
transition matrix is block diagonal and very sparse (one entry per pose and
action). Global state ``g`` belongs to world ``offsets``-block ``w``. Shapes:
``P`` is ``(A * N, N)`` sparse with row ``a * N + g`` for action ``a`` in
state ``g``; ``r`` is ``(A, N)``; a policy on the union is ``(N, A)``.

:mod:`robo.formalism.generalization` holds the plain one-at-a-time versions; the tests
check that both agree.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from threadpoolctl import threadpool_limits

from robo.blockworld import symmetry
from robo.blockworld.extension import UNIFORM, Extension, extend_family
from robo.blockworld.readings import DEFAULTS, Readings
from robo.blockworld.realization import Realizations, observe
from robo.blockworld.simulator import World
from robo.errors import InputError, NotConverged
from robo.formalism.mdp import ACCURACY, GAMMA, check_choice, check_gamma, sweep_bound
from robo.formalism.policies import EXACT_TOLERANCE, TIES, WARM_SWEEPS


@dataclass(frozen=True, eq=False)
class UnionMDP:
    """The disjoint union of a family's realizations."""

    P: sp.csr_matrix  # (A * N, N)
    r: np.ndarray  # (A, N)
    offsets: np.ndarray  # (W + 1,)

    @property
    def n_states(self) -> int:
        return self.r.shape[1]

    @property
    def n_actions(self) -> int:
        return self.r.shape[0]

    def means(self, v: np.ndarray) -> np.ndarray:
        """Per-world mean of a union vector, shape ``(W,)``: the utilities."""
        return np.add.reduceat(v, self.offsets[:-1]) / np.diff(self.offsets)

    def backup(self, v: np.ndarray, gamma: float) -> np.ndarray:
        """``Q[a, g] = r[a, g] + gamma * sum_g' P(g'|a, g) v[g']``."""
        return self.r + gamma * (self.P @ v).reshape(self.r.shape)

    def policy_matrix(self, policy: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
        """``P_pi`` (sparse ``(N, N)``) and ``r_pi`` of a policy ``(N, A)`` on the union."""
        n = self.n_states
        weights = sp.diags(policy.T.ravel())
        stacked = weights @ self.P
        P_pi = sum(stacked[a * n:(a + 1) * n] for a in range(self.n_actions))
        return P_pi.tocsr(), np.einsum("ga,ag->g", policy, self.r)


def union(realizations: Realizations) -> UnionMDP:
    """The union MDP of a family, built from its pose-level table in one pass."""
    R = realizations
    n, n_actions = R.states.size, R.successor_state.shape[-1]
    used = R.pose_state >= 0
    src, w = R.pose_state[used], R.weight[used]
    mass = np.bincount(src, weights=w, minlength=n)
    rows = (np.arange(n_actions)[None, :] * n + src[:, None]).ravel()
    cols = R.successor_state[used].ravel()
    P = sp.csr_matrix((np.repeat(w / mass[src], n_actions), (rows, cols)), shape=(n_actions * n, n))
    r = np.stack([np.bincount(src, weights=w * R.reward[used][:, a], minlength=n) for a in range(n_actions)]) / mass
    return UnionMDP(P, r, R.offsets)


@dataclass(frozen=True, eq=False)
class FamilySolution:
    """Value iteration on every member at once: V*, Q* and the sweeps each member took."""

    v: np.ndarray  # (N,)
    q: np.ndarray  # (A, N)
    iterations: np.ndarray  # (W,)
    gamma: float
    accuracy: float


def value_iteration(m: UnionMDP, gamma: float = GAMMA, accuracy: float = ACCURACY,
                    max_iterations: int | None = None) -> FamilySolution:
    """:func:`robo.formalism.mdp.value_iteration` on each member, all in one sweep loop.

    A member stops (its values freeze) at the first sweep that changes them
    by less than ``accuracy``, exactly as it would on its own.
    ``max_iterations`` defaults to :func:`robo.formalism.mdp.sweep_bound`.
    """
    gamma = check_gamma(gamma)
    if not accuracy > 0:
        raise InputError(f"accuracy must be positive, got {accuracy!r}")
    if max_iterations is None:
        max_iterations = sweep_bound(gamma, accuracy, float(np.abs(m.r).max(initial=0.0)))
    n_worlds = m.offsets.size - 1
    v = np.zeros(m.n_states)
    iterations = np.zeros(n_worlds, np.int64)
    active = np.ones(n_worlds, bool)
    world = np.repeat(np.arange(n_worlds), np.diff(m.offsets))
    for k in range(1, max_iterations + 1):
        new = m.backup(v, gamma).max(0)
        change = np.maximum.reduceat(np.abs(new - v), m.offsets[:-1]) if m.n_states else np.zeros(0)
        v = np.where(active[world], new, v)
        finished = active & ~(change >= accuracy)
        iterations[finished] = k
        active &= ~finished
        if not active.any():
            return FamilySolution(v, m.backup(v, gamma), iterations, gamma, accuracy)
    raise NotConverged(f"value iteration did not reach accuracy {accuracy} in {max_iterations} sweeps")


def evaluate(m: UnionMDP, policy: np.ndarray, gamma: float = GAMMA) -> np.ndarray:
    """Exact :math:`V^\\pi` of a union policy ``(N, A)``: one sparse direct solve."""
    P_pi, r_pi = m.policy_matrix(policy)
    A = sp.identity(m.n_states, format="csc") - check_gamma(gamma) * P_pi.tocsc()
    return sla.splu(A).solve(r_pi)


def optimal_values(m: UnionMDP, gamma: float = GAMMA, warm_sweeps: int = WARM_SWEEPS
                   ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`robo.formalism.policies.optimal_values` on every member: V* and Q* to machine precision."""
    gamma = check_gamma(gamma)
    v = np.zeros(m.n_states)
    for _ in range(warm_sweeps):
        v = m.backup(v, gamma).max(0, initial=-np.inf)
    greedy = m.backup(v, gamma).argmax(0)
    for _ in range(10_000):
        v = evaluate(m, np.eye(m.n_actions)[greedy], gamma)
        q = m.backup(v, gamma)
        scale = np.maximum.reduceat(np.abs(v), m.offsets[:-1]).clip(1.0)[_world_of(m)]
        better = q.max(0, initial=-np.inf) > v + EXACT_TOLERANCE * scale
        if not better.any():
            return v, q
        greedy = np.where(better, q.argmax(0), greedy)
    raise NotConverged("policy iteration did not settle")


def _world_of(m: UnionMDP) -> np.ndarray:
    return np.repeat(np.arange(m.offsets.size - 1), np.diff(m.offsets))


def optimal_actions(m: UnionMDP, gamma: float = GAMMA, ties: str = "exact", tolerance: float | None = None):
    """:func:`robo.formalism.policies.optimal_actions` of every member, as a mask ``(N, A)``."""
    if check_choice("ties", ties, TIES) == "exact":
        v, q = optimal_values(m, gamma)
        scale = np.maximum.reduceat(np.abs(v), m.offsets[:-1]).clip(1.0)[_world_of(m)]
        tol = (EXACT_TOLERANCE if tolerance is None else tolerance) * scale
    else:
        q = value_iteration(m, gamma).q
        tol = ACCURACY if tolerance is None else tolerance
    return (q >= q.max(0) - tol).T


def random_optimal_policies(m: UnionMDP, gamma: float = GAMMA, **ties) -> np.ndarray:
    r""":math:`\pi^{rand*}` of every member, as a union policy ``(N, A)``."""
    mask = optimal_actions(m, gamma, **ties).astype(float)
    return mask / mask.sum(1, keepdims=True)


def extend(policy: np.ndarray, realizations: Realizations) -> np.ndarray:
    """:func:`robo.formalism.policies.extend` for every member: union policy ``(N, A)`` -> ``(W, |S|, A)``."""
    space = realizations.space
    out = np.full((len(realizations), space.n_states, space.n_actions), 1.0 / space.n_actions)
    out[realizations.world_of, realizations.states] = policy
    return out


# --- Cross-evaluation: many policies in many worlds, exactly ----------------------------------
#
# Two methods, and only two: the compiled kernel (robo.engine.kernel), which evaluates every call, and the dense
# solve of (I - gamma P_pi) v = r_pi for each pair, its reference in the tests. The benchmarks keep the others
# (the low-rank updates in numpy, a sparse and an iterative solve), and the roofline compares them all.

METHODS = ("compiled", "dense")
BATCH_BYTES = 64 * 2 ** 20  # per batch of stacked dense systems
CHUNK_ELEMENTS = 2 ** 23  # bound on K x (states of a chunk's worlds): bounds the temporaries per thread


def distinct_rows(policies: np.ndarray, chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Number the distinct rows of the policies: ``rows[ids[i, s]] == policies[i, s]``.

    Rows are compared as bytes (``+ 0.0`` turns -0.0 into 0.0), ``chunk`` policies at a time, so the
    temporaries stay small for many policies. ``rows`` are in the order of their bytes.
    """
    K, n, n_actions = policies.shape
    row = np.dtype((np.void, 8 * n_actions))

    def keys(i):
        return np.ascontiguousarray(policies[i:i + chunk].reshape(-1, n_actions) + 0.0).view(row).ravel()

    starts = range(0, K, chunk)
    distinct = np.unique(np.concatenate([np.unique(keys(i)) for i in starts])) if K else np.empty(0, row)
    ids = np.empty((K, n), np.int32)
    for i in starts:
        ids[i:i + chunk] = np.searchsorted(distinct, keys(i)).reshape(-1, n)
    return distinct.view(np.float64).reshape(-1, n_actions), ids


class PoseModel:
    """One world's P (sparse, built straight from the pose table) and r."""

    def __init__(self, realizations: Realizations, w: int):
        R = realizations
        lo, self.n = R.offsets[w], int(R.n_states[w])
        p = np.flatnonzero(R.pose_state[w] >= 0)
        src = R.pose_state[w, p] - lo
        order = np.argsort(src, kind="stable")
        p, self.src = p[order], src[order]
        starts = np.searchsorted(self.src, np.arange(self.n + 1))
        wt = R.weight[w, p]
        self.wt = wt / np.add.reduceat(wt, starts[:-1])[self.src]  # P(pose | state)
        self.succ = R.successor_state[w, p] - lo  # (poses, A)
        n_actions, n_poses = self.succ.shape[1], p.size
        indptr = (starts[None, :-1] + n_poses * np.arange(n_actions)[:, None]).ravel()
        data = (np.tile(self.wt, n_actions), self.succ.T.ravel(), np.append(indptr, n_actions * n_poses))
        self.P = sp.csr_matrix(data,
                               shape=(n_actions * self.n, self.n))  # rows a * n + s; duplicates add up
        self.r = np.stack([np.bincount(self.src, weights=self.wt * R.reward[w, p, a], minlength=self.n)
                           for a in range(n_actions)])

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``P_a x`` for every action: shape ``(A, n) + x.shape[1:]``."""
        return (self.P @ x).reshape((-1, self.n) + x.shape[1:])

    def policy_matrix(self, policy: np.ndarray) -> np.ndarray:
        """Dense ``P_pi[s, s']`` of a policy ``(n, A)``."""
        n = self.n
        idx = (self.src[:, None] * n + self.succ).ravel()
        weights = (self.wt[:, None] * policy[self.src]).ravel()
        return np.bincount(idx, weights=weights, minlength=n * n).reshape(n, n)



def cross_utilities(policies, realizations: Realizations, gamma: float = GAMMA, worlds=None,
                    chunk_worlds: int = 32, workers: int | None = None, method: str = "compiled") -> np.ndarray:
    """``U[i, j] = V_j(policies[i])`` for policies ``(K, |S|, A)`` on the state action space.

    ``worlds`` picks the members to evaluate in (default all); the result has
    shape ``(K, len(worlds))``. Chunks of at most ``chunk_worlds`` worlds (fewer
    when K is large, to bound memory) run on ``workers`` threads (default: one
    per core), :func:`in_chunks`. ``method`` says how each pair's
    ``(I - gamma P_pi) v = r_pi`` is solved; both are exact, and agree to about 1e-13:

    - ``"compiled"`` (default): low-rank updates against a reference policy per world, compiled with
      numba (:mod:`robo.engine.kernel`): a chunk of worlds in one call without the GIL, equal restricted
      policies solved once. Its first use in an environment compiles it (kept on disk);
    - ``"dense"``: per world, batched ``numpy.linalg.solve`` of the stacked ``(K, n, n)`` systems, the
      reference the tests hold the kernel to.

    Each gives the same bits whatever the chunking and the threads.
    """
    gamma = check_gamma(gamma)
    check_choice("method", method, METHODS)
    rows, ids = distinct_rows(np.asarray(policies, float))
    if method == "compiled":
        from robo.engine import kernel  # numba loads (or compiles) the kernel on first use only
        prepared = kernel.Prepared(rows, ids)  # once for every chunk

        def solve(rows, ids, realizations, chunk, gamma):
            return kernel.cross_chunk(prepared, realizations, chunk, gamma)
    else:
        solve = dense_chunk
    return in_chunks(solve, rows, ids, realizations, gamma, worlds, chunk_worlds, workers)


def in_chunks(solve, rows, ids, realizations: Realizations, gamma: float, worlds=None, chunk_worlds: int = 32,
              workers: int | None = None) -> np.ndarray:
    """``U[:, worlds]`` by ``solve(rows, ids, realizations, chunk, gamma)``, shape ``(K, len(chunk))``, over
    chunks of at most ``chunk_worlds`` worlds (fewer for many policies) on ``workers`` threads, BLAS on one.

    The policies come as :func:`distinct_rows`: ``rows`` ``(R, A)`` and ``ids`` ``(K, |S|)``.
    """
    K = ids.shape[0]
    worlds = np.arange(len(realizations)) if worlds is None else np.asarray(worlds, np.int64)
    # a chunk's working set grows with K x its states: fewer worlds per chunk for many policies
    per_world = max(1, K * int(realizations.n_states.max(initial=1)))
    chunk_worlds = max(1, min(chunk_worlds, CHUNK_ELEMENTS // per_world))
    chunks = [worlds[i:i + chunk_worlds] for i in range(0, worlds.size, chunk_worlds)]
    # threadpool_limits sets a process-wide count, so it is held around the whole pool
    with threadpool_limits(1), ThreadPoolExecutor(workers or os.cpu_count() or 1) as pool:
        parts = list(pool.map(lambda ch: solve(rows, ids, realizations, ch, gamma), chunks))
    return np.concatenate(parts, 1) if parts else np.empty((K, 0))


def dense_chunk(rows, ids, realizations: Realizations, chunk, gamma):
    """``method="dense"``: ``(I - gamma P_pi) v = r_pi`` for a stack of policies at once, world by world."""
    out = np.empty((ids.shape[0], chunk.size))
    for j, w in enumerate(chunk):
        model = PoseModel(realizations, w)
        n = model.n
        P = model.P.toarray().reshape(-1, n, n)  # (A, n, n)
        pi = rows[ids[:, realizations.local_states(w)]]  # (K, n, A)
        step = max(1, BATCH_BYTES // (8 * n * n))
        for b in range(0, pi.shape[0], step):
            p = pi[b:b + step]
            system = np.eye(n) - gamma * np.einsum("ksa,ast->kst", p, P)
            r_pi = np.einsum("ksa,as->ks", p, model.r)
            out[b:b + step, j] = np.linalg.solve(system, r_pi[..., None])[..., 0].mean(1)
    return out


def prepare(rows, ids, method: str):
    """What every chunk of a call by ``method`` shares about the policies, computed once: for
    ``"compiled"`` a :class:`robo.engine.kernel.Prepared` (distinct policies, reference rows), else None."""
    if method != "compiled":
        return None
    from robo.engine import kernel
    return kernel.Prepared(rows, ids)


def cross_chunk(rows, ids, realizations: Realizations, chunk, gamma: float = GAMMA,
                method: str = "compiled", prepared=None) -> np.ndarray:
    """``U[:, chunk]``: the work of one chunk of :func:`cross_utilities`, shape ``(K, len(chunk))``.

    The policies come as :func:`distinct_rows`: ``rows`` ``(R, A)`` and
    ``ids`` ``(K, |S|)``; ``chunk`` indexes the members of ``realizations``.
    ``method`` is ``"compiled"`` or ``"dense"``, as in :func:`cross_utilities`;
    ``prepared`` (compiled only) is :func:`prepare`'s of the same ``rows`` and ``ids``, made once for
    every chunk of a run rather than per chunk.

    Every pair's arithmetic depends on that pair (and the whole policy set, which
    picks the reference rows) alone, never on the chunk or the thread, so any
    chunking gives the same bits. BLAS and LAPACK run on one thread here for that
    reason: their threaded kernels may sum in another order.
    """
    check_choice("method", method, METHODS)
    chunk = np.asarray(chunk, np.int64)
    if method == "compiled":
        from robo.engine import kernel
        return kernel.cross_chunk(prepared or prepare(rows, ids, method), realizations, chunk, check_gamma(gamma))
    with threadpool_limits(1):
        return dense_chunk(rows, ids, realizations, chunk, check_gamma(gamma))


# --- The experiment of Sects. 8 and 9 ----------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Plan:
    """Which policies the experiment trains and in which worlds it evaluates them.

    Rotated worlds have identical realizations, so each rotation class is
    observed and evaluated in once, through its first member, and weighted by
    its size. When the family is closed under the symmetry of the square,
    mirror images also generalize equally well, so one policy is trained per
    class of the whole group. Shapes: ``C`` rotation classes, ``K`` trained
    policies, ``W`` worlds.
    """

    evaluated: np.ndarray  # (C,) the world representing each rotation class, in increasing order
    weight: np.ndarray  # (C,) the size of each rotation class
    trained: np.ndarray  # (K,) the rotation classes whose random optimal policy is trained
    policy_of: np.ndarray  # (W,) the trained policy whose value each world takes
    class_of: np.ndarray  # (W,) the rotation class of each world

    def spread(self, u_trained: np.ndarray) -> np.ndarray:
        """Per-world values ``(W,)`` from per-policy values ``(K,)``."""
        return np.asarray(u_trained)[self.policy_of]


def plan(worlds, closed_under_symmetry: bool = False, use_symmetry: bool = True) -> Plan:
    """The :class:`Plan` of the experiment on ``worlds``; ``use_symmetry=False`` shares nothing.

    The last few plans are kept (read-only): the experiments of many readings on one family share theirs.
    """
    return _plan(tuple(worlds), bool(closed_under_symmetry), bool(use_symmetry))


@lru_cache(maxsize=8)
def _plan(worlds: tuple, closed_under_symmetry: bool, use_symmetry: bool) -> Plan:
    worlds = list(worlds)
    rotation = symmetry.classes(worlds, range(4)) if use_symmetry else np.arange(len(worlds))
    _, rep, weight = np.unique(rotation, return_index=True, return_counts=True)
    if closed_under_symmetry and use_symmetry:  # one policy per class of the whole group, taken from the rotation reps
        _, trained = np.unique(symmetry.classes([worlds[i] for i in rep]), return_index=True)
        group = symmetry.classes(worlds)
    else:
        trained, group = np.arange(rep.size), rotation
    arrays = rep, weight, trained, _class_index(group, rep[trained]), _class_index(rotation, rep)
    for a in arrays:
        a.flags.writeable = False
    return Plan(*arrays)


def family_means(blocks, weight) -> np.ndarray:
    """``sum_j weight[j] U[:, j] / sum(weight)`` from the column blocks of ``U`` ``(K, C)``, in order.

    Compensated (Neumaier) summation, one column at a time in world order, so
    the result does not depend on how ``U`` was cut into blocks. Shape ``(K,)``.
    """
    weight = np.asarray(weight, float)
    total = comp = None
    j = 0
    for block in blocks:
        block = np.asarray(block, float)
        for col in block.T:
            x = col * weight[j]
            if total is None:
                total, comp = x.copy(), np.zeros_like(x)
            else:
                t = total + x
                comp += np.where(np.abs(total) >= np.abs(x), (total - t) + x, (x - t) + total)
                total = t
            j += 1
    if j != weight.size:
        raise ValueError(f"family_means got {j} columns for {weight.size} weights")
    return (total + comp) / weight.sum()


def train(realizations: Realizations, gamma: float = GAMMA, ties: str = "exact",
          extension: Extension | str = UNIFORM) -> np.ndarray:
    """The extended random optimal policy of each realization, shape ``(W, |S|, A)``.

    ``extension`` is the rule for states a world never showed (default the
    paper's uniform rule; see :mod:`robo.blockworld.extension`).
    """
    return extend_family(random_optimal_policies(union(realizations), gamma, ties=ties), realizations, extension)


CLASS_CHUNK = 4096  # worlds evaluated in per call of cross_utilities, to bound U's memory


def _family_columns(policies, realizations: Realizations, gamma: float, workers):
    """The column blocks of ``U`` (policies, every member), a slice of members at a time."""
    for lo in range(0, len(realizations), CLASS_CHUNK):
        block = np.arange(lo, min(lo + CLASS_CHUNK, len(realizations)))
        yield cross_utilities(policies, realizations, gamma, worlds=block, workers=workers)


def generalization_utilities(worlds, readings: Readings = DEFAULTS, closed_under_symmetry: bool = False,
                             workers: int | None = None, extension: Extension | str = UNIFORM,
                             use_symmetry: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """:math:`V_{\\mathbf{E}}(\\pi_i^{rand*})` for every world of a family, and its |S_E|, under ``readings``
    (options, reward, ties and γ).

    Trains and evaluates as :func:`plan` says (either extension rule mirrors
    with the realization, so the symmetry shortcut holds for both);
    ``use_symmetry=False`` shares nothing: every world is observed and solved,
    and every policy evaluated in every world (same numbers, far slower).
    :mod:`robo.engine.distributed` runs the same work in resumable chunks. Returns
    ``(utility, n_states)``, each of shape ``(len(worlds),)``.
    """
    worlds = list(worlds)
    p = plan(worlds, closed_under_symmetry, use_symmetry)
    realizations = observe([worlds[i] for i in p.evaluated], readings.options, readings.reward)
    policies = train(realizations.subset(p.trained), readings.gamma, readings.ties, extension)
    u = family_means(_family_columns(policies, realizations, readings.gamma, workers), p.weight)
    return p.spread(u), realizations.n_states[p.class_of]


def family_utilities(policies, worlds, readings: Readings = DEFAULTS, workers: int | None = None) -> np.ndarray:
    """:math:`V_{\\mathbf{E}}(\\pi)` over the family ``worlds`` of each policy ``(K, |S|, A)``: shape ``(K,)``.

    Of ``readings``, the options, the reward and γ count (the policies are given, so the tie test does not)."""
    worlds = list(worlds)
    p = plan(worlds)
    realizations = observe([worlds[i] for i in p.evaluated], readings.options, readings.reward)
    return family_means(_family_columns(policies, realizations, readings.gamma, workers), p.weight)


def load_kernel() -> None:
    """Load the compiled kernel (:mod:`robo.engine.kernel`) from numba's disk cache, or compile it, as the first
    evaluation in a process would: a process forked after this finds it loaded. Two small worlds are evaluated,
    on one thread."""
    realizations = observe([World(), World(((0, 0),))])
    cross_utilities(train(realizations), realizations, workers=1)


def _class_index(labels: np.ndarray, rep: np.ndarray) -> np.ndarray:
    """Position in ``rep`` of each element's class representative."""
    lookup = np.empty(labels.max() + 1, np.int64)
    lookup[labels[rep]] = np.arange(rep.size)
    return lookup[labels]


def optimal_policies(m: UnionMDP, gamma: float = GAMMA, tie_rule: str = "first", **ties) -> np.ndarray:
    """A deterministic optimal policy of every member (:func:`robo.formalism.policies.optimal_policy`), ``(N, A)``."""
    from robo.formalism.policies import pick_optimal
    return pick_optimal(optimal_actions(m, gamma, **ties), tie_rule)

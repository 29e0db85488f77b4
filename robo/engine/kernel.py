"""The compiled cross-evaluation kernel: every pair of a chunk of worlds in one call.

The arithmetic is that of :func:`robo.engine.batch._cross_chunk_serial` (Woodbury
updates against a reference policy per world, see the comment above
``BUCKETS`` in :mod:`robo.engine.batch`), compiled with numba so that nothing runs
in Python per world or per pair, and without the GIL, so that threads run in
parallel. Per world:

1. the reference row of each state (the most common row held, the smallest
   row id among equals, as :func:`robo.engine.batch._mode`);
2. ``M = (I - gamma P_0)^-1`` by LU with partial pivoting, ``v_0 = M r_0``,
   ``c`` = the mean of M's rows, and ``G_a = P_a M`` row by row from the poses;
3. the deviations ``q`` (a state and the row a policy holds there instead of
   the reference): ``pm[q] = (coef P M)[s]``, ``dr[q]``, ``dv0[q]``;
4. the pairs: each policy's deviation list; policies whose lists are equal
   (the same restricted policy) are solved once; each distinct one gathers its
   ``k x k`` system ``B = I - gamma (Delta M)_DD`` and its right-hand side
   into a scratch buffer and solves it by LU with partial pivoting in place.

Every pair's arithmetic depends on its world, its own deviation list and the
reference rows (which depend on the whole policy set) alone: loops run in a
fixed order, with no reassociation (no ``fastmath``) and no BLAS, so the bits
do not depend on the chunk, the thread or the other pairs.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_EMPTY = -1


@njit(cache=True, nogil=True)
def lu_solve(B, y, k, prow):
    """Solve ``B x = y`` for the ``k x k`` system stored row by row in ``B[:k * k]``; ``y[:k]`` becomes x.

    Gaussian elimination with partial pivoting on the augmented system, then
    back substitution; ``B`` is overwritten, ``prow`` (length >= k) is scratch.
    The pivot row is copied to ``prow`` so that the row updates are plain
    vectorizable loops, and the indices are unsigned so that numba emits no
    negative-index wraparound (which would keep LLVM from vectorizing).
    Returns False if a pivot is exactly zero (a singular system).
    """
    one = np.uint64(1)
    k = np.uint64(k)
    for j in range(k):
        jo = j * k
        p = j
        big = abs(B[jo + j])
        for i in range(j + one, k):
            v = abs(B[i * k + j])
            if v > big:
                big = v
                p = i
        if big == 0.0:
            return False
        if p != j:
            po = p * k
            for t in range(j, k):
                tmp = B[jo + t]
                B[jo + t] = B[po + t]
                B[po + t] = tmp
            tmp = y[j]
            y[j] = y[p]
            y[p] = tmp
        m = k - j - one
        for t in range(m):
            prow[t] = B[jo + j + one + t]
        inv = 1.0 / B[jo + j]
        yj = y[j]
        for i in range(j + one, k):
            io = i * k + j
            l = B[io] * inv
            io += one
            for t in range(m):
                B[io + t] -= l * prow[t]
            y[i] -= l * yj
    for jj in range(k):
        j = k - one - jj
        jo = j * k
        s = y[j]
        for t in range(j + one, k):
            s -= B[jo + t] * y[t]
        y[j] = s / B[jo + j]
    return True


@njit(cache=True, nogil=True)
def inverse(A, out, work, perm):
    """``out = A^-1`` for a square ``A`` by LU with partial pivoting; ``A`` is overwritten by its factors.

    ``work`` is a scratch vector of length >= n, ``perm`` an int vector of length >= n.
    Rows are updated through 1-D views, so the inner loops vectorize.
    """
    n = A.shape[0]
    for i in range(n):
        perm[i] = i
    for j in range(n):
        p = j
        big = abs(A[j, j])
        for i in range(j + 1, n):
            v = abs(A[i, j])
            if v > big:
                big, p = v, i
        if big == 0.0:
            raise ZeroDivisionError("singular system")
        if p != j:
            Aj, Ap = A[j], A[p]
            for t in range(n):
                tmp = Aj[t]
                Aj[t] = Ap[t]
                Ap[t] = tmp
            tmp_i = perm[j]
            perm[j] = perm[p]
            perm[p] = tmp_i
        m = n - j - 1
        pivot_row = A[j, j + 1:]
        for t in range(m):
            work[t] = pivot_row[t]
        inv = 1.0 / A[j, j]
        for i in range(j + 1, n):
            Ai = A[i, j + 1:]
            l = A[i, j] * inv
            A[i, j] = l
            if l != 0.0:
                for t in range(m):
                    Ai[t] -= l * work[t]
    # out = U^-1 L^-1 P: first L Y = P, row by row (Y[i] = P[i] - sum_{t<i} L[i, t] Y[t])
    for i in range(n):
        oi = out[i]
        for u in range(n):
            oi[u] = 0.0
        oi[perm[i]] = 1.0
        for t in range(i):
            l = A[i, t]
            if l != 0.0:
                ot = out[t]
                for u in range(n):
                    oi[u] -= l * ot[u]
    # then U X = Y from the bottom row up
    for ii in range(n):
        i = n - 1 - ii
        oi = out[i]
        for t in range(i + 1, n):
            u_it = A[i, t]
            if u_it != 0.0:
                ot = out[t]
                for u in range(n):
                    oi[u] -= u_it * ot[u]
        d = 1.0 / A[i, i]
        for u in range(n):
            oi[u] *= d
    return out


@njit(cache=True, nogil=True)
def _reference(held, counts):
    """The most common value of ``held`` (the smallest among equals); ``counts`` is zero on entry and exit."""
    best, best_count = 0, -1
    for h in held:
        counts[h] += 1
    for h in held:
        c = counts[h]
        if c > best_count or (c == best_count and h < best):
            best, best_count = h, c
    for h in held:
        counts[h] = 0
    return best


@njit(cache=True, nogil=True)
def prepare(rows, idsT, ref_code, counts, codes, pose_state, successor_state, weight, reward, lo, n, gamma, dedupe):
    """Steps 1 to 5 of the module docstring for one world of ``n >= 1`` states.

    ``idsT`` ``(|S|, K)`` is the transpose of the policies' row ids; ``ref_code``
    ``(|S|,)`` caches the reference row of each state of the space (-1: not yet
    computed), ``counts`` ``(R,)`` is zero scratch. Returns ``(pm, dr, dv0, c, cr0, start, dq, ds, same)``: policy i's deviations
    are ``dq[start[i]:start[i + 1]]`` (indices into pm, dr, dv0) at local states
    ``ds[...]``; ``same[i]`` is the first policy with the same list.
    """
    K = idsT.shape[1]
    n_rows, n_actions = rows.shape
    # 1. the reference row of each state: the same in every world that has the state
    ref = np.empty(n, np.int64)
    for s in range(n):
        code = codes[s]
        if ref_code[code] < 0:
            ref_code[code] = _reference(idsT[code], counts)
        ref[s] = ref_code[code]

    # 2. the poses of each state (in pose order), P(pose | state), r, P_0, r_0
    n_poses = pose_state.shape[0]
    mass = np.zeros(n)
    n_of = np.zeros(n + 1, np.int64)
    for p in range(n_poses):
        g = pose_state[p]
        if g >= 0:
            mass[g - lo] += weight[p]
            n_of[g - lo + 1] += 1
    for s in range(n):
        n_of[s + 1] += n_of[s]
    fill = n_of[:-1].copy()
    pose = np.empty(n_of[n], np.int64)
    wt = np.empty(n_of[n])
    for p in range(n_poses):
        g = pose_state[p]
        if g >= 0:
            s = g - lo
            pose[fill[s]] = p
            wt[fill[s]] = weight[p] / mass[s]
            fill[s] += 1
    r = np.zeros((n_actions, n))
    A0 = np.zeros((n, n))
    r0 = np.zeros(n)
    for s in range(n):
        rho0 = rows[ref[s]]
        for e in range(n_of[s], n_of[s + 1]):
            p = pose[e]
            for a in range(n_actions):
                r[a, s] += wt[e] * reward[p, a]
                A0[s, successor_state[p, a] - lo] -= gamma * (wt[e] * rho0[a])
        for a in range(n_actions):
            r0[s] += rho0[a] * r[a, s]
        A0[s, s] += 1.0

    # 3. M = (I - gamma P_0)^-1, v_0 = M r_0, c = mean of M's rows, c r_0
    M = np.empty((n, n))
    inverse(A0, M, np.empty(n), np.empty(n, np.int64))
    v0 = np.zeros(n)
    c = np.zeros(n)
    for s in range(n):
        acc = 0.0
        for t in range(n):
            acc += M[s, t] * r0[t]
            c[t] += M[s, t]
        v0[s] = acc
    cr0 = 0.0
    for t in range(n):
        c[t] /= n
        cr0 += c[t] * r0[t]

    # 4. the deviations: q[s, i] numbers the distinct (state, row) pairs held instead of the reference
    q = np.empty((n, K), np.int32)
    stamp = np.full(n_rows, -1, np.int64)
    slot = np.empty(n_rows, np.int32)
    dev_state = np.empty(n * min(K, n_rows) + 1, np.int64)
    dev_row = np.empty(n * min(K, n_rows) + 1, np.int64)
    nq = 0
    k = np.zeros(K, np.int64)
    for s in range(n):
        held = idsT[codes[s]]
        for i in range(K):
            h = held[i]
            if h == ref[s]:
                q[s, i] = _EMPTY
            else:
                if stamp[h] != s:
                    stamp[h] = s
                    slot[h] = nq
                    dev_state[nq] = s
                    dev_row[nq] = h
                    nq += 1
                q[s, i] = slot[h]
                k[i] += 1
    # pm[d] = (coef P M)[s], dr[d] = coef . r[:, s], dv0[d] = (coef P v_0)[s] with coef = row - reference row
    pm = np.zeros((nq, n))
    dr = np.zeros(nq)
    dv0 = np.zeros(nq)
    coef = np.empty(n_actions)
    for d in range(nq):
        s = dev_state[d]
        rho, rho0 = rows[dev_row[d]], rows[ref[s]]
        for a in range(n_actions):
            coef[a] = rho[a] - rho0[a]
            dr[d] += coef[a] * r[a, s]
        pmd = pm[d]
        for e in range(n_of[s], n_of[s + 1]):
            p = pose[e]
            for a in range(n_actions):
                f = wt[e] * coef[a]
                if f != 0.0:
                    succ = successor_state[p, a] - lo
                    dv0[d] += f * v0[succ]
                    Ms = M[succ]
                    for t in range(n):
                        pmd[t] += f * Ms[t]

    # 5. each policy's deviation list (states increasing), and the policies with equal lists
    start = np.zeros(K + 1, np.int64)
    for i in range(K):
        start[i + 1] = start[i] + k[i]
    dq = np.empty(start[K], np.int32)
    ds = np.empty(start[K], np.int32)
    pos = start[:-1].copy()
    for s in range(n):
        for i in range(K):
            d = q[s, i]
            if d != _EMPTY:
                dq[pos[i]] = d
                ds[pos[i]] = s
                pos[i] += 1
    same = np.arange(K)  # same[i]: the first policy with i's list
    if dedupe and K > 1:
        size = 1
        while size < 2 * K:
            size *= 2
        table = np.full(size, -1, np.int64)
        for i in range(K):
            h = np.uint64(k[i]) * np.uint64(0x9E3779B97F4A7C15)
            for e in range(start[i], start[i + 1]):
                h = (h ^ np.uint64(dq[e])) * np.uint64(0x100000001B3)
            slot_i = np.int64(h >> np.uint64(40)) & (size - 1)
            while True:
                j = table[slot_i]
                if j < 0:
                    table[slot_i] = i
                    break
                if k[j] == k[i]:
                    equal = True
                    for e in range(k[i]):
                        if dq[start[i] + e] != dq[start[j] + e]:
                            equal = False
                            break
                    if equal:
                        same[i] = j
                        break
                slot_i = (slot_i + 1) & (size - 1)

    return pm, dr, dv0, c, cr0, start, dq, ds, same


@njit(cache=True, nogil=True)
def _world(rows, idsT, ref_code, counts, codes, pose_state, successor_state, weight, reward, lo, n, gamma, dedupe,
           out, col, stats):
    """Every policy's utility in one world: ``out[:, col]``. See the module docstring."""
    K = idsT.shape[1]
    if n == 0:
        for i in range(K):
            out[i, col] = 0.0
        return
    pm, dr, dv0, c, cr0, start, dq, ds, same = prepare(rows, idsT, ref_code, counts, codes, pose_state,
                                                       successor_state, weight, reward, lo, n, gamma, dedupe)
    nq = dr.size
    n_poses_per_state = float(pose_count(pose_state)) / n * 2.0  # about 2 of 3 actions have a nonzero coefficient
    # 6. the pairs: B = I - gamma (Delta M)_DD, y = dv0_D + (Delta M)_DD dr_D, B x = y
    k = start[1:] - start[:-1]
    kmax = 0
    for i in range(K):
        kmax = max(kmax, k[i])
    B = np.empty(kmax * kmax)
    y = np.empty(kmax)
    drD = np.empty(kmax)
    prow = np.empty(kmax)
    cols = np.empty(kmax, np.uint64)
    pmf = pm.ravel()
    nn = np.uint64(n)
    solved = 0
    for i in range(K):
        if same[i] != i:
            out[i, col] = out[same[i], col]
            continue
        kk = np.uint64(k[i])
        o = start[i]
        for u in range(kk):
            drD[u] = dr[dq[o + u]]
            cols[u] = np.uint64(ds[o + u])
        for u in range(kk):
            d = dq[o + u]
            ro = np.uint64(d) * nn
            acc = dv0[d]
            bo = u * kk
            for t in range(kk):
                b = pmf[ro + cols[t]]
                acc += b * drD[t]
                B[bo + t] = -gamma * b
            B[bo + u] += 1.0
            y[u] = acc
        if not lu_solve(B, y, kk, prow):
            raise ZeroDivisionError("singular Woodbury system")
        total = cr0
        for u in range(kk):
            total += c[ds[o + u]] * drD[u]
        acc = 0.0
        for u in range(kk):
            acc += c[ds[o + u]] * y[u]
        out[i, col] = total + gamma * acc
        solved += 1
        fk = float(kk)
        stats[2] += 2.0 / 3.0 * fk * fk * fk + 2.0 * fk * fk  # LU and the two triangular sweeps
        stats[3] += 3.0 * fk * fk + 4.0 * fk  # gathering B and y, and the mean
    stats[0] += solved
    stats[1] += K
    fn = float(n)
    # the inverse (LU, then L and U solves with n right-hand sides), v_0, c, and the deviations' rows
    stats[4] += 2.0 / 3.0 * fn * fn * fn + 2.0 * fn * fn * fn + 3.0 * fn * fn + 2.0 * fn * nq * n_poses_per_state
    stats[5] += nq


@njit(cache=True, nogil=True)
def cross_worlds(rows, ids, chunk, offsets, states, pose_state, successor_state, weight, reward, gamma, dedupe, out, stats):
    """``out[:, j]`` = every policy's utility in world ``chunk[j]``: the whole chunk in one call.

    ``rows`` ``(R, A)`` and ``ids`` ``(K, |S|)`` are the policies as
    :func:`robo.engine.batch.distinct_rows` numbers them; the other arrays are those
    of :class:`robo.blockworld.realization.Realizations`. ``stats`` (float64, 6) accumulates
    the systems solved, the pairs, the flops of their LU solves, of gathering
    them, of the per-world precomputation (a model, see :data:`STATS`), and the
    deviations stored.
    """
    K, n_codes = ids.shape
    idsT = np.empty((n_codes, K), np.int32)
    for i in range(K):
        for code in range(n_codes):
            idsT[code, i] = ids[i, code]
    ref_code = np.full(n_codes, -1, np.int64)
    counts = np.zeros(rows.shape[0], np.int64)
    for j in range(chunk.size):
        w = chunk[j]
        lo = offsets[w]
        n = offsets[w + 1] - lo
        _world(rows, idsT, ref_code, counts, states[lo:lo + n], pose_state[w], successor_state[w], weight[w],
               reward[w], lo, n, gamma, dedupe, out, j, stats)


STATS = ("systems solved", "pairs", "LU flops", "gather flops", "world flops", "deviations")


@njit(cache=True, nogil=True)
def pose_count(pose_state):
    c = 0
    for g in pose_state:
        if g >= 0:
            c += 1
    return c


def cross_chunk(rows, ids, realizations, chunk, gamma, dedupe=True, stats=None):
    """``U[:, chunk]`` by the compiled kernel, shape ``(K, len(chunk))``."""
    R = realizations
    chunk = np.ascontiguousarray(chunk, np.int64)
    out = np.empty((ids.shape[0], chunk.size))
    if out.size == 0:
        return out
    stats = np.zeros(len(STATS)) if stats is None else stats
    cross_worlds(np.ascontiguousarray(rows, np.float64), np.ascontiguousarray(ids, np.int32), chunk,
                 np.ascontiguousarray(R.offsets, np.int64), np.ascontiguousarray(R.states, np.int64),
                 np.ascontiguousarray(R.pose_state, np.int64), np.ascontiguousarray(R.successor_state, np.int64),
                 np.ascontiguousarray(R.weight, np.float64), np.ascontiguousarray(R.reward, np.float64),
                 float(gamma), bool(dedupe), out, stats)
    return out

"""The experiment of Sects. 8 and 9 in resumable chunks, on Dask (``dask.distributed``).

The work is the table ``U[i, j] = V_j(pi_i)`` of :func:`robo.engine.batch.cross_utilities`:
``K`` policies evaluated in the ``C`` rotation classes of a family
(:func:`robo.engine.batch.plan`). It is cut into chunks of consecutive evaluation
worlds; one task observes a chunk's worlds and returns its block ``U[:, chunk]``
``(K, len(chunk))``, computed by the very function the single-process path uses.
The driver writes each finished block to disk as it arrives (temp file +
rename), so a run that is killed resumes where it stopped: finished chunks are
read back, never recomputed, and each chunk has exactly one file. Each pair's
arithmetic does not depend on the chunk, and the blocks are summed column by
column in world order (:func:`robo.engine.batch.family_means`), so the numbers are the
same, bit for bit, whatever the scheduler and the chunking, and equal those of
:func:`robo.engine.batch.generalization_utilities`.

A run lives in a directory keyed by everything that decides its numbers: the
worlds, the simulator and reward options, gamma, the tie rule, the chunking, a
hash of the library's code and the versions of numpy, scipy, numba and llvmlite. A different
setting never reuses another run's chunks. Layout::

    run.json              the settings (the key's preimage) and the chunk layout
    policies.npz          the trained policies as distinct rows + row ids per state
    chunks/00012.npz      U block (K, w), |S_E| of its worlds (w,), seconds it took

The scheduler is ``None`` or ``"local"`` (a :class:`~dask.distributed.LocalCluster`
of worker processes on this machine, one per core unless ``workers`` says),
``"synchronous"`` (every chunk in this process, no Dask), the address of a
running Dask scheduler such as ``"tcp://10.0.0.5:8786"`` (its workers need robo
installed, at the same code), or a :class:`~dask.distributed.Client`. A script
that starts a local cluster must guard its work with ``if __name__ == "__main__":``,
as every program whose worker processes are spawned must (notebooks and the
``robo`` command need nothing).

Cost, for scale: the three-block family is 5,278 policies in 10,416 rotation
classes, about 55 million pairs, 326 chunks of 32 worlds; a chunk takes about
6 s on one core of a quiet machine, so the run takes about 15 minutes on two.
Its chunks fill about 450 MB, and each worker peaks at about 700 MB.
"""
from __future__ import annotations

import dataclasses
import errno
import fcntl
import hashlib
import json
import logging
import os
import re
import sys
import tempfile
import time
import zipfile
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from itertools import islice
from pathlib import Path

import numpy as np
import scipy

from robo import __version__, paths
from robo.blockworld.realization import observe
from robo.blockworld.rewards import RewardFunction
from robo.blockworld.simulator import SimulatorOptions, World
from robo.engine import batch
from robo.engine.cache import code_hash
from robo.formalism.mdp import GAMMA, check_choice, check_gamma, is_integer
from robo.formalism.policies import TIES

log = logging.getLogger("robo")

SCHEDULERS = ("local", "synchronous")
SCHEDULER_HELP = "local (a cluster of worker processes here), synchronous (this process) or a Dask address tcp://HOST:PORT"
CHUNK_WORLDS = 32
CONNECT_TIMEOUT = 10  # seconds to reach a remote scheduler
_ADDRESS = re.compile(r"(tcp|tls)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.\-]+):(\d{1,5})")


def check_scheduler(scheduler):
    """``scheduler`` if it names a scheduler (see the module docstring), else ``ValueError``."""
    if scheduler is None or scheduler in SCHEDULERS or not isinstance(scheduler, str):
        return scheduler
    m = _ADDRESS.fullmatch(scheduler)
    if not m or not 1 <= int(m.group(3)) <= 65535:
        raise ValueError(f"malformed scheduler {scheduler!r}: use {SCHEDULER_HELP}")
    return scheduler


@dataclass(frozen=True)
class Engine:
    """How to run: where, in chunks of how many worlds, kept where. None of it changes a number."""

    scheduler: object = None  # None, "local", "synchronous", "tcp://HOST:PORT" or a dask.distributed.Client
    workers: int | None = None  # worker processes of a local cluster (default: one per core)
    chunk_worlds: int = CHUNK_WORLDS  # evaluation worlds per chunk
    run_dir: str | Path | None = None  # default: paths.runs() / <key>
    progress: bool = True  # a progress bar on stderr

    def __post_init__(self):
        check_scheduler(self.scheduler)
        for name, value in (("workers", self.workers), ("chunk_worlds", self.chunk_worlds)):
            if value is None and name == "workers":
                continue
            if not is_integer(value) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")


@dataclass(frozen=True)
class Cost:
    """What a run took. ``task_seconds`` adds up every chunk's compute time, also from earlier sessions."""

    run_dir: Path
    chunks: int
    computed: int  # chunks computed by this call
    reused: int  # chunks found on disk
    pairs: int  # (policy, world) pairs evaluated, K * C
    wall_seconds: float  # this call, start to finish
    task_seconds: float
    scheduler: str
    workers: int


@dataclass(frozen=True, eq=False)
class Result:
    """Utilities, |S_E| and the run's cost.

    :func:`generalization_utilities`: ``utility`` and ``n_states`` per world,
    shape ``(W,)``. :func:`family_utilities`: ``utility`` per policy ``(K,)``
    and ``n_states`` per world ``(W,)``.
    """

    utility: np.ndarray
    n_states: np.ndarray
    cost: Cost


def fingerprint() -> dict:
    """What must match between the driver and every worker for their numbers to agree."""
    return {"code": code_hash(), **_versions()}


def _versions() -> dict:
    """The versions of the libraries that compute the numbers: numpy and scipy, and numba and llvmlite, which
    compile the kernel (:mod:`robo.engine.kernel`); read from the installed metadata, so numba is not imported."""
    from importlib.metadata import version
    return {"numpy": np.__version__, "scipy": scipy.__version__, "numba": version("numba"),
            "llvmlite": version("llvmlite")}


def evaluate_chunk(rows: np.ndarray, ids: np.ndarray, worlds: Sequence[World], options: SimulatorOptions,
                   reward: RewardFunction, gamma: float,
                   method: str = "low-rank", prepared=None) -> tuple[np.ndarray, np.ndarray, float]:
    """One task: observe ``worlds`` and evaluate every policy in them, by ``method``.

    The policies are given as distinct rows ``rows`` ``(R, A)`` and the row
    each policy holds in each state, ``ids`` ``(K, |S|)``; ``method`` as in
    :func:`robo.engine.batch.cross_chunk`, with ``prepared`` made once for the run
    (:func:`robo.engine.batch.prepare`). Returns ``U`` ``(K, len(worlds))``,
    the worlds' |S_E| and the seconds it took.
    """
    start = time.perf_counter()
    realizations = observe(worlds, options, reward)
    U = batch.cross_chunk(rows, ids, realizations, np.arange(len(worlds)), gamma, method, prepared)
    return U, realizations.n_states.copy(), time.perf_counter() - start


def generalization_utilities(worlds, options: SimulatorOptions = SimulatorOptions(),
                             reward: RewardFunction = RewardFunction(), gamma: float = GAMMA, ties: str = "exact",
                             closed_under_symmetry: bool = False, engine: Engine = Engine(),
                             use_symmetry: bool = True) -> Result:
    """:func:`robo.engine.batch.generalization_utilities` in resumable chunks: the same numbers, bit for bit.

    The policies are trained here, once per run (kept in the run directory);
    the cross-evaluation runs in chunks on ``engine``. ``use_symmetry=False``
    shares nothing between rotated or mirrored worlds, as in :func:`robo.engine.batch.plan`.
    """
    worlds = list(worlds)
    gamma = check_gamma(gamma)
    check_choice("ties", ties, TIES)
    p = batch.plan(worlds, closed_under_symmetry, use_symmetry)
    settings = {"kind": "generalization", "ties": ties, "closed_under_symmetry": bool(closed_under_symmetry)}
    if not use_symmetry:  # only then, so that the runs kept with symmetry keep their key
        settings["use_symmetry"] = False

    def policies():
        return batch.train(observe([worlds[p.evaluated[i]] for i in p.trained], options, reward), gamma, ties)

    u, n_states, cost = _run(settings, policies, p.trained.size, [worlds[i] for i in p.evaluated], p.weight,
                             options, reward, gamma, engine, worlds)
    return Result(p.spread(u), n_states[p.class_of], cost)


def family_utilities(policies, worlds, options: SimulatorOptions = SimulatorOptions(),
                     reward: RewardFunction = RewardFunction(), gamma: float = GAMMA,
                     engine: Engine = Engine()) -> Result:
    """:func:`robo.engine.batch.family_utilities` in resumable chunks: each policy's utility over the family.

    ``policies`` has shape ``(K, |S|, A)``, on the state action space.
    """
    worlds = list(worlds)
    gamma = check_gamma(gamma)
    policies = np.asarray(policies, float)
    p = batch.plan(worlds)
    settings = {"kind": "family", "policies": hashlib.sha256(np.ascontiguousarray(policies + 0.0).tobytes()
                                                             + repr(policies.shape).encode()).hexdigest()}
    u, n_states, cost = _run(settings, lambda: policies, policies.shape[0], [worlds[i] for i in p.evaluated],
                             p.weight, options, reward, gamma, engine, worlds)
    return Result(u, n_states[p.class_of], cost)


# --- The run: its directory, its chunks, the scheduler ------------------------------------------

def _settings(settings: dict, worlds, evaluated, options, reward, gamma, engine) -> dict:
    cells = json.dumps([w.blocks for w in worlds]).encode()
    return {**settings, "worlds": len(worlds), "worlds_sha256": hashlib.sha256(cells).hexdigest(),
            "evaluated": len(evaluated), "options": dataclasses.asdict(options),
            "reward": dataclasses.asdict(reward), "gamma": gamma, "chunk_worlds": int(engine.chunk_worlds),
            "code": code_hash(), "robo": __version__, **_versions()}


def run_key(settings: dict) -> str:
    """The directory name of a run: its kind, its size and a hash of its settings."""
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    return f"{settings['kind']}-{settings['worlds']}-{digest}"


def check_run_dir(run_dir: Path) -> None:
    """``ValueError`` unless ``run_dir`` is a directory, or can be made one, that this process can write in.

    Probed with a directory made and removed in the nearest folder that exists, so nothing is left behind.
    """
    where = Path(os.path.abspath(run_dir))
    while not where.exists() and where != where.parent:
        where = where.parent
    try:
        if not where.is_dir():
            raise NotADirectoryError(errno.ENOTDIR, f"{where} is not a directory")
        os.rmdir(tempfile.mkdtemp(dir=where, prefix=".robo-probe-"))
    except OSError as e:
        raise ValueError(f"cannot use run dir {run_dir}: {e.strerror or e}") from None


@contextmanager
def _locked(run_dir: Path):
    """Hold the run directory for this process; a second run of it at the same time is refused."""
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        lock = open(run_dir / "run.lock", "w")
    except OSError as e:
        raise ValueError(f"cannot use run dir {run_dir}: {e.strerror or e}") from None
    with lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(f"run directory {run_dir} is in use by another process") from None
        for stale in run_dir.glob("**/.*.tmp"):  # left by a process that was killed mid-write
            stale.unlink()
        yield


def _manifest_matches(run_dir: Path, manifest: dict) -> bool:
    """Whether ``run_dir`` holds this run; ``ValueError`` if it holds another one."""
    path = run_dir / "run.json"
    if not path.exists():
        return False
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        _unreadable(path, e)
        return False
    if stored != manifest:
        raise ValueError(f"run directory {run_dir} holds a run with other settings: "
                         "give another run directory or remove it")
    return True


def _open_run(run_dir: Path, manifest: dict, policies) -> tuple[np.ndarray, np.ndarray]:
    """Check or write ``run.json`` and ``policies.npz``; the policies as ``(rows, ids)``."""
    if not _manifest_matches(run_dir, manifest):
        paths.write_atomic(run_dir / "run.json", json.dumps(manifest, indent=1, sort_keys=True))
    (run_dir / "chunks").mkdir(exist_ok=True)
    stored = run_dir / "policies.npz"
    if stored.exists():
        try:
            with np.load(stored) as z:
                return z["rows"], z["ids"]
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
            _unreadable(stored, e)
    rows, ids = batch.distinct_rows(np.asarray(policies(), float))
    if ids.shape[0] != manifest["policies"]:
        raise RuntimeError(f"trained {ids.shape[0]} policies, planned {manifest['policies']}")
    paths.write_atomic(stored, lambda f: np.savez(f, rows=rows, ids=ids))
    return rows, ids


def _chunk_path(run_dir: Path, i: int) -> Path:
    return run_dir / "chunks" / f"{i:05d}.npz"


def _read_chunk(path: Path, K: int, w: int, report: bool = False):
    """A finished chunk ``(U, n_states, seconds)``, or None if it is missing or not whole.

    With ``report``, a chunk that exists but cannot be read (truncated, corrupt, of another shape) is
    reported in one warning line and removed, so that it is computed again.
    """
    if not path.exists():
        return None
    try:
        with np.load(path) as z:
            U, n_states, seconds = z["U"], z["n_states"], float(z["seconds"])
        if U.shape != (K, w) or n_states.shape != (w,):
            raise ValueError(f"shape {U.shape} where ({K}, {w}) was expected")
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        if report:
            _unreadable(path, e)
            path.unlink(missing_ok=True)
        return None
    return U, n_states, seconds


def _unreadable(path: Path, error: Exception) -> None:
    detail = " ".join(str(error).split()) or "no detail"
    log.warning("robo: warning: %s of run %s is unreadable (%s: %s); computing it again",
                path.name, path.parents[1 if path.parent.name == "chunks" else 0].name, type(error).__name__, detail)


def _run(settings, policies, n_policies, evaluated, weight, options, reward, gamma, engine: Engine, worlds):
    """Evaluate the policies in every evaluated world, in chunks; the weighted means ``(K,)`` and |S_E| ``(C,)``."""
    start = time.perf_counter()
    # the method is the run's, chosen as the single-process path chooses it, so that both give the same bits
    method = batch.resolve_method("auto", n_policies, len(evaluated))
    settings = _settings({**settings, "method": method}, worlds, evaluated, options, reward, gamma, engine)
    run_dir = Path(engine.run_dir) if engine.run_dir is not None else paths.runs() / run_key(settings)
    size = engine.chunk_worlds
    bounds = [(lo, min(lo + size, len(evaluated))) for lo in range(0, len(evaluated), size)]
    manifest = {"settings": settings, "chunks": len(bounds), "policies": n_policies}
    check_run_dir(run_dir)
    # connect first, so that a scheduler that cannot be reached leaves nothing behind; not at all when done
    done = _manifest_matches(run_dir, manifest) and all(_chunk_path(run_dir, i).exists() for i in range(len(bounds)))
    with _scheduler(None if done else engine) as (client, where, threads), _locked(run_dir):
        rows, ids = _open_run(run_dir, manifest, policies)
        seconds = {}
        for i, (lo, hi) in enumerate(bounds):
            found = _read_chunk(_chunk_path(run_dir, i), n_policies, hi - lo, report=True)
            if found is not None:
                seconds[i] = found[2]
        reused = len(seconds)
        tasks = {i: tuple(evaluated[lo:hi]) for i, (lo, hi) in enumerate(bounds) if i not in seconds}

        def save(i, U, n_states, secs):
            paths.write_atomic(_chunk_path(run_dir, i), lambda f: np.savez(f, U=U, n_states=n_states, seconds=secs))
            seconds[i] = secs

        if tasks and done:  # every chunk was on disk, but some could not be read: compute those here
            where, threads = "this process (chunks found unreadable)", 1
        if tasks:
            from tqdm import tqdm
            with tqdm(total=len(bounds), initial=reused, unit="chunk", desc="chunks", file=sys.stderr,
                      disable=not engine.progress, mininterval=0.5 if sys.stderr.isatty() else 10) as bar:
                _execute(client, tasks, (rows, ids, options, reward, gamma, method), save, bar.update)

        n_states = []

        def blocks():  # in world order, one chunk at a time
            for i, (lo, hi) in enumerate(bounds):
                U, n, _ = _read_chunk(_chunk_path(run_dir, i), n_policies, hi - lo)
                n_states.append(n)
                yield U

        u = batch.family_means(blocks(), weight)
    cost = Cost(run_dir, len(bounds), len(tasks), reused, n_policies * len(evaluated), time.perf_counter() - start,
                float(sum(seconds.values())), where, threads)
    return u, np.concatenate(n_states) if n_states else np.zeros(0, np.int64), cost


def _execute(client, tasks: dict, shared: tuple, save, advance) -> None:
    """Run ``evaluate_chunk`` on every task, calling ``save(i, ...)`` as each one finishes."""
    rows, ids, options, reward, gamma, method = shared
    prepared = batch.prepare(rows, ids, method)  # once for the run, not once a task
    if client is None:
        for i, worlds in tasks.items():
            save(i, *evaluate_chunk(rows, ids, worlds, options, reward, gamma, method, prepared))
            advance()
        return
    from dask.distributed import as_completed
    threads = sum(client.nthreads().values())
    rows_f, ids_f, prepared_f = client.scatter([rows, ids, prepared], broadcast=True)
    queue = iter(tasks.items())
    index = {}

    def submit(item):
        i, worlds = item
        f = client.submit(evaluate_chunk, rows_f, ids_f, worlds, options, reward, gamma, method, prepared_f,
                          pure=False)
        index[f] = i
        return f

    try:  # a few tasks per thread in flight, so that memory stays bounded whatever the number of chunks
        running = as_completed([submit(item) for item in islice(queue, 2 * threads)])
        for future in running:
            save(index.pop(future), *future.result())
            future.release()
            advance()
            nxt = next(queue, None)
            if nxt is not None:
                running.add(submit(nxt))
    finally:
        if index:  # interrupted: leave nothing running on the cluster
            client.cancel(list(index))


@contextmanager
def _scheduler(engine: Engine | None):
    """``(client, description, threads)`` for the engine's scheduler; no client for "synchronous" or None."""
    if engine is None:
        yield None, "nothing (every chunk was on disk)", 0
        return
    if engine.scheduler == "synchronous":
        yield None, "this process (synchronous)", 1
        return
    from dask.distributed import Client, LocalCluster
    scheduler = engine.scheduler
    if isinstance(scheduler, Client):
        client, where = scheduler, str(scheduler.scheduler.address)
        _check_workers(client, where)
        yield client, where, sum(client.nthreads().values())
    elif scheduler in (None, "local"):
        n = engine.workers or os.cpu_count() or 1
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=":0", silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
            yield client, f"a local cluster of {n} worker processes", n
    else:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except OSError as e:
            raise ValueError(f"cannot reach a Dask scheduler at {scheduler}: {e}") from None
        with client:
            _check_workers(client, scheduler)
            yield client, scheduler, sum(client.nthreads().values())


def _check_workers(client, where: str) -> None:
    if any(f != fingerprint() for f in client.run(fingerprint).values()):
        raise ValueError(f"the Dask workers at {where} run other code (robo, numpy, scipy, numba or llvmlite) "
                         "than this process: install the same versions on them")

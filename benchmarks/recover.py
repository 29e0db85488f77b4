"""Side-by-side measurements behind the choices of robo.paper.recover (run: python benchmarks/recover.py [--quick]).

1. Throughput: candidate layouts scored per second on a world's own two
   numbers, one at a time (plain path) and batched (robo.paper.recover.Objective)
   at several batch sizes.
2. Search: evaluations and seconds until the first layout matching Fig. 2's
   two printed numbers, by exhaustive enumeration (block counts 0, 1, ...)
   and by annealing (several seeds, same evaluation budget).
"""
import sys
import time

import numpy as np

from robo.blockworld.families import random_worlds
from robo.blockworld.realization import realize
from robo.formalism.mdp import utility, value_iteration
from robo.formalism.policies import random_policy
from robo.paper.recover import Objective, anneal, exhaustive

quick = "--quick" in sys.argv
rng = np.random.default_rng(0)
worlds = list(random_worlds(4, 256 if quick else 1024, rng))

t = time.perf_counter()
for w in worlds[:64]:
    m = realize(w)
    value_iteration(m).utility, utility(m, random_policy(m.n_states))
plain = 64 / (time.perf_counter() - t)
print(f"plain path, one world at a time: {plain:8.0f} worlds/s")
objective = Objective("fig2")
for size in (32, 128, 512) if quick else (32, 128, 512, 1024):
    t = time.perf_counter()
    for lo in range(0, len(worlds), size):
        objective(worlds[lo:lo + size])
    print(f"batched, {size:4d} at once, full:       {len(worlds) / (time.perf_counter() - t):8.0f} worlds/s")
    t = time.perf_counter()
    for lo in range(0, len(worlds), size):
        objective(worlds[lo:lo + size], threshold=20.0)
    print(f"batched, {size:4d} at once, screened:   {len(worlds) / (time.perf_counter() - t):8.0f} worlds/s")

budget = 20_000 if quick else 90_000
t = time.perf_counter()
found, counts = exhaustive([objective], max_blocks=4, progress=False)
print(f"exhaustive to 4 blocks: {found['fig2'].evaluations} evaluations, {time.perf_counter() - t:.0f} s, "
      f"matching classes by blocks {counts['fig2']}")
for seed in range(2 if quick else 4):
    t = time.perf_counter()
    f = anneal(objective, seed=seed, budget_evaluations=budget, n_chains=128, max_blocks=8, stop_at_match=True,
               progress=False)
    best = f.ranked()[0]
    print(f"anneal seed {seed}: {f.evaluations} evaluations, {time.perf_counter() - t:.0f} s, "
          f"{len(f.matches)} matches, best distance {best[1]:.2f} with {len(best[0])} blocks")

"""Side by side: the generalization experiment with the uniform and the similarity extension.

    nice -n 10 .venv/bin/python benchmarks/extension_rules.py [FAMILY ...]

Prints the wall time, the number of distinct policy rows and the mean
utility of each rule on each family (default one-block and two-block).
Averaged rows make many distinct rows; the cross-evaluation stores one
(Delta M) row per deviation that occurs, so its cost follows their number.
"""
import sys
import time

import numpy as np

from robo.blockworld.extension import SIMILAR, UNIFORM, Extension, extend_family
from robo.blockworld.families import parse_family
from robo.blockworld.realization import observe
from robo.engine import batch

RULES = (UNIFORM, SIMILAR, Extension("similar", "linf"), Extension("similar", "l1", 3))


def main(names):
    for name in names:
        family = parse_family(name)
        R = observe(family.worlds)
        policy = batch.random_optimal_policies(batch.union(R))
        for rule in RULES:
            rows = np.unique(extend_family(policy, R, rule).reshape(-1, 3), axis=0).shape[0]
            start = time.perf_counter()
            u, _ = batch.generalization_utilities(family.worlds, closed_under_symmetry=family.closed_under_symmetry,
                                                  extension=rule)
            print(f"{name:>10} {rule.label:<20} {time.perf_counter() - start:7.2f} s  {rows:6d} distinct rows  "
                  f"mean utility {u.mean():.3f}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:] or ["one-block", "two-block"])

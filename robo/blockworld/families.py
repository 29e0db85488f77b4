"""Families of worlds (Sects. 7 and 9), named as on the command line.

- ``one-block``, ``two-block``, ``three-block``: every world with exactly
  that many blocks in the 8x8 interior (64, 2016 and 41,664 worlds).
- ``random:N:K:SEED``: K worlds of N distinct random blocks each, drawn by
  ``numpy.random.default_rng(SEED)``; N, K and SEED in ASCII digits. A
  family's ``name`` is its canonical spelling (``random:02:5:7`` is
  ``random:2:5:7``).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cached_property, lru_cache
from itertools import combinations

import numpy as np

from robo.blockworld.simulator import N_CELLS, SIZE, World
from robo.blockworld.symmetry import closed_under_symmetry
from robo.errors import InputError

COMPLETE = {"one-block": 1, "two-block": 2, "three-block": 3}
FAMILY_HELP = "one-block, two-block, three-block or random:N:K:SEED"
_RANDOM = re.compile(r"random:([0-9]+):([0-9]+):([0-9]+)")


@dataclass(frozen=True)
class Family:
    """A named, finite family of worlds."""

    name: str
    worlds: tuple[World, ...]

    def __len__(self) -> int:
        return len(self.worlds)

    @cached_property
    def closed_under_symmetry(self) -> bool:
        """Whether every symmetry of the square maps the family onto itself (computed from the worlds)."""
        return closed_under_symmetry(self.worlds)


@lru_cache(maxsize=4)
def all_worlds(n_blocks: int) -> tuple[World, ...]:
    """Every world with ``n_blocks`` blocks, in lexicographic order of their cells (the last few are kept: they
    are immutable, and the three-block family alone is 41,664 worlds)."""
    # the cells come valid, distinct and in order: the worlds skip World's checks
    return tuple(World.trusted(tuple(divmod(c, SIZE) for c in cells))
                 for cells in combinations(range(N_CELLS), n_blocks))


def random_worlds(n_blocks: int, n_worlds: int, rng: np.random.Generator) -> tuple[World, ...]:
    """``n_worlds`` worlds of ``n_blocks`` distinct random blocks each, drawn by ``rng``."""
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng must be a numpy.random.Generator, such as numpy.random.default_rng(seed), got {rng!r}")
    if not 0 <= n_blocks < N_CELLS:
        raise InputError(f"a random world has 0..{N_CELLS - 1} blocks, got {n_blocks}")
    if n_worlds < 1:
        raise InputError(f"a random family needs at least one world, got {n_worlds}")
    return tuple(World(tuple(divmod(int(c), SIZE) for c in rng.choice(N_CELLS, n_blocks, replace=False)))
                 for _ in range(n_worlds))


def parse_family(spec: str) -> Family:
    """The family named by ``spec``; see the module docstring."""
    if spec in COMPLETE:
        return Family(spec, all_worlds(COMPLETE[spec]))
    if isinstance(spec, str) and spec.startswith("random:"):
        m = _RANDOM.fullmatch(spec)
        n, k, seed = (int(x) for x in m.groups()) if m else (-1, 0, 0)
        if not (0 <= n < N_CELLS and k >= 1):
            raise InputError(f"malformed family {spec!r}: write random:N:K:SEED with integers "
                             f"N in 0..{N_CELLS - 1}, K >= 1 and SEED >= 0 (ASCII digits)")
        return Family(f"random:{n}:{k}:{seed}", random_worlds(n, k, np.random.default_rng(seed)))
    raise InputError(f"unknown family {spec!r}: use {FAMILY_HELP}")

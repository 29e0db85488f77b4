"""Families of worlds (Sects. 7 and 9), named as on the command line.

- ``one-block``, ``two-block``, ``three-block``: every world with exactly
  that many blocks in the 8x8 interior (64, 2016 and 41,664 worlds).
- ``random:N:K:SEED``: K worlds of N distinct random blocks each, drawn by
  ``numpy.random.default_rng(SEED)``.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from .blockworld import N_CELLS, SIZE, World

COMPLETE = {"one-block": 1, "two-block": 2, "three-block": 3}
FAMILY_HELP = "one-block, two-block, three-block or random:N:K:SEED"


@dataclass(frozen=True)
class Family:
    """A named, finite family of worlds."""

    name: str
    worlds: tuple[World, ...]

    def __len__(self) -> int:
        return len(self.worlds)

    @property
    def closed_under_symmetry(self) -> bool:
        """Whether every symmetry of the square maps the family onto itself."""
        return self.name in COMPLETE


def all_worlds(n_blocks: int) -> tuple[World, ...]:
    """Every world with ``n_blocks`` blocks, in lexicographic order of their cells."""
    return tuple(World(tuple(divmod(c, SIZE) for c in cells))
                 for cells in combinations(range(N_CELLS), n_blocks))


def random_worlds(n_blocks: int, n_worlds: int, rng: np.random.Generator) -> tuple[World, ...]:
    """``n_worlds`` worlds of ``n_blocks`` distinct random blocks each."""
    if not 0 <= n_blocks < N_CELLS:
        raise ValueError(f"a random world has 0..{N_CELLS - 1} blocks, got {n_blocks}")
    if n_worlds < 1:
        raise ValueError(f"a random family needs at least one world, got {n_worlds}")
    return tuple(World(tuple(divmod(int(c), SIZE) for c in rng.choice(N_CELLS, n_blocks, replace=False)))
                 for _ in range(n_worlds))


def parse_family(spec: str) -> Family:
    """The family named by ``spec``; see the module docstring."""
    if spec in COMPLETE:
        return Family(spec, all_worlds(COMPLETE[spec]))
    if isinstance(spec, str) and spec.startswith("random:"):
        parts = spec.split(":")[1:]
        try:
            n, k, seed = (int(p) for p in parts)
            if len(parts) != 3 or not (0 <= n < N_CELLS and k >= 1 and seed >= 0):
                raise ValueError
        except ValueError:
            raise ValueError(f"malformed family {spec!r}: write random:N:K:SEED with integers "
                             f"N in 0..{N_CELLS - 1}, K >= 1 and SEED >= 0") from None
        return Family(spec, random_worlds(n, k, np.random.default_rng(seed)))
    raise ValueError(f"unknown family {spec!r}: use {FAMILY_HELP}")

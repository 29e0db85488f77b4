"""What a chapter notebook calls: its parameters, glued numbers, figures, tables and results.

A notebook starts with ``ch = robo.book.chapter.open("<stem>", globals())`` right
after its ``parameters`` cell. Then:

- ``ch.glue(name, value)`` glues a number for the prose (myst-nb) and records it
  in ``book/results/<stem>.json``;
- ``ch.figure(fig, name)`` writes ``book/figures/<stem>/<name>.png`` and ``.svg``
  and shows the figure with links to both;
- ``ch.table(df, name)`` writes ``book/tables/<stem>/<name>.csv`` and shows it;
- ``ch.save()`` (the last cell) writes the results file, atomically, with the parameters and how the
  chapter's cached calls went.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from robo import paths
from robo.blockworld.readings import BY_NAME, Readings
from robo.blockworld.simulator import World
from robo.book.chapters import chapter as chapter_spec


def open(stem: str, namespace: dict) -> Chapter:  # noqa: A001 - reads like the notebook line
    """The chapter ``stem`` with its parameters read from ``namespace`` and checked.

    From here on the chapter's process uses one BLAS thread: chapters solve many small systems (about
    a hundred states each), for which more threads only get in each other's way, many times over on a
    busy machine; the batched solvers hold one thread anyway (:func:`robo.engine.batch.cross_utilities`).
    """
    from threadpoolctl import threadpool_limits
    spec = chapter_spec(stem)
    missing = [p.name for p in spec.parameters if p.name not in namespace]
    if missing:
        raise ValueError(f"chapter {stem}: the parameters cell lacks {', '.join(missing)}")
    chapter = Chapter(stem, {p.name: p.check(namespace[p.name]) for p in spec.parameters})
    threadpool_limits(1)
    return chapter


def _plain(value):
    """Numbers and containers as plain Python, for JSON and for glue's text."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    return value


class Chapter:
    def __init__(self, stem: str, params: dict):
        self.stem = stem
        self.params = params
        self.results: dict = {}

    @property
    def readings(self) -> Readings:
        """The readings this chapter runs under: its reading parameters, the defaults for the rest."""
        return Readings.from_flat(**{k: v for k, v in self.params.items() if k in BY_NAME})

    @property
    def settings(self) -> dict:
        """The keyword arguments of :mod:`robo.paper.experiments`: options, reward, ties and γ."""
        return self.readings.kwargs()

    def world(self, name: str) -> World:
        """The world a cells parameter names."""
        return World.parse(self.params[name].split())

    def glue(self, name: str, value, display: bool = False) -> None:
        """Glue ``value`` under ``name`` for ``{glue:text}`` and record it as a result."""
        from IPython.display import Markdown
        from myst_nb import glue
        if name in self.results:
            raise ValueError(f"chapter {self.stem}: {name!r} is glued twice")
        value = _plain(value)
        self.results[name] = value
        # text is glued as Markdown (use {glue:md}); numbers as themselves (use {glue:text}`name:.3f`)
        glue(name, Markdown(value) if isinstance(value, str) else value, display=display)

    def glue_all(self, values: dict) -> None:
        """:meth:`glue` each item of ``values`` (a library function's results, by key)."""
        for name, value in values.items():
            self.glue(name, value)

    def note(self, key: str, text: str) -> None:
        """Explain, for the scorecard, why the result ``key`` differs from the paper."""
        self.results.setdefault("notes", {})[key] = text

    def figure(self, fig, name: str):
        """Save ``fig`` as PNG and SVG, then show it with links to both files."""
        import matplotlib.pyplot as plt
        from IPython.display import Markdown, display
        folder = paths.figures(self.stem)
        for ext in ("png", "svg"):
            paths.write_atomic(folder / f"{name}.{ext}", lambda f, ext=ext: fig.savefig(
                f, format=ext, dpi=150 if ext == "png" else None, bbox_inches="tight",
                metadata={"Date": None} if ext == "svg" else None))
        plt.close(fig)
        display(fig)
        rel = f"figures/{self.stem}/{name}"
        display(Markdown(f"Download: {{download}}`PNG <{rel}.png>` · {{download}}`SVG <{rel}.svg>`"))

    def table(self, df, name: str, index: bool = False):
        """Save ``df`` as CSV, then show it with a link to the file."""
        from IPython.display import Markdown, display
        paths.write_atomic(paths.tables(self.stem) / f"{name}.csv", df.to_csv(index=index))
        import pandas as pd
        with pd.option_context("display.max_colwidth", None):  # notes and layouts in full
            display(df)
        display(Markdown(f"Download: {{download}}`CSV <tables/{self.stem}/{name}.csv>`"))

    def _note_stand_ins(self) -> None:
        """For the scorecard: what a number resting on a lost, unreconstructed world came to here."""
        from robo.paper.published import PUBLISHED
        for p in PUBLISHED:
            value = self.results.get(p.key)
            missing = [w for w in p.needs if not self.results.get(f"{w}_reconstructed", False)]
            if p.stem == self.stem and missing and isinstance(value, (int, float)):
                self.note(p.key, f"with the world used in place of {', '.join(missing)}: {value:.3f}")

    def save(self) -> Path:
        """Write ``book/results/<stem>.json``: every glued result, the parameters, and how the chapter's calls
        of :func:`robo.engine.cache.cached` went (``cache``: hits and misses), for the build page."""
        from robo.engine import cache
        self._note_stand_ins()
        path = paths.results(self.stem)
        calls = {"hits": cache.CALLS["hits"], "misses": cache.CALLS["misses"]}
        record = {**self.results, "parameters": _plain(self.params), "cache": calls}
        paths.write_atomic(path, json.dumps(record, indent=1, sort_keys=True))
        return path

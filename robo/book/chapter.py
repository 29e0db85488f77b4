"""What a chapter notebook calls: its parameters, glued numbers, figures, tables and results.

A notebook starts with ``ch = robo.book.chapter.open("<stem>", globals())`` right
after its ``parameters`` cell. Then:

- ``ch.glue(name, value)`` glues a number for the prose (myst-nb) and records it
  in ``book/results/<stem>.json``;
- ``ch.figure(fig, name)`` writes ``book/figures/<stem>/<name>.png`` and ``.svg``
  and shows the figure with links to both;
- ``ch.show_parameters()`` says in one sentence which parameters the page ran with;
- ``ch.table(df, name, caption)`` writes ``book/tables/<stem>/<name>.csv`` (unrounded) and shows it, as
  :mod:`robo.book.tables` renders it; ``ch.download(df, name, caption)`` writes it and offers it for
  download only;
- ``ch.save()`` (the last cell) writes the results file, atomically, with the parameters and how the
  chapter's cached calls went.
"""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from robo import paths
from robo.blockworld.readings import BY_NAME, Readings
from robo.blockworld.simulator import World
from robo.book.chapters import chapter as chapter_spec
from robo.errors import InputError

DPI = 150  # the figures' PNG files, which the pages show at the figure's size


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
        raise InputError(f"chapter {stem}: the parameters cell lacks {', '.join(missing)}")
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


def _shown(value) -> str:
    """A parameter's value as the parameters sentence shows it."""
    if isinstance(value, str):
        return value or "(none)"
    return repr(value)


class Chapter:
    def __init__(self, stem: str, params: dict):
        self.stem = stem
        self.params = params
        self.results: dict = {}

    @property
    def readings(self) -> Readings:
        """The readings this chapter runs under: its reading parameters, the defaults for the rest."""
        return Readings.from_flat(**{k: v for k, v in self.params.items() if k in BY_NAME})

    def world(self, name: str) -> World:
        """The world a cells parameter names."""
        return World.parse(self.params[name].split())

    def glue(self, name: str, value, display: bool = False) -> None:
        """Glue ``value`` under ``name`` for ``{glue:text}`` and record it as a result."""
        from IPython.display import Markdown
        from myst_nb import glue
        if name in self.results:
            raise InputError(f"chapter {self.stem}: {name!r} is glued twice")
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

    def note_all(self, notes: dict) -> None:
        """:meth:`note` each item of ``notes`` (sentences by result key)."""
        for key, text in notes.items():
            self.note(key, text)

    def figure(self, fig, name: str):
        """Save ``fig`` as PNG and SVG, then show the PNG, at the figure's size, with links to both files.

        The page shows the file's PNG (drawn at :data:`DPI`) instead of drawing the figure a third time.
        """
        import matplotlib.pyplot as plt
        from IPython.display import Image, Markdown, display
        folder = paths.figures(self.stem)
        png = io.BytesIO()
        fig.savefig(png, format="png", dpi=DPI, bbox_inches="tight")
        paths.write_atomic(folder / f"{name}.png", png.getvalue())
        paths.write_atomic(folder / f"{name}.svg", lambda f: fig.savefig(
            f, format="svg", bbox_inches="tight", metadata={"Date": None}))
        plt.close(fig)
        width = int.from_bytes(png.getbuffer()[16:20], "big")  # the PNG's IHDR: its width in pixels
        display(Image(data=png.getvalue(), format="png", width=round(width * fig.dpi / DPI)))
        rel = f"figures/{self.stem}/{name}"
        display(Markdown(f"Download: {{download}}`PNG <{rel}.png>` · {{download}}`SVG <{rel}.svg>`"))

    def parameters_sentence(self) -> str:
        """The parameters this page ran with, in one Markdown sentence; those set to other than their defaults
        say so."""
        spec = chapter_spec(self.stem)
        if not spec.parameters:
            return "This page has no parameters."
        parts, changed = [], 0
        for p in spec.parameters:
            value, default = self.params[p.name], p.check(p.default)
            part = f"`{p.name}` = {_shown(value)}"
            if value != default:
                part, changed = f"**{part}** (default {_shown(default)})", changed + 1
            parts.append(part)
        listed = ", ".join(parts)
        if not changed:
            return f"This page ran with its default parameters: {listed}."
        return (f"This page ran with {listed}; the {'one' if changed == 1 else changed} in bold "
                f"{'was' if changed == 1 else 'were'} set, the others are defaults.")

    def show_parameters(self) -> None:
        """Show :meth:`parameters_sentence` (the parameters cell itself is folded)."""
        from IPython.display import Markdown, display
        display(Markdown(self.parameters_sentence()))

    def table(self, df, name: str, caption: str, *, decimals: int | None = None, index: bool = False,
              badge: str | None = None, notes: str | None = None):
        """Save ``df`` as CSV (unrounded), then show it under ``caption`` with a link to the file.

        Floats are shown at ``decimals`` places, missing values as a dash; ``index`` shows (and saves) the
        index; ``badge`` and ``notes`` name the columns shown as badges and as numbered notes
        (:func:`robo.book.tables.html`).
        """
        from IPython.display import Markdown, display

        from robo.book import tables
        key = f"{self.stem}-{name}"
        shown = tables.Shown(tables.html(df, caption, key, decimals, index, badge, notes),
                             tables.text(df, caption, decimals, index, notes))
        paths.write_atomic(paths.tables(self.stem) / f"{name}.csv", df.to_csv(index=index))
        display(shown)
        display(Markdown(f"Download: {{download}}`CSV <tables/{self.stem}/{name}.csv>`"))

    def download(self, df, name: str, caption: str, index: bool = False):
        """Save ``df`` as CSV and offer it for download, without showing it: ``caption`` says what it is."""
        from IPython.display import Markdown, display
        if not isinstance(caption, str) or not caption.strip():
            raise InputError("a table needs a caption that says what it is")
        paths.write_atomic(paths.tables(self.stem) / f"{name}.csv", df.to_csv(index=index))
        rows = f"{len(df):,} row{'s' if len(df) != 1 else ''}"
        display(Markdown(f"{caption}, {rows}: {{download}}`CSV <tables/{self.stem}/{name}.csv>`"))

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

"""Where things live: every path of the project, defined once.

The project root is the nearest folder, from the working directory up, that
holds ``_toc.yml``; ``ROBO_ROOT`` overrides it. Outside a checkout the working
directory stands in for it.
"""
from __future__ import annotations

import os
from pathlib import Path


def root() -> Path:
    if os.environ.get("ROBO_ROOT"):
        return Path(os.environ["ROBO_ROOT"]).resolve()
    here = Path.cwd().resolve()
    for folder in (here, *here.parents):
        if (folder / "_toc.yml").exists():
            return folder
    return here


def notebooks() -> Path:
    return root() / "notebooks"


def book() -> Path:
    return root() / "book"


def results(stem: str | None = None) -> Path:
    folder = book() / "results"
    return folder if stem is None else folder / f"{stem}.json"


def figures(stem: str) -> Path:
    return book() / "figures" / stem


def tables(stem: str) -> Path:
    return book() / "tables" / stem


def cache() -> Path:
    return Path(os.environ["ROBO_CACHE"]).resolve() if os.environ.get("ROBO_CACHE") else root() / ".cache" / "robo"


def html() -> Path:
    return root() / "_build" / "html"

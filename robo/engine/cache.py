"""An on-disk cache for expensive results, keyed by the call and by the code it runs.

A result is stored under :func:`paths.cache` by a hash of the function's name, its arguments and
:func:`code_hash` of the function's module: the syntax trees of that module and of every module of robo it
imports, transitively (:func:`closure`, from grimp's import graph), the package data those modules name, and
the versions of numpy, scipy, numba and llvmlite (:func:`versions`). So an edit of a docstring, a comment or
the layout keeps a cached result, and so does any edit of a module it does not import (a new function in
:mod:`robo.beyond.learning` keeps :func:`robo.paper.experiments.rank`'s results; the sentences about results,
:mod:`robo.book.prose`, are imported by no computation); an edit of its code, of a data file it reads, or a new
numeric library, recomputes it. A corrupt or truncated entry is reported in one warning line and recomputed.
"""
from __future__ import annotations

import ast
import dataclasses
import hashlib
import json
import logging
import pickle
from collections import Counter
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version

import numpy as np
import pandas as pd

from robo import paths

log = logging.getLogger("robo")

# How this process's calls of `cached` went: "hits" loaded from the cache, "misses" computed (a chapter records it).
CALLS: Counter = Counter()

# The subpackages whose code decides a number (not the book glue, the CLI or paths): the code hash of the whole
# library, for keys that cover everything (CI's cache of results, the Dask workers' agreement with the driver).
NUMERIC = ("formalism", "blockworld", "engine", "paper", "beyond")
# The libraries whose versions can change a number: the arithmetic, and the compiler of the kernel.
LIBRARIES = ("numpy", "scipy", "numba", "llvmlite")


def code_digest(source: str) -> str:
    """A hash of Python source by its syntax tree: comments, docstrings and layout do not count."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body
                and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return hashlib.sha256(ast.dump(tree).encode()).hexdigest()


def versions() -> dict:
    """The installed versions of :data:`LIBRARIES`, read from their metadata (nothing is imported)."""
    def of(name):
        try:
            return version(name)
        except PackageNotFoundError:
            return "not installed"
    return {name: of(name) for name in LIBRARIES}


@lru_cache(maxsize=1)
def _graph():
    """robo's import graph (grimp, which import-linter uses too): every import statement, in functions too."""
    import grimp
    return grimp.build_graph("robo", cache_dir=None)


def closure(module: str) -> tuple[str, ...]:
    """The modules of robo that importing ``module`` runs: itself, every module of robo it imports, transitively,
    and the packages that hold them (whose ``__init__`` runs first). Sorted; empty for a module outside robo."""
    graph, seen, todo = _graph(), set(), [module]
    while todo:
        m = todo.pop()
        if m in seen or m not in graph.modules:
            continue
        seen.add(m)
        todo.extend(graph.find_modules_directly_imported_by(m))
        todo.append(m.rpartition(".")[0])
    return tuple(sorted(seen))


def _source(module: str):
    """The file of a module of robo, under :func:`paths.package`."""
    parts = module.split(".")[1:]
    folder = paths.package().joinpath(*parts)
    return folder / "__init__.py" if folder.is_dir() else folder.with_suffix(".py")


def data_files(modules) -> list[str]:
    """The package data the modules name: a string constant that is the name of a file of ``robo/data``, or the
    argument of a call ``data("NAME")`` (:func:`robo.paths.data`), whether or not that file exists yet."""
    stored = {p.name for p in (paths.package() / "data").glob("*")}
    return sorted(set().union(*(_read(_source(m))[1] for m in modules)) & stored
                  | set().union(*(_read(_source(m))[2] for m in modules)))


def _read(path) -> tuple[str, frozenset, frozenset]:
    """A module's :func:`code_digest`, its string constants and the names it passes to ``data(...)``; each file is
    parsed once per process and content."""
    return _parse(path.read_text())


@lru_cache(maxsize=256)
def _parse(source: str) -> tuple[str, frozenset, frozenset]:
    constants, called = set(), set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and len(node.value) < 256:
            constants.add(node.value)
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None)) == "data"
              and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            called.add(node.args[0].value)
    return code_digest(source), frozenset(constants), frozenset(called)


def numeric_modules() -> list[str]:
    """Every module of :data:`NUMERIC`, by name, sorted."""
    package = paths.package()
    return sorted(".".join(("robo", *p.relative_to(package).with_suffix("").parts)).removesuffix(".__init__")
                  for sub in NUMERIC for p in (package / sub).rglob("*.py"))


def parse_modules() -> None:
    """Parse every module of :data:`NUMERIC` now (:func:`_read` keeps each by its content): a process forked
    after this keys its results without parsing them again."""
    for m in numeric_modules():
        _read(_source(m))


@lru_cache(maxsize=64)
def code_hash(module: str | None = None, data: bool = True) -> str:
    """The code a result depends on, hashed: :func:`code_digest` of ``module``'s :func:`closure`, the bytes of the
    package data it names (:func:`data_files`) and the :func:`versions` of the numeric libraries.

    ``module=None`` (or a module outside robo) takes every module of :data:`NUMERIC` and all the package data:
    the whole library. ``data=False`` leaves the package data out, for work that reads none of it and whose
    results are written there (the search for the lost figures): regenerating the record must not orphan the
    chunks it was made of.
    """
    package = paths.package()
    modules = closure(module) if module is not None else ()
    if not modules:
        modules = numeric_modules()
        names = sorted(p.name for p in (package / "data").glob("*"))
    else:
        names = data_files(modules)
    digest = hashlib.sha256()
    for m in modules:
        path = _source(m)
        digest.update(f"{path.relative_to(package).as_posix()}:{_read(path)[0]};".encode())
    for name in names if data else ():
        path = package / "data" / name
        digest.update(name.encode() + b":" + (hashlib.sha256(path.read_bytes()).digest() if path.exists()
                                               else b"absent"))
    digest.update(json.dumps(versions(), sort_keys=True).encode())
    return digest.hexdigest()


def _canonical(value):
    from robo.blockworld.families import Family
    if isinstance(value, Family):  # its spec and its worlds: a hand-made family may reuse a name
        cells = json.dumps([w.blocks for w in value.worlds])
        return {"__family__": value.name, "worlds": hashlib.sha256(cells.encode()).hexdigest()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"__type__": type(value).__name__,
                **{f.name: _canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}}
    if isinstance(value, pd.DataFrame):
        return {"__frame__": hashlib.sha256(value.to_csv().encode()).hexdigest()}
    if isinstance(value, np.ndarray):
        return {"__array__": hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest(),
                "shape": value.shape, "dtype": str(value.dtype)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"cannot key the cache on a {type(value).__name__}")


def key(fn, kwargs: dict) -> str:
    """The cache key of ``fn(**kwargs)`` under the current code: its name, its arguments and the
    :func:`code_hash` of its module."""
    text = json.dumps({"fn": f"{fn.__module__}.{fn.__qualname__}", "kwargs": _canonical(kwargs),
                       "code": code_hash(fn.__module__)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def entry(fn, kwargs: dict):
    """Where ``fn(**kwargs)`` is cached."""
    return paths.cache() / f"{fn.__name__}-{key(fn, kwargs)}.pickle"


def cached(fn, **kwargs):
    """``fn(**kwargs)``, loaded from the cache when an identical call was stored. Each call is counted in
    :data:`CALLS`, as a hit or a miss."""
    path = entry(fn, kwargs)
    if path.exists():
        try:
            with open(path, "rb") as f:
                value = pickle.load(f)
            CALLS["hits"] += 1
            return value
        except Exception as e:  # truncated or corrupt: any unpickling error  # noqa: BLE001
            log.warning("robo: warning: cache entry %s is unreadable (%s: %s); recomputing it",
                        path.name, type(e).__name__, " ".join(str(e).split()) or "no detail")
    CALLS["misses"] += 1
    value = fn(**kwargs)
    paths.write_atomic(path, lambda f: pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL))
    return value

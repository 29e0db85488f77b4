"""An on-disk cache for expensive results, keyed by the call and by the library's code.

A result is stored under :func:`paths.cache` by a hash of the function's name,
its arguments and :func:`code_hash`, so changing either recomputes it. The
code hash covers the syntax trees of the modules that decide a number, so an
edit of a docstring, a comment or the layout keeps the cached results; an edit
of the code, or of the package data, does not. A corrupt or truncated entry is
reported in one warning line and recomputed.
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

import numpy as np
import pandas as pd

from robo import paths

log = logging.getLogger("robo")

# How this process's calls of `cached` went: "hits" loaded from the cache, "misses" computed (a chapter records it).
CALLS: Counter = Counter()

# The subpackages whose code decides a number (not the book glue, the CLI or paths), and the package data.
NUMERIC = ("formalism", "blockworld", "engine", "paper", "beyond")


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


@lru_cache(maxsize=2)
def code_hash(data: bool = True) -> str:
    """The one code hash: :func:`code_digest` of every module of :data:`NUMERIC`, and the package data's bytes.

    ``data=False`` leaves the package data out, for work that reads none of it and whose results are written
    there (the search for the lost figures): regenerating the record must not orphan the chunks it was made of.
    """
    package = paths.package()
    digest = hashlib.sha256()
    for path in sorted(p for sub in NUMERIC for p in (package / sub).rglob("*.py")):
        digest.update(f"{path.relative_to(package).as_posix()}:{code_digest(path.read_text())};".encode())
    for path in sorted((package / "data").glob("*")) if data else ():
        digest.update(path.name.encode() + b":" + hashlib.sha256(path.read_bytes()).digest())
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
    """The cache key of ``fn(**kwargs)`` under the current code."""
    text = json.dumps({"fn": f"{fn.__module__}.{fn.__qualname__}", "kwargs": _canonical(kwargs),
                       "code": code_hash()}, sort_keys=True)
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

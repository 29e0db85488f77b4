"""An on-disk cache for expensive results, keyed by the call and by the library's code.

A result is stored under a hash of the function's name, its arguments and the
source of every module and data file of the ``robo`` package, so changing either
one recomputes it. Files are written atomically (temporary file, then rename).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pickle
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from . import paths


@lru_cache(maxsize=1)
def code_version() -> str:
    """SHA-256 of the source of every module and data file of the package."""
    digest = hashlib.sha256()
    package = Path(__file__).parent
    for path in sorted([*package.rglob("*.py"), *package.glob("data/*")]):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _canonical(value):
    from .families import Family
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
                       "code": code_version()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def cached(fn, **kwargs):
    """``fn(**kwargs)``, loaded from the cache when an identical call was stored."""
    path = paths.cache() / f"{fn.__name__}-{key(fn, kwargs)}.pickle"
    if path.exists():
        with open(path, "rb") as f:
            return pickle.load(f)
    value = fn(**kwargs)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path.parent, delete=False, suffix=".tmp") as f:
        pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(f.name, path)
    return value

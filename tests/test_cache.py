"""The disk cache: same call, same result without recomputing; a change of arguments or code recomputes."""
import robo.cache as cache
from robo.blockworld import SimulatorOptions
from robo.families import parse_family

calls = []


def slow_square(x, options=SimulatorOptions()):
    calls.append(x)
    return x * x


def test_cached_results_are_reused_and_keyed_by_arguments(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBO_CACHE", str(tmp_path))
    calls.clear()
    assert cache.cached(slow_square, x=3) == 9
    assert cache.cached(slow_square, x=3) == 9
    assert calls == [3]
    assert cache.cached(slow_square, x=4) == 16
    assert cache.cached(slow_square, x=3, options=SimulatorOptions(lateral="sidestep")) == 9
    assert calls == [3, 4, 3]


def test_a_change_of_code_changes_the_key(monkeypatch):
    before = cache.key(slow_square, {"x": 1})
    monkeypatch.setattr(cache, "code_version", lambda: "another version of the library")
    assert cache.key(slow_square, {"x": 1}) != before


def test_families_are_keyed_by_name():
    assert cache.key(slow_square, {"x": parse_family("random:2:3:1")}) != cache.key(slow_square, {"x": parse_family("random:2:3:2")})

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


def test_a_hand_made_family_with_a_known_name_has_its_own_key():
    from robo.families import Family
    one_block = parse_family("one-block")
    subset = Family("one-block", one_block.worlds[:10])
    assert cache.key(slow_square, {"x": subset}) != cache.key(slow_square, {"x": one_block})
    assert cache.key(slow_square, {"x": Family("one-block", one_block.worlds)}) == cache.key(slow_square, {"x": one_block})


def test_the_package_data_is_part_of_the_code_version():
    from pathlib import Path
    data = sorted((Path(cache.__file__).parent / "data").glob("*.json"))
    assert data, "robo/data holds the stored reconstructions"
    cache.code_version.cache_clear()
    before = cache.code_version()
    original = data[0].read_bytes()
    try:
        data[0].write_bytes(original + b" ")
        cache.code_version.cache_clear()
        assert cache.code_version() != before
    finally:
        data[0].write_bytes(original)
        cache.code_version.cache_clear()

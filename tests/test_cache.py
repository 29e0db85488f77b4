"""The disk cache: same call, same result without recomputing; a change of arguments or code recomputes."""
import shutil

import pytest

import robo.engine.cache as cache
from robo import paths
from robo.blockworld.families import parse_family
from robo.blockworld.simulator import SimulatorOptions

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
    monkeypatch.setattr(cache, "code_hash", lambda: "another version of the library")
    assert cache.key(slow_square, {"x": 1}) != before


def test_families_are_keyed_by_name():
    one, other = parse_family("random:2:3:1"), parse_family("random:2:3:2")
    assert cache.key(slow_square, {"x": one}) != cache.key(slow_square, {"x": other})


def test_a_hand_made_family_with_a_known_name_has_its_own_key():
    from robo.blockworld.families import Family
    one_block = parse_family("one-block")
    subset = Family("one-block", one_block.worlds[:10])
    assert cache.key(slow_square, {"x": subset}) != cache.key(slow_square, {"x": one_block})
    same = Family("one-block", one_block.worlds)
    assert cache.key(slow_square, {"x": same}) == cache.key(slow_square, {"x": one_block})


def test_the_code_hash_covers_code_and_data_but_not_docstrings_comments_or_the_book(tmp_path, monkeypatch):
    package = tmp_path / "robo"
    shutil.copytree(paths.package(), package, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(paths, "package", lambda: package)

    def hash_now():
        cache.code_hash.cache_clear()
        return cache.code_hash()

    try:
        before = hash_now()
        mdp = package / "formalism" / "mdp.py"
        text = mdp.read_text()
        edited = text.replace('"""Return ``gamma`` as a float', '"""Give ``gamma`` back as a float')
        mdp.write_text(edited + "\n# a comment\n")
        assert hash_now() == before, "a docstring or a comment keeps the caches"
        (package / "book" / "prose.py").write_text((package / "book" / "prose.py").read_text() + "\nX = 1\n")
        assert hash_now() == before, "the book glue decides no cached number"
        mdp.write_text(text.replace("ACCURACY = 1e-6", "ACCURACY = 1e-7"))
        assert hash_now() != before
        mdp.write_text(text)
        data = sorted((package / "data").glob("*.json"))[0]
        data.write_bytes(data.read_bytes() + b" ")
        assert hash_now() != before
    finally:
        cache.code_hash.cache_clear()


def test_code_digest_ignores_comments_and_docstrings_but_not_code():
    source = 'def f(x):\n    """Twice x."""\n    return 2 * x  # doubled\n'
    same = '# a module\ndef f(x):\n    """Double it."""\n\n    return 2 * x\n'
    assert cache.code_digest(source) == cache.code_digest(same)
    assert cache.code_digest(source) != cache.code_digest(source.replace("2 * x", "3 * x"))
    assert cache.code_digest(source) != cache.code_digest('def f(x):\n    return 2 * x\n"""a string"""\n')


@pytest.mark.parametrize("damage", [lambda b: b[:len(b) // 2], lambda b: b"garbage" + b[3:]],
                         ids=["truncated", "corrupt"])
def test_an_unreadable_entry_is_reported_in_one_line_and_recomputed(tmp_path, monkeypatch, caplog, damage):
    monkeypatch.setenv("ROBO_CACHE", str(tmp_path))
    calls.clear()
    assert cache.cached(slow_square, x=5) == 25
    entry = cache.entry(slow_square, {"x": 5})
    entry.write_bytes(damage(entry.read_bytes()))
    with caplog.at_level("WARNING", logger="robo"):
        assert cache.cached(slow_square, x=5) == 25
    (warning,) = [r.getMessage() for r in caplog.records]
    assert "unreadable" in warning and "recomputing it" in warning and "\n" not in warning
    assert cache.cached(slow_square, x=5) == 25 and calls == [5, 5], "recomputed once, then stored whole"


def test_there_is_one_cache_root(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBO_CACHE", str(tmp_path))
    assert paths.cache() == tmp_path and paths.runs() == tmp_path / "runs"
    monkeypatch.delenv("ROBO_CACHE")
    monkeypatch.setenv("ROBO_ROOT", str(tmp_path / "project"))
    assert paths.cache() == (tmp_path / "project" / ".cache" / "robo").resolve()


def test_each_call_is_counted_as_a_hit_or_a_miss(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBO_CACHE", str(tmp_path))
    monkeypatch.setattr(cache, "CALLS", cache.Counter())
    cache.cached(slow_square, x=6)
    cache.cached(slow_square, x=6)
    cache.cached(slow_square, x=7)
    assert cache.CALLS == {"hits": 1, "misses": 2}
    entry = cache.entry(slow_square, {"x": 6})
    entry.write_bytes(b"garbage")
    cache.cached(slow_square, x=6)  # unreadable: computed again, so a miss
    assert cache.CALLS == {"hits": 1, "misses": 3}

"""`make test` builds each costly session fixture once: the tests of a grouped fixture share one pytest-xdist
worker (conftest.GROUPS), and the small book is built once for every worker (conftest.shared)."""
import multiprocessing
import os
import re
import subprocess
import sys
import time

import pytest

CONFTEST = '''
import os, pytest
import conftest_of_robo as robo

GROUPS = {"costly": "costly"}
pytest_collection_modifyitems = robo.pytest_collection_modifyitems

@pytest.fixture(scope="session")
def costly():
    return os.environ["PYTEST_XDIST_WORKER"]
'''
TESTS = '''
import os, time, pytest

@pytest.mark.parametrize("i", range(6))
def test_argument(costly, i):
    with open("workers.txt", "a") as f:
        f.write(costly + "\\n")

@pytest.mark.parametrize("i", range(6))
def test_asked_by_name(request, i):
    with open("workers.txt", "a") as f:
        f.write(request.getfixturevalue("costly") + "\\n")

@pytest.mark.parametrize("i", range(12))
def test_other(i):
    time.sleep(0.05)
'''


def test_the_tests_of_a_grouped_fixture_run_on_one_worker(tmp_path):
    from conftest import REPO
    source = (REPO / "tests" / "conftest.py").read_text()
    groups = re.compile(r"^GROUPS = \{[^}]*\}", re.M)
    assert len(groups.findall(source)) == 1, "conftest.py declares its groups on one line"
    (tmp_path / "conftest_of_robo.py").write_text(groups.sub('GROUPS = {"costly": "costly"}', source))
    (tmp_path / "conftest.py").write_text(CONFTEST)
    (tmp_path / "test_it.py").write_text(TESTS)
    done = subprocess.run([sys.executable, "-m", "pytest", "-n", "2", "--dist", "loadgroup", "-q", "-p",
                           "no:cacheprovider", str(tmp_path / "test_it.py")], cwd=tmp_path, capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stdout[-2000:]
    used = (tmp_path / "workers.txt").read_text().split()
    assert len(used) == 12 and len(set(used)) == 1, f"the fixture's tests ran on {sorted(set(used))}"


@pytest.mark.parametrize("error", [None, "the build failed"])
def test_two_workers_asking_for_the_small_book_at_once_share_one_build_and_its_failure(tmp_path, error):
    import conftest
    log = tmp_path / "builds.txt"

    class Factory:  # a worker's tmp_path_factory: its own folder below the run's
        def __init__(self, worker):
            self.worker = worker

        def getbasetemp(self):
            return (tmp_path / f"popen-{self.worker}").resolve()

    def build(folder):
        time.sleep(0.5)  # the other worker asks meanwhile
        with open(log, "a") as f:
            f.write(os.environ["PYTEST_XDIST_WORKER"] + "\n")
        (folder / "built").write_text("yes")
        return error

    def ask(worker):
        os.environ["PYTEST_XDIST_WORKER"] = worker
        factory = Factory(worker)
        factory.getbasetemp().mkdir()
        try:
            folder = conftest.shared(factory, "small_book", build)
        except AssertionError as e:
            os._exit(3 if str(e).startswith(str(error)) else 4)
        os._exit(0 if (folder / "built").read_text() == "yes" else 5)

    workers = [multiprocessing.get_context("fork").Process(target=ask, args=(w,)) for w in ("gw0", "gw1")]
    for w in workers:
        w.start()
    for w in workers:
        w.join(60)
    assert [w.exitcode for w in workers] == ([0, 0] if error is None else [3, 3])
    assert len(log.read_text().split()) == 1, "built once"


class Item:
    """What the ordering reads of a test: its name, fixtures, file, marks and node id."""

    def __init__(self, name, fixtures, long=False, group=None):
        import conftest
        self.name, self.nodeid, self.fixturenames, self.fspath = name, name, fixtures, conftest.__file__
        self.marks = {"long": pytest.mark.long if long else None,
                      "xdist_group": pytest.mark.xdist_group(group) if group else None}

    def add_marker(self, marker):
        pass

    def get_closest_marker(self, name):
        return self.marks.get(name)


def test_the_first_test_of_the_small_book_comes_first_and_the_others_last():
    import conftest

    items = [Item("a", ()), Item("b", ("small_book",)), Item("c", ()), Item("d", ("small_book",)), Item("e", ()),
             Item("f", ("small_book",), long=True), Item("g", ("small_book",))]
    conftest.pytest_collection_modifyitems(None, items)
    assert [i.name for i in items] == ["b", "a", "c", "e", "f", "d", "g"]


def test_the_long_readers_come_longest_unit_first_as_the_last_run_timed_them():
    import conftest

    timed = {"f": 5.0, "h": 8.0, "i": 3.0, "j": 4.0}

    class Config:
        class cache:  # pytest's cache, as the last run left it
            get = staticmethod(lambda key, default: timed if key == conftest.DURATIONS else default)

    items = [Item("b", ("small_book",)), Item("a", ()), Item("f", ("small_book",), long=True),
             Item("g", ("small_book",)), Item("h", ("small_book",), long=True),
             Item("i", ("small_book",), long=True, group="prints"),
             Item("j", ("small_book",), long=True, group="prints"),
             Item("k", ("small_book",), long=True)]
    conftest.pytest_collection_modifyitems(Config, items)
    # a group counts as one: i and j (7 s) before f (5 s); k was never timed, so it comes first
    assert [i.name for i in items] == ["b", "a", "k", "h", "i", "j", "f", "g"]


def test_the_shortest_tests_that_read_no_shared_fixture_come_last_as_many_as_fill_the_budget(monkeypatch):
    import conftest

    timed = {"a": 0.5, "c": 0.2, "d": 9.0, "e": 0.1, "f": 0.3, "x": 0.4, "y": 0.1}

    class Config:
        class cache:
            get = staticmethod(lambda key, default: timed if key == conftest.DURATIONS else default)

    monkeypatch.setattr(conftest, "FILLER_SECONDS", 0.7)
    items = [Item("a", ()), Item("b", ("small_book",)), Item("c", ()), Item("d", ("small_book",), long=True),
             Item("e", ()), Item("f", ()), Item("g", ()), Item("x", (), group="pair"), Item("y", (), group="pair")]
    conftest.pytest_collection_modifyitems(Config, items)
    # e, c and f (0.6 s) fit in 0.7 s, a no more; g was never timed; x and y run as one unit, where they were
    assert [i.name for i in items] == ["b", "a", "g", "x", "y", "d", "c", "e", "f"]

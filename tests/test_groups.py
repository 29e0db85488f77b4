"""`make test` builds each costly session fixture once: its tests share one pytest-xdist worker (conftest.GROUPS)."""
import subprocess
import sys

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
import pytest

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
    pass
'''


def test_the_tests_of_a_costly_fixture_run_on_one_worker(tmp_path):
    from conftest import REPO
    (tmp_path / "conftest_of_robo.py").write_text((REPO / "tests" / "conftest.py").read_text().replace(
        'GROUPS = {"small_book": "small_book", "two_block_ranking": "two-block"}', 'GROUPS = {"costly": "costly"}'))
    (tmp_path / "conftest.py").write_text(CONFTEST)
    (tmp_path / "test_it.py").write_text(TESTS)
    done = subprocess.run([sys.executable, "-m", "pytest", "-n", "2", "--dist", "loadgroup", "-q", "-p",
                           "no:cacheprovider", str(tmp_path / "test_it.py")], cwd=tmp_path, capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stdout[-2000:]
    used = (tmp_path / "workers.txt").read_text().split()
    assert len(used) == 12 and len(set(used)) == 1, f"the fixture's tests ran on {sorted(set(used))}"

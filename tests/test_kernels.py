"""The chapters' kernels forked from one server (robo.book.kernels) behave as kernels started anew."""
import os
import shutil
import signal
import subprocess
from types import SimpleNamespace

import nbformat
import pytest

from robo.book import kernels

pytestmark = [pytest.mark.skipif(not kernels.available(), reason="kernels are forked only where os.pidfd_open is"),
              pytest.mark.xdist_group("kernels")]  # one worker runs the notebooks of `served` once, for its tests

CELLS = [
    "import os, sys\nprint(os.getcwd())\nprint(os.environ.get('ROBO_KERNEL_TEST'))\nprint(sys.path)",
    "print(type(get_ipython()).__name__, sys.stdin.read())",
    "import matplotlib.pyplot as plt\nplt.plot([1, 2])\nplt.show()",
    "import numpy\nprint(numpy.random.random())",
    "print(os.getpid(), os.getppid(), os.getpgid(0) == os.getpid())",
]


def notebook(path, cells=CELLS):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(source) for source in cells]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, path)
    return path


def run(source, out, cwd, **kwargs):
    import papermill
    papermill.execute_notebook(str(source), str(out), cwd=str(cwd), kernel_name="python3", progress_bar=False,
                               **kwargs)
    cells = nbformat.read(out, as_version=4).cells
    return [("".join(o.get("text", "") for o in c.outputs), sorted(k for o in c.outputs for k in o.get("data", {})))
            for c in cells]


def test_imported_by_lists_the_top_level_imports_of_the_code_cells_once(tmp_path):
    path = notebook(tmp_path / "a.ipynb", ["import numpy as np, json\nfrom robo.book import plots, prose",
                                           "if False:\n    import tomllib\nimport numpy", "x = ("])
    assert kernels.imported_by([path]) == ["numpy", "json", "robo.book", "robo.book.plots", "robo.book.prose"]
    assert kernels.preload(["json", "robo.book.plots", "no_such_module", "robo.book.no_such_name"]) == [
        "json", "robo.book.plots"]


# A chapter's work in small: a glued number, a table, a figure and a cached result of the compiled kernel; and an
# exit handler, which leaves a file as the kernel ends
CHAPTER = [
    "import atexit, os, sys\nbefore = set(sys.modules)\n"
    "atexit.register(lambda: open(os.environ['ROBO_ROOT'] + '.ended', 'w').close())",
    "import matplotlib.pyplot as plt\nimport pandas as pd\nfrom robo.book.chapter import Chapter\n"
    "from robo.blockworld.families import parse_family\nfrom robo.engine.cache import cached\n"
    "from robo.paper import experiments",
    "ch = Chapter('formalism', {})\nch.glue('n', 1)\nch.table(pd.DataFrame({'a': [1.5]}), 't', 'A table')\n"
    "ch.figure(plt.figure(), 'f')\ncached(experiments.rank, family=parse_family('one-block'))",
    "print(' '.join(sorted(set(sys.modules) - before)))",
]
VALUE = "set after the server started"


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """The notebooks run in a new kernel, then in kernels forked from one server, which is then ended: what each
    printed, and what became of the server and of a process it forked and left running."""
    import papermill
    tmp = tmp_path_factory.mktemp("kernels")
    source, failing = notebook(tmp / "in.ipynb"), notebook(tmp / "fails.ipynb", ["import no_such_module"])
    chapter = notebook(tmp / "chapter.ipynb", CHAPTER)
    work = tmp / "work"
    work.mkdir()
    out = SimpleNamespace(tmp=tmp, work=work)
    with pytest.MonkeyPatch.context() as env:
        env.setenv("ROBO_KERNEL_TEST", VALUE)
        out.fresh = run(source, tmp / "fresh.ipynb", work)
        env.delenv("ROBO_KERNEL_TEST")
        for name in ("ROBO_ROOT", "ROBO_CACHE"):
            env.setenv(name, str(tmp / name))
        with kernels.server([source, chapter]) as address:
            env.setenv("ROBO_KERNEL_TEST", VALUE)
            manager = kernels.manager(address)
            out.first = run(source, tmp / "first.ipynb", work, kernel_manager_class=manager)
            out.second = run(source, tmp / "second.ipynb", work, kernel_manager_class=manager)
            with pytest.raises(papermill.PapermillExecutionError) as out.error:
                run(failing, tmp / "failed.ipynb", work, kernel_manager_class=manager)
            out.chapter = run(chapter, tmp / "chapter-out.ipynb", work, kernel_manager_class=manager)
            # another command line is run as it is (exec), in a session of its own; left running, it has no parent
            # poller of its own, as a kernel has: only the server can end it
            left = kernels.Forked(kernels.fork(address, [shutil.which("sleep"), "60"], dict(os.environ), str(work)))
            out.left_running = left.poll() is None
    out.left_status = left.wait(timeout=10)
    out.address = address
    return out


def test_a_forked_kernel_runs_a_notebook_as_a_new_one_does_each_in_a_process_of_its_own(served):
    first, second, fresh = served.first, served.second, served.fresh
    assert first[0] == fresh[0]  # the same working folder, environment and module path
    assert first[0][0].startswith(f"{served.work}\n{VALUE}\n[")
    assert first[1] == fresh[1] == ("ZMQInteractiveShell \n", [])  # standard input is empty, as Jupyter leaves it
    assert first[2][1] == fresh[2][1] == ["image/png", "text/plain"]  # the inline backend draws the figure
    assert first[3] != second[3], "each kernel seeds numpy's global generator afresh"
    pids = [cells[4][0].split() for cells in (first, second)]
    assert pids[0][0] != pids[1][0] and pids[0][1] == pids[1][1] != str(os.getpid()), "forked from one server"
    assert pids[0][2] == "True", "in a session of its own, as Jupyter starts a kernel"
    assert served.error.value.ename == "ModuleNotFoundError"  # a failing cell fails as in a new kernel
    assert served.left_running
    assert served.left_status == 0, "a process the server forked, left running, is ended with it"
    with pytest.raises(OSError):  # nothing listens there any more
        kernels.fork(served.address, ["x"], {}, str(served.tmp))


def test_a_forked_kernel_finds_loaded_what_a_chapter_uses(served):
    # the kernel's own: the inline backend, which needs the kernel's shell, and PIL's plugins, as a PNG is written
    own = ("matplotlib_inline", "IPython.core.pylabtools", "PIL.")
    new = [m for m in served.chapter[-1][0].split() if not m.startswith(own)]
    assert new == [], "the server imports what the glue imports, and loads the compiled kernel, before it forks"


def test_a_forked_kernel_runs_its_exit_handlers_as_it_ends(served):
    assert (served.tmp / "ROBO_ROOT.ended").exists()


def seconds_to_end(path):
    """From the end of a notebook's last cell to the end of its run, when its kernel has ended."""
    from datetime import datetime
    nb = nbformat.read(path, as_version=4)
    ends = [c.metadata.get("papermill", {}).get("end_time") for c in nb.cells]
    ends = [datetime.fromisoformat(end) for end in ends if end]
    return (datetime.fromisoformat(nb.metadata.papermill.end_time) - max(ends)).total_seconds()


def test_a_forked_kernel_ends_when_asked_not_when_jupyter_gives_up_on_it(served):
    # a kernel that has not ended 2.5 s after the shutdown request is ended with SIGTERM: before its control thread
    # was waited for while IOPub still ran, this failed in 6 of 12 runs here
    names = ["first.ipynb", "second.ipynb", "failed.ipynb", "chapter-out.ipynb"]
    assert max(seconds_to_end(served.tmp / name) for name in names) < 2.0


def test_forked_stands_for_a_popen_of_another_process():
    proc = subprocess.Popen(["sleep", "30"])
    kernel = kernels.Forked(proc.pid)
    assert kernel.poll() is None
    with pytest.raises(subprocess.TimeoutExpired):
        kernel.wait(timeout=0.05)
    kernel.send_signal(signal.SIGTERM)
    assert kernel.wait(timeout=10) == 0 and kernel.poll() == 0
    kernel.kill()  # ended: nothing is sent
    assert proc.wait() == -signal.SIGTERM

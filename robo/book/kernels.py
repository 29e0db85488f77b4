"""The chapters' kernels, forked from one server that has imported what the chapters import.

A new Python kernel spends about two seconds of CPU before a chapter's first line runs: it starts Python, then
imports IPython, the kernel, numpy, pandas, matplotlib and robo. ``robo reproduce`` instead starts one server
(:func:`serve`) that imports, once, the kernel and every module the chapters import, and does what each chapter's
first expensive result would (:func:`warm`); each chapter's kernel is then a process forked from that server,
given the command line, the environment and the working folder that Jupyter would have given a new one. Each
kernel is still a process of its own, started before any chapter ran in it, so no chapter sees another's state.

Forking needs ``os.fork`` and Linux's ``os.pidfd_open`` (to wait for a process that is not one's child); without
them, or with ``robo reproduce --fresh-kernels``, each kernel starts as Jupyter starts it.
"""
from __future__ import annotations

import ast
import contextlib
import gc
import importlib
import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

INLINE = "module://matplotlib_inline.backend_inline"  # what ipykernel sets, unless MPLBACKEND says otherwise
# What every kernel imports besides its cells' imports: as it starts (the kernel, its debugger and IPython's
# extensions), and as the book's glue runs (its tables, glued values, figures, CSV files and the cache's keys).
# Not the inline backend: imported before the kernel's shell exists, it would not show the figures.
KERNEL = ("ipykernel.kernelapp", "ipykernel.ipkernel", "ipykernel.debugger", "IPython.core.debugger",
          "IPython.extensions.storemagic", "IPython.core.completerlib", "robo.book.tables", "myst_nb.ext.glue",
          "matplotlib.backends.backend_svg", "pandas.io.formats.csvs", "pandas.io.formats.html",
          "pandas.io.formats.string", "grimp")


def available() -> bool:
    """Whether kernels can be forked here."""
    return hasattr(os, "fork") and hasattr(os, "pidfd_open")


def imported_by(notebooks) -> list[str]:
    """The modules the code cells of ``notebooks`` import at their top level, in order, each once: for
    ``from a import b``, ``a.b`` too (which may be a name rather than a module)."""
    import nbformat
    names = []
    for path in notebooks:
        for cell in nbformat.read(path, as_version=4).cells:
            if cell.cell_type != "code":
                continue
            try:
                tree = ast.parse(cell.source)
            except SyntaxError:
                continue
            for node in tree.body:
                if isinstance(node, ast.Import):
                    names += [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                    names += [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
    return list(dict.fromkeys(names))


def preload(modules) -> list[str]:
    """Import each of ``modules`` that imports (a chapter that needs one that does not says so itself)."""
    loaded = []
    for name in modules:
        try:
            importlib.import_module(name)
            loaded.append(name)
        except Exception:  # noqa: BLE001 - a name that is no module, or one that fails: the kernel will tell
            pass
    return loaded


def serve(listener: socket.socket, notebooks: list[str]) -> int:
    """The fork server: import the kernel and what ``notebooks`` import, then fork a kernel for each request on
    ``listener`` (a Unix socket, bound and listening), until the process that started it closes standard input.

    A request is one line of JSON, ``{"argv", "env", "cwd"}``; the reply, the new kernel's process id. A kernel
    still running when the server ends is ended too (SIGTERM to its session). Returns the server's exit status;
    in a forked kernel it does not return (see :func:`_become_kernel`).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops reproduce, which then closes standard input
    os.environ.setdefault("MPLBACKEND", INLINE)
    # ipykernel reads JPY_PARENT_PID once, as it is imported: its kernels then end if this server dies
    os.environ["JPY_PARENT_PID"] = str(os.getpid())
    os.environ.setdefault("PYDEVD_DISABLE_FILE_VALIDATION", "1")  # as papermill's own command sets it
    preload([*KERNEL, *imported_by(notebooks)])
    warm()
    gc.freeze()  # what is loaded stays shared with the kernels: their collections do not touch (and copy) it
    signal.signal(signal.SIGCHLD, _reap)
    while True:
        ready, _, _ = select.select([listener, sys.stdin], [], [])
        if sys.stdin in ready:  # closed: whoever started the server has ended
            for pid in list(RUNNING):
                with contextlib.suppress(OSError):
                    os.killpg(pid, signal.SIGTERM)
            return 0
        conn, _ = listener.accept()
        request = json.loads(conn.makefile("r").readline())
        started_r, started_w = os.pipe()
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGCHLD})  # not reaped before it is counted as running
        pid = os.fork()
        if pid == 0:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGCHLD})
            for fd in (listener, conn):
                fd.close()
            os.close(started_r)
            _become_kernel(request, started_w)
        RUNNING.add(pid)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGCHLD})
        os.close(started_w)
        os.read(started_r, 1)  # the kernel has its own session: a signal to its group now reaches it alone
        os.close(started_r)
        conn.sendall(f"{pid}\n".encode())
        conn.close()


def warm() -> None:
    """Do once, before any kernel is forked, what each kernel's first expensive result would: parse robo's
    modules for the cache's keys, and load the compiled kernel. Not the cache's import graph: grimp builds it on
    threads of its own, which a fork does not carry over, and a kernel builds it in a few hundredths of a second."""
    from robo.engine import batch, cache
    for step in (cache.parse_modules, batch.load_kernel):
        try:
            step()
        except Exception:  # noqa: BLE001 - the chapter that needs it fails there, and tells
            pass


RUNNING: set[int] = set()  # in the server: the kernels it forked that have not ended


def _reap(*_) -> None:
    """Wait for every kernel that has ended: waited for, its CPU time counts as this server's children's."""
    with contextlib.suppress(ChildProcessError):
        while pid := os.waitpid(-1, os.WNOHANG)[0]:
            RUNNING.discard(pid)


def _become_kernel(request: dict, started: int) -> None:
    """In a forked child: become the kernel that ``request``'s command line starts, then exit."""
    try:
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a new interpreter: KeyboardInterrupt
        os.setsid()  # as Jupyter starts a kernel, in a session of its own
        os.write(started, b"1")
        os.close(started)
        devnull = os.open(os.devnull, os.O_RDONLY)
        os.dup2(devnull, 0)
        os.close(devnull)
        os.chdir(request["cwd"])
        env = {**request["env"], "JPY_PARENT_PID": str(os.getppid())}
        argv = request["argv"]
        if argv[:3] != [sys.executable, "-m", "ipykernel_launcher"]:
            os.execve(argv[0], argv, env)  # another kernel: started as Jupyter would have
        os.environ.clear()
        os.environ.update(env)
        if "numpy" in sys.modules:  # numpy's global generator is seeded once, on import: each kernel gets its own
            sys.modules["numpy"].random.seed()
        import runpy
        sys.argv = ["ipykernel_launcher", *argv[3:]]
        sys.path[0] = os.getcwd()  # as `python -m` starts
    except BaseException:
        import traceback
        traceback.print_exc()
        os._exit(1)
    code = 0
    try:
        runpy.run_module("ipykernel_launcher", run_name="__main__", alter_sys=True)
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 0 if e.code is None else 1
    _end(code)


def _end(code: int) -> None:
    """End a forked kernel as the interpreter ends, less its teardown, which would touch (and so copy) much of
    the memory shared with the server: threads are waited for, the exit handlers run and the output is flushed,
    then the process exits (as multiprocessing ends the processes it forks)."""
    import atexit
    import threading
    _stop_control_thread()
    threading._shutdown()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)


def _stop_control_thread(seconds: float = 5.0) -> None:
    """Let the kernel's control thread finish, while its IOPub thread still runs.

    The control thread answers the shutdown request, then flushes the output through the IOPub thread. ipykernel's
    own exit handler stops IOPub first and only then waits for the control thread: one still flushing then waits
    on IOPub for good, until Jupyter ends the kernel with SIGTERM two and a half seconds later. It happened to
    about one kernel in ten here. The shutdown request has already asked the control thread to stop.
    """
    app = sys.modules.get("ipykernel.kernelapp")
    if app is None or not app.IPKernelApp.initialized():
        return
    control = app.IPKernelApp.instance().control_thread
    if control is not None and control.is_alive():
        control.stop()  # in case the kernel ends otherwise
        control.join(seconds)


class Forked:
    """What a kernel provisioner asks of a :class:`subprocess.Popen`, for a kernel forked by the server.

    The kernel is the server's child, not this process's: its end is seen through a pidfd, and its exit status,
    which only the server could read, is given as 0.
    """
    stdin = stdout = stderr = None

    def __init__(self, pid: int):
        self.pid, self.returncode = pid, None
        try:
            self._fd = os.pidfd_open(pid)
        except ProcessLookupError:  # already ended
            self._fd, self.returncode = None, 0

    def _ended(self, timeout: float | None) -> bool:
        if self.returncode is None and select.select([self._fd], [], [], timeout)[0]:
            os.close(self._fd)
            self.returncode = 0
        return self.returncode is not None

    def poll(self):
        return self.returncode if self._ended(0) else None

    def wait(self, timeout: float | None = None):
        if not self._ended(timeout):
            raise subprocess.TimeoutExpired(["kernel"], timeout)
        return self.returncode

    def send_signal(self, signum: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, signum)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)


def fork(address: str, argv: list[str], env: dict, cwd: str) -> int:
    """Ask the server at ``address`` for a kernel; its process id."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as conn:
        conn.connect(address)
        conn.sendall((json.dumps({"argv": argv, "env": env, "cwd": cwd}) + "\n").encode())
        reply = conn.makefile("r").readline()
    if not reply.strip().isdigit():
        raise RuntimeError("the kernels' fork server ended before it forked a kernel")
    return int(reply)


def manager(address: str):
    """A Jupyter kernel manager class whose kernels the server at ``address`` forks."""
    import uuid

    import zmq
    from jupyter_client import AsyncKernelClient, AsyncKernelManager
    from jupyter_client.provisioning import LocalProvisioner
    from traitlets import default

    class ForkedProvisioner(LocalProvisioner):
        async def launch_kernel(self, cmd, **kwargs):
            cwd = str(kwargs.get("cwd") or os.getcwd())
            pid = fork(address, [os.path.expanduser(s) for s in cmd], dict(kwargs.get("env") or os.environ), cwd)
            self.process, self.pid, self.pgid, self.cwd = Forked(pid), pid, pid, cwd
            return self.connection_info

    class ForkedKernelClient(AsyncKernelClient):
        def _context_default(self):
            # the client connects before the kernel listens: it tries again every 10 ms, not zmq's 100
            context = super()._context_default()
            context.setsockopt(zmq.RECONNECT_IVL, 10)
            return context

    class ForkedKernelManager(AsyncKernelManager):
        @default("client_factory")
        def _client_factory_default(self):
            return ForkedKernelClient

        async def _async_pre_start_kernel(self, **kw):
            if self.provisioner is None:
                self.kernel_id = self.kernel_id or kw.pop("kernel_id", None) or str(uuid.uuid4())
                self.provisioner = ForkedProvisioner(kernel_id=self.kernel_id, kernel_spec=self.kernel_spec,
                                                     parent=self)
            return await super()._async_pre_start_kernel(**kw)

    return ForkedKernelManager


@contextlib.contextmanager
def server(notebooks, where: Path | None = None):
    """A fork server for kernels that run ``notebooks``, for the time of the ``with`` block: its address, or
    None where kernels cannot be forked. It ends with the block, or when this process ends, and so do the
    kernels it forked that still run.

    Its socket lies in a new folder (only this user may enter it) in ``where``, or in the system's temporary
    folder where the path would be too long for a socket (107 bytes). The socket listens before the server
    starts, so a kernel may be asked for at once: the request waits while the server imports.
    """
    if not available():
        yield None
        return
    short = where is not None and len(os.fsencode(Path(where).resolve() / "kernels-12345678" / "socket")) < 100
    if short:
        Path(where).mkdir(parents=True, exist_ok=True)
    folder = tempfile.mkdtemp(prefix="kernels-", dir=where if short else None)
    address = str(Path(folder) / "socket")
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(address)
    listener.listen(64)
    try:
        proc = subprocess.Popen([sys.executable, "-m", "robo.book.kernels", str(listener.fileno()),
                                 *map(str, notebooks)], stdin=subprocess.PIPE, pass_fds=[listener.fileno()])
    finally:
        listener.close()
    try:
        yield address
    finally:
        proc.stdin.close()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(serve(socket.socket(fileno=int(sys.argv[1])), sys.argv[2:]))

"""Writing figure files fast, without changing what they show.

`write_figure` is what `quadctl.plotting.figures.save_figure` calls to write one figure; `batch`
writes many at once:

- **One layout per figure.** `Figure.savefig` with a layout engine (every quadctl figure uses
  constrained layout) draws the figure twice for every file: a dry run that lays it out, then
  the drawing. `write_figure` lays the figure out once, at the PNG's resolution, and draws each
  format once with that layout: the PNG is the same, pixel for pixel, in about 70 % of the
  time; the SVG's positions may differ from a layout of its own by a fraction of a point.
- **Several figures at once.** Inside ``with batch():`` the figures asked for are only queued;
  on leaving the block they are built and written by worker processes forked from this one
  (one per core), which read its data without copying it. Elsewhere than on Linux, or when
  another thread runs (forking it could leave a lock held forever in the child), they are
  written one after the other in this process.
- **Figures that have not changed are not drawn again.** With ``batch(reuse=DIR)`` a figure of
  `paper_figure` or `compare_runs` whose inputs, formats and code are those of its copy in DIR
  (their hash, `figure_key`, is stored in that PNG's text chunk ``quadctl:figure-key``) is
  copied from DIR instead: a second ``quadctl reproduce`` into the same report draws only the
  figures whose runs changed.

Long lines need nothing more: a 45 s run at 1 kHz is 45 001 points per line, but matplotlib's
path simplification (`style.RC`, ``path.simplify_threshold = 0.5`` pixel) already draws even the
chattering inputs of a noisy sliding-mode run from about 3000 vertices, fewer than a min/max
envelope per pixel column keeps (~4000 at half-pixel columns), in PNG and SVG alike.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import signal
import weakref
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

KEY_CHUNK = "quadctl:figure-key"
"""PNG text chunk holding the hash of what a figure was drawn from (see `batch`)."""

PNG_COMPRESS_LEVEL = 3
"""zlib level of the PNGs `write_figure` writes (Pillow's and so matplotlib's default is 6). The
pixels do not depend on it; level 6 spends about a third more time compressing than 3 for
files about 6 % smaller (`quadctl reproduce`'s 16 figures, 0.7.9: benchmarks/RESULTS.md)."""


# --------------------------------------------------------------------------------------------
# One figure
# --------------------------------------------------------------------------------------------

@contextlib.contextmanager
def one_layout(fig):
    """Lay `fig` out once now (its layout engine at the figure's dpi) and keep that layout
    for every drawing inside the block, which `savefig` then does once per file instead of
    twice; the layout engine is put back on leaving."""
    import matplotlib

    engine = fig.get_layout_engine()
    if engine is None:
        yield
        return
    engine.execute(fig)
    with matplotlib.rc_context({"figure.autolayout": False,
                                "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)
    try:
        yield
    finally:
        fig.set_layout_engine(engine)


def write_figure(fig, stem: Path, formats: Sequence[str], *, key: str | None = None
                 ) -> list[Path]:
    """Write `fig` as ``stem.<format>`` for every format, each to a temporary name renamed
    into place, laid out once for all of them (`one_layout`). `key`, if given, is stored in the
    PNG's ``quadctl:figure-key`` text chunk."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from quadctl.plotting import style

    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    with style.context():
        if not isinstance(fig.canvas, FigureCanvasAgg):
            FigureCanvasAgg(fig)
        with contextlib.ExitStack() as stack:
            if fig.dpi == style.DPI:
                # Laid out at the PNG's resolution (every quadctl figure is made at it).
                stack.enter_context(one_layout(fig))
            for fmt in formats:
                target = stem.with_name(stem.name + "." + fmt)
                tmp = target.with_name("." + target.name + ".part")
                extra = {}
                if fmt == "png":
                    extra["pil_kwargs"] = {"compress_level": PNG_COMPRESS_LEVEL}
                    if key:
                        extra["metadata"] = {KEY_CHUNK: key}
                try:
                    fig.savefig(tmp, format=fmt, dpi=style.DPI, **extra)
                    tmp.replace(target)
                finally:
                    tmp.unlink(missing_ok=True)
                out.append(target)
    return out


# --------------------------------------------------------------------------------------------
# Many figures at once, and reuse of unchanged ones
# --------------------------------------------------------------------------------------------

class Batch:
    """The figures queued inside a `batch` block (see there)."""

    def __init__(self, workers: int | None, reuse: Path | None):
        self.workers = workers
        self.reuse = None if reuse is None else Path(reuse)
        self.jobs: list[Callable[[], list[Path]]] = []

    def add(self, job: Callable[[], list[Path]], paths: list[Path]) -> list[Path]:
        """Queue `job` (which writes the files `paths` and returns them); returns `paths`."""
        self.jobs.append(job)
        return paths

    def run(self) -> list[list[Path]]:
        """Run the queued jobs, side by side in forked workers (`fork_map`)."""
        jobs, self.jobs = self.jobs, []
        return list(fork_map(_call, jobs, self.workers))

    # Reuse ------------------------------------------------------------------------------

    def key(self, *parts) -> str | None:
        """Hash of what a figure is drawn from, or None without a `reuse` directory."""
        if self.reuse is None:
            return None
        return figure_key(*parts)

    def copy_if_unchanged(self, key: str | None, stem: Path, formats: Sequence[str]
                          ) -> list[Path] | None:
        """Copy ``<reuse>/<stem name>.<format>`` of every format to `stem` if the reuse
        directory holds them all and its PNG carries `key`; the paths written, else None."""
        if key is None or "png" not in formats:
            return None
        old = [self.reuse / f"{stem.name}.{fmt}" for fmt in formats]
        if not all(p.is_file() for p in old) or png_key(old[formats.index("png")]) != key:
            return None
        stem.parent.mkdir(parents=True, exist_ok=True)
        out = []
        for src, fmt in zip(old, formats):
            target = stem.with_name(stem.name + "." + fmt)
            tmp = target.with_name("." + target.name + ".part")
            try:
                shutil.copyfile(src, tmp)
                tmp.replace(target)
            finally:
                tmp.unlink(missing_ok=True)
            out.append(target)
        return out


_CURRENT: list[Batch] = []


def current() -> Batch | None:
    """The innermost active `batch`, or None."""
    return _CURRENT[-1] if _CURRENT else None


@contextlib.contextmanager
def batch(*, workers: int | None = None, reuse=None):
    """Queue the figures written inside the block; write them all on leaving it.

    Inside the block `quadctl.plotting.figures.save_figure`, `paper_figure` and `compare_runs`
    (with a path) return the paths they will write without writing them. On leaving the block
    the queued figures are built and written by `workers` processes (default: one per core),
    forked from this one, so that they read its data as it was when the block ended; an error in
    any of them is raised here after the others stopped, and an interrupt stops them all before
    it propagates (no worker is left writing). Where forking is not safe (`fork_map`) they are
    written one after the other in this process. If the block raises, nothing is written.

    Parameters
    ----------
    workers : int, optional
        Worker processes; default: the cores available.
    reuse : path, optional
        A directory of earlier figures (e.g. the report being replaced): a figure of
        `paper_figure` or `compare_runs` whose key (`figure_key` of its inputs, formats and
        the package's sources) is the one in the PNG there is copied instead of drawn.
    """
    b = Batch(workers, reuse)
    if b.reuse is not None:
        _code_digest()          # once, before the workers fork
    _CURRENT.append(b)
    try:
        yield b
    finally:
        _CURRENT.remove(b)
    b.run()


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _can_fork() -> bool:
    """Fork only on Linux (macOS system libraries are not fork-safe), only a single-threaded
    process (a thread of the parent could hold a lock that the child then waits for forever),
    and not from a daemon process (it may have no children)."""
    import multiprocessing
    import sys
    import threading

    return (sys.platform.startswith("linux") and threading.active_count() == 1
            and not multiprocessing.current_process().daemon)


def _worker_init():
    # Ctrl-C reaches the whole process group: only the parent handles it (it stops the workers).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _call(job):
    return job()


_ITEMS: list = []


def fork_map(fn: Callable, items: Sequence, workers: int | None = None, *,
             meanwhile: Callable[[], object] | None = None):
    """``fn(item)`` for every item, in order, as an iterator, computed by `workers` processes
    (default: one per core) forked from this one when there are several items and fork is
    safe (`fn` and the items need not be picklable, only the results); else one after the
    other in this process. `meanwhile()` is called in this process once the workers run (before
    the first result is taken), or first when there are none: work of its own for this
    process while it would wait.

    Results come back through a file on a memory file system (`_pack`), not the pool's pipe.

    The workers ignore Ctrl-C. An interrupt, an error in `fn` (raised here as itself) or a
    worker that dies stops them all before the exception propagates: none is left running.
    The figures of a `batch` and the runs of `quadctl.experiments.reproduce.run_study` are
    shared out this way.
    """
    n = min(workers or _cores(), len(items))
    if n <= 1 or not _can_fork():
        if meanwhile is not None:
            meanwhile()
        return map(fn, items)
    return _forked(fn, list(items), n, meanwhile)


def _forked(fn, items, n, meanwhile=None):
    import multiprocessing
    import tempfile

    global _ITEMS, _SPOOL
    _ITEMS = [(fn, item) for item in items]     # read by the forked workers
    shm = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
    _SPOOL = tempfile.mkdtemp(prefix="quadctl-results-", dir=shm)
    before = set(multiprocessing.active_children())
    mask = _hold_sigint()                       # no Ctrl-C half-way through the forks
    try:
        pool = multiprocessing.get_context("fork").Pool(n, initializer=_worker_init)
        workers = [p for p in multiprocessing.active_children() if p not in before]
    except BaseException:
        _release_sigint(mask)
        raise
    try:
        _release_sigint(mask)                   # a Ctrl-C held back is raised here
        results = [pool.apply_async(_call_item, (i,)) for i in range(len(items))]  # all queued
        if meanwhile is not None:
            meanwhile()
        for result in results:
            while not result.ready():
                result.wait(0.25)
                if any(p.exitcode not in (None, 0) for p in workers):
                    # Killed (out of memory, a signal): its task would never be answered.
                    raise RuntimeError("a worker process died (exit code "
                                       f"{[p.exitcode for p in workers if p.exitcode]})")
            yield _unpack(result.get())
        pool.close()
    except BaseException:
        pool.terminate()                        # nothing is left running after this
        raise
    finally:
        pool.join()
        _ITEMS = []
        shutil.rmtree(_SPOOL, ignore_errors=True)


_SPOOL = ""
# Buffers of a result at least this large leave the worker through a file in `_SPOOL` rather
# than the pool's pipe (see `_pack`).
SPOOL_MIN_BYTES = 1 << 16


def _call_item(i: int):
    fn, item = _ITEMS[i]
    return _pack(fn(item), i)


def _pack(value, i: int):
    """`value` pickled (protocol 5) with its large buffers (numpy arrays' data) written to one
    file of `_SPOOL`, a memory file system where there is one; `_unpack` maps that file.

    A pool's pipe moves ~250 MB/s here (pickled by the worker, read and unpickled by a thread
    of the parent): a recorded 45 s run (~28 MB) took ~0.1 s to come back, and the parent
    takes the results in one at a time. Through the file it is one copy in the worker and
    none in the parent."""
    import pickle

    buffers = []
    data = pickle.dumps(value, protocol=5,
                        buffer_callback=lambda b: b.raw().nbytes < SPOOL_MIN_BYTES
                        or buffers.append(b))
    if not buffers:
        return data, None, ()
    path = os.path.join(_SPOOL, f"{os.getpid()}-{i}")
    spans, at = [], 0
    try:
        with open(path, "wb") as f:
            for b in buffers:
                raw = b.raw()
                f.write(raw)
                spans.append((at, raw.nbytes))
                pad = -raw.nbytes % 64              # every buffer starts 64-byte aligned
                f.write(bytes(pad))
                at += raw.nbytes + pad
    except OSError:
        # No room (a container's /dev/shm is often 64 MB) or no spool: through the pipe.
        with contextlib.suppress(OSError):
            os.unlink(path)
        return pickle.dumps(value, protocol=5), None, ()
    return data, path, tuple(spans)


def _unpack(packed):
    """The value `_pack` wrote: its buffers are views of the file, mapped copy-on-write (so
    writable, and private to this process), which is then removed (the map keeps it)."""
    import mmap
    import pickle

    data, path, spans = packed
    if path is None:
        return pickle.loads(data)
    with open(path, "rb") as f:
        view = memoryview(mmap.mmap(f.fileno(), 0, flags=mmap.MAP_PRIVATE,
                                    prot=mmap.PROT_READ | mmap.PROT_WRITE))
    os.unlink(path)
    return pickle.loads(data, buffers=[view[at:at + size] for at, size in spans])


def _hold_sigint():
    """Block SIGINT in this thread (processes forked now inherit the block until
    `_worker_init` ignores it); returns what `_release_sigint` restores (None without
    pthread_sigmask)."""
    if not hasattr(signal, "pthread_sigmask"):
        return None
    return signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})


def _release_sigint(mask) -> None:
    """Unblock SIGINT: a Ctrl-C held back is raised (KeyboardInterrupt) right here."""
    if mask is not None:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


# A drawing process started early ----------------------------------------------------------------

class Painter:
    """A process forked at once, while this one is single-threaded, that imports `modules`
    (matplotlib and the figure code) on another core right away and then runs one call that is
    sent to it, typically the figures of results this process is still computing.

    >>> painter = Painter.start(("quadctl.plotting.sweep_figures",))   # None if fork is unsafe
    >>> painter.send("quadctl.plotting.sweep_figures:sweep_figures", table, keys, directory)
    >>> paths = painter.result()                                        # or raises its error

    Its arguments reach it pickled; it ignores Ctrl-C, and `close` (or leaving a ``with``
    block) ends it whatever state it is in.
    """

    def __init__(self, process, conn):
        self._process, self._conn = process, conn

    @classmethod
    def start(cls, modules: Sequence[str] = ()) -> Painter | None:
        """Fork the process now, or None where forking is not safe (see `fork_map`)."""
        if not _can_fork():
            return None
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        conn, child = ctx.Pipe()
        # A daemon: ended with this process whatever happens (it draws its figures one after
        # the other, as a daemon may not fork).
        process = ctx.Process(target=_painter_main, args=(child, tuple(modules)), daemon=True)
        mask = _hold_sigint()
        try:
            process.start()
        finally:
            child.close()
            _release_sigint(mask)
        return cls(process, conn)

    def send(self, fn: str, *args) -> None:
        """Have the process run ``fn(*args)``, `fn` named "module:function" (so that this
        process need not import it)."""
        self._conn.send((fn, args))

    def result(self):
        """What the call returned; its exception is raised here."""
        try:
            ok, value = self._conn.recv()
        except EOFError:
            raise RuntimeError("the drawing process ended without an answer") from None
        if not ok:
            raise value
        return value

    def close(self) -> None:
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()
        self._conn.close()

    def __enter__(self) -> Painter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _painter_main(conn, modules):
    import importlib

    _worker_init()
    try:
        import matplotlib  # noqa: F401

        for name in modules:
            importlib.import_module(name)
        try:
            name, args = conn.recv()
        except EOFError:
            return
        module, _, function = name.partition(":")
        try:
            out = (True, getattr(importlib.import_module(module), function)(*args))
        except Exception as exc:  # noqa: BLE001 - handed to the parent, which raises it
            out = (False, exc)
        conn.send(out)
    finally:
        conn.close()


# Keys -----------------------------------------------------------------------------------------

_DIGESTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_CODE: list[str] = []


def _code_digest() -> str:
    """The package's sources (plots, and the code that derived the plotted signals) and
    matplotlib's and numpy's versions."""
    if not _CODE:
        import matplotlib

        from quadctl._jit import _source_digest

        _CODE.append(f"{_source_digest()}|mpl {matplotlib.__version__}|np {np.__version__}")
    return _CODE[0]


def result_digest(result) -> str:
    """SHA-256 of everything a figure can read of a `Result`: its scenario, seed, status and
    recorded arrays (the derived signals are functions of these and of the code)."""
    try:
        return _DIGESTS[result]
    except (KeyError, TypeError):
        pass
    h = hashlib.sha256()
    h.update(result.scenario.model_dump_json().encode())
    h.update(f"|{result.seed}|{result.status_code}|".encode())
    for a in (result.t, result.x, result.reference, result.measurement, result.u,
              result.internals, result.kernel_metrics, result.extra):
        if a is None:
            h.update(b"none")
            continue
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.data)
    digest = h.hexdigest()
    with contextlib.suppress(TypeError):
        _DIGESTS[result] = digest
    return digest


def figure_key(*parts) -> str:
    """Hash of a figure's inputs: plain values (numbers, strings, sequences, dicts) by their
    JSON text, `Result` objects by `result_digest`, and the package's code (`_code_digest`)."""
    def plain(v):
        if hasattr(v, "kernel_metrics") and hasattr(v, "scenario"):
            return {"result": result_digest(v)}
        if isinstance(v, dict):
            return [[plain(k), plain(x)] for k, x in v.items()]
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        if isinstance(v, Path):
            return str(v)
        if v is None or isinstance(v, (bool, int, float, str)):
            return v
        if isinstance(v, np.generic):
            return v.item()
        raise TypeError(f"figure_key: cannot hash a {type(v).__name__}")

    text = json.dumps([_code_digest(), plain(list(parts))], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def png_key(path) -> str | None:
    """The ``quadctl:figure-key`` text chunk of a PNG, or None."""
    try:
        from PIL import Image

        with Image.open(path) as im:
            return im.text.get(KEY_CHUNK)
    except Exception:  # noqa: BLE001 - unreadable or not a PNG: not reusable
        return None

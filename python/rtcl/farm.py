"""rtcl.farm: render a scene on a Dask cluster (dask.distributed).

    from rtcl import farm
    img = farm.render("scene.ray", "-z", 1920, 1080, "-j", 64, scheduler="tcp://host:8786")
    img = farm.render("scene.ray", "-z", 64, 48, workers=2)          # a LocalCluster for the call
    imgs = farm.map_renders(client, [("a.ray", ["-j", 4]), ("a.ray", ["-j", 16])])

    python -m rtcl.farm SCENE -d OUT [--scheduler ADDR | --workers N]
                        [--tile-pixels K] [--passes P] [--retries R] [rt options...]

The image is cut into tasks by tiles (row-major pixel ranges) and sample
passes (disjoint ranges of the counter-based sample index). Each task returns
the kernel's fixed-point int64 sums (2^-32 units) of its samples for its
pixels; the client adds them up and divides once (renderer.fix_mean), so the
image is bit-identical to a single-process render of the same scene, options
and seed on the same kind of device, whatever the split. The client adds a
tile's passes in pass order, but int64 addition is exact, associative and
commutative (even where it wraps), so no arrival order could change a bit.

Workers need no shared disk, and Python never reads RAY: the client opens the
scene once with librt, which finds and reads the scene file and every file it
includes (#rayfile_include -f) or maps (#material -t -u -a -x), recursively, as
rt does, and keeps the bytes it read (Session(keep_files=True)). Those bytes,
by the paths librt opened (Session.files(): relative or absolute, `..` as
written), make the SceneFiles bundle uploaded to the cluster once. A worker
opens a Session from the bundle in memory (Session(main, files=...): librt
looks every file up there, by the same paths, and reads nothing from the
worker's disk; no temporary directory, no text rewritten), and keeps it (and
its OpenCL context, queue and the kernel program built for the scene's build
options) for later tasks. A map missing on the client is missing from the
bundle, so it warns as in rt on both sides. Since the scene is opened on the
client first, a scene error is raised there once, before any task is sent (or
any cluster started).

A worker that dies mid-render loses nothing: the scheduler re-runs its tasks on
another worker (and `retries` re-runs tasks that raised); the result is the
same bits.
"""
import contextlib
import hashlib
import math
import os
import sys
import threading
import time
import uuid
from collections import OrderedDict

import numpy as np

from .image import image_format_ok, save as _save
from .renderer import LOCAL_SIZE, _programs, adaptive_mean, build, fix_mean, render_adaptive_sums, render_sums
from .session import RenderError, SceneError, Session

__all__ = ["SceneFiles", "pack_scene", "render", "map_renders", "main"]

DEFAULT_RETRIES = 2
TASKS_PER_WORKER = 4  # automatic split: about this many tasks per worker (load balance vs per-task cost)
MIN_TILE_PIXELS = 1024  # automatic split: smaller tiles cost more in overhead than they gain
MAX_TILE_PIXELS = 1 << 20  # automatic split: a task's result is 24 bytes a pixel (24 MiB here)

# ---------------------------------------------------------------------------
# The files a scene needs


class SceneFiles:
    """A scene and every file it includes or maps, as the bytes librt read.

    files: {path: bytes}, each path as librt opened it (Session.files(): relative to the
    client's working directory, or absolute; `..` as written); main: the scene's own path
    (a key of files); digest: sha256 of the whole; origin: the path it was packed from (for
    messages). Plain data: picklable, sent to workers once per render, where
    Session(main, files=files) opens it from memory."""

    def __init__(self, main, files, origin=None):
        for path, data in files.items():
            if not isinstance(path, str) or not path or "\0" in path:
                raise ValueError(f"bad path in a scene bundle: {path!r}")
            if not isinstance(data, (bytes, bytearray)):
                raise ValueError(f"{path!r}: bytes expected, not {type(data).__name__}")
        if main not in files:
            raise ValueError(f"{main!r} is not in the bundle")
        self.main, self.files, self.origin = main, {k: bytes(v) for k, v in files.items()}, origin
        h = hashlib.sha256(main.encode())
        for path in sorted(self.files):
            data = self.files[path]
            h.update(b"\0%d:%s\0" % (len(data), path.encode()))
            h.update(data)
        self.digest = h.hexdigest()

    @property
    def size(self):
        return sum(len(d) for d in self.files.values())

    def session(self, *options, **keywords):
        """A Session on the bundle, read from memory (no file on disk is opened)."""
        return Session(self.main, *options, files=self.files, **keywords)

    def __repr__(self):
        return f"SceneFiles({self.origin or self.main!r}: {len(self.files)} files, {self.size} bytes)"


def _bundle(session, scene):
    """The SceneFiles of a session opened with keep_files=True on `scene`."""
    path = os.fspath(scene)
    return SceneFiles(path, session.file_contents(), origin=path)


def pack_scene(scene, *options):
    """Reads `scene` with librt (rt's `options`: the texel budgets decide which maps load)
    into a SceneFiles: every file librt opened, by the path it opened, with the bytes it
    read. librt finds them (includes, maps, recursively, as it resolves them); nothing is
    rewritten. A file that does not exist is not in it, so it is missing on a worker too:
    librt warns about a missing map and fails on a missing include the same way there.
    A scene error raises SceneError."""
    with Session(scene, *[str(o) for o in options], keep_files=True) as s:
        return _bundle(s, scene)


# ---------------------------------------------------------------------------
# Client side: check the scene, plan tasks


def _packed_digest(session):
    """sha256 of what the kernel gets: its defines and every buffer librt packed."""
    h = hashlib.sha256(session.defines.encode())
    for name in session.kernel_buffers():
        data = session.buffer(name)
        h.update(b"\0%d:%s\0" % (len(data), name.encode()))
        h.update(data)
    return h.hexdigest()


class _Job:
    """One scene + options, opened on the client: the facts tasks are checked against."""

    def __init__(self, scene, options):
        self.options = tuple(str(o) for o in options)
        if isinstance(scene, SceneFiles):
            self.bundle = scene
            with scene.session(*self.options) as s:  # SceneError here: before any task
                self._facts(s)
        else:
            # the one open on the client: librt reads the files, and keeps what it read to ship
            with Session(scene, *self.options, keep_files=True) as s:
                self._facts(s)
                self.bundle = _bundle(s, scene)

    def _facts(self, s):
        self.width, self.height, self.samples = s.width, s.height, s.samples
        self.adaptive = s.adaptive[0] > 0  # --target-error: a task renders its pixels' every round
        self.diagnostics = list(s.diagnostics)
        self.nwarnings = len(s.warnings)
        self.packed = _packed_digest(s)

    @property
    def npixels(self):
        return self.width * self.height


def _ranges(total, parts):
    """`parts` contiguous near-equal ranges (first, count) of range(total)."""
    parts = max(1, min(parts, total))
    bounds = [total * i // parts for i in range(parts + 1)]
    return [(bounds[i], bounds[i + 1] - bounds[i]) for i in range(parts)]


def plan(npixels, samples, nworkers=1, tile_pixels=None, passes=None):
    """(tiles, passes): lists of (first, count) pixel ranges and sample ranges. None picks
    about TASKS_PER_WORKER tasks per worker: tiles of MIN_TILE_PIXELS to MAX_TILE_PIXELS (a
    multiple of the 64-wide work-group), then sample passes if the image has too few tiles."""
    want = TASKS_PER_WORKER * max(1, nworkers)
    if tile_pixels is None:
        k = min(MAX_TILE_PIXELS, max(MIN_TILE_PIXELS, math.ceil(npixels / want)))
        tile_pixels = (k + LOCAL_SIZE - 1) // LOCAL_SIZE * LOCAL_SIZE
    if tile_pixels < 1:
        raise ValueError("tile_pixels must be >= 1")
    tiles = [(p, min(tile_pixels, npixels - p)) for p in range(0, npixels, tile_pixels)]
    if passes is None:
        passes = math.ceil(want / len(tiles))
    if passes < 1:
        raise ValueError("passes must be >= 1")
    return tiles, _ranges(samples, passes)


# ---------------------------------------------------------------------------
# Worker side

_worker_lock = threading.Lock()  # one render at a time per worker process (one device)
_device = None  # (ctx, queue) of this worker process
_sessions = OrderedDict()  # (bundle digest, options) -> (Session, packed digest), a few recent ones
MAX_SESSIONS = 4


def _worker_device():
    global _device
    if _device is None:
        import pyopencl as cl

        ctx = cl.create_some_context(interactive=False)  # PYOPENCL_CTX picks the device
        _device = (ctx, cl.CommandQueue(ctx))
    return _device


def _worker_session(bundle, options):
    key = (bundle.digest, options)
    if key in _sessions:
        _sessions.move_to_end(key)
        return _sessions[key]
    s = bundle.session(*options)  # librt reads everything from the bundle, nothing from this disk
    _sessions[key] = (s, _packed_digest(s))
    while len(_sessions) > MAX_SESSIONS:
        _sessions.popitem(last=False)[1][0].close()
    return _sessions[key]


def _identity(x):
    return x


def _render_task(bundle, options, packed, nwarnings, first_pixel, npixels, sample_first, sample_count):
    """Runs on a worker: int64 sums (npixels, 3) and a dict of timings; with adaptive
    sampling (every sample of the range: a pixel's rounds depend on its own sums and, after the
    minimum rounds, its neighbours', which render_adaptive_sums renders for a halo) the
    sums are (moments (npixels, 9), samples (npixels,))."""
    import socket

    with _worker_lock:
        t0 = time.perf_counter()
        s, digest = _worker_session(bundle, options)
        if digest != packed:
            raise RenderError(f"worker {socket.gethostname()}:{os.getpid()} packs {bundle.origin or bundle.main} "
                              "differently from the client (a different rt build?): its image would differ")
        if len(s.warnings) != nwarnings:
            raise RenderError(f"worker {socket.gethostname()}:{os.getpid()} sees the scene differently "
                              f"(a file not shipped?): {s.warnings}")
        ctx, queue = _worker_device()
        cached = (ctx.int_ptr, s.build_options) in _programs
        t1 = time.perf_counter()
        build(ctx, s.build_options)  # cached per (context, build options)
        t2 = time.perf_counter()
        if s.adaptive[0] > 0:
            m, n, _, _ = render_adaptive_sums(s, ctx, queue, first_pixel, npixels)
            sums = (m, n)
        else:
            sums, _ = render_sums(s, ctx, queue, first_pixel, npixels, sample_first, sample_count)
            sums = sums[:, :3]  # the mean's sums (moments, for an error image, stay local)
        t3 = time.perf_counter()
    return sums, {"host": socket.gethostname(), "pid": os.getpid(), "setup_seconds": t1 - t0,
                  "build_seconds": t2 - t1, "build_cached": cached, "render_seconds": t3 - t2,
                  "warnings": list(s.warnings)}


# ---------------------------------------------------------------------------
# Submitting


@contextlib.contextmanager
def connect(client=None, scheduler=None, workers=None, quiet=True):
    """A dask Client: `client` as is; else one connected to `scheduler` (an address);
    else a LocalCluster of `workers` (default: CPU count) processes, one thread each.
    Those made here are closed on exit."""
    if client is not None:
        yield client
        return
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler) as c:
            yield c
        return
    kw = {"silence_logs": logging.ERROR} if quiet else {}
    with LocalCluster(n_workers=workers or os.cpu_count() or 1, processes=True, threads_per_worker=1,
                      dashboard_address=":0", **kw) as cluster, Client(cluster) as c:
        yield c


def _nworkers(client):
    try:
        return max(1, len(client.scheduler_info()["workers"]))
    except Exception:
        return 1


def _upload(client, bundles):
    """One cluster-side copy of each bundle: a task returning it, so that the scheduler can
    recompute it if the workers holding it die (scattered data could not be)."""
    import warnings

    out = {}
    for b in bundles:
        if b.digest not in out:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # "large object in task graph": that is the point
                out[b.digest] = client.submit(_identity, b, pure=False, key=f"rtcl-scene-{uuid.uuid4().hex[:12]}")
    return out


def _gather(client, futures, on_result, progress, total):
    """Calls on_result(tag, result) as tasks finish; cancels the rest on an error."""
    from distributed import as_completed

    done = 0
    if progress:
        progress(0, total)
    try:
        # loop=: as_completed would otherwise run on the *default* client's event loop, and hang
        # when that is another client's (several clients in one process)
        for fut, result in as_completed(list(futures), loop=client.loop, with_results=True):
            on_result(futures.pop(fut), result)
            done += 1
            if progress:
                progress(done, total)
    finally:
        if futures:
            client.cancel(list(futures))


def render(scene, *options, client=None, scheduler=None, workers=None, tile_pixels=None, passes=None,
           retries=DEFAULT_RETRIES, progress=None, return_info=False):
    """Renders `scene` (a path or a SceneFiles) with rt's `options` on a Dask cluster.

    client / scheduler / workers: see connect(). tile_pixels: pixels per task (row-major
    ranges); passes: sample passes per tile; None for either: automatic (plan()).
    retries: re-runs of a task that raised (tasks of a lost worker are re-run by the
    scheduler in any case). progress(done, total): called on the client as tasks finish.
    Returns the (H, W, 3) float32 image, bit-identical to renderer.render of the same scene
    and options, or (image, info) with return_info."""
    t_start = time.perf_counter()
    job = _Job(scene, options)  # SceneError: raised here, before any cluster or task
    with connect(client, scheduler, workers) as c:
        img, info = _render_job(c, job, tile_pixels, passes, retries, progress)
    info["wall_seconds"] = time.perf_counter() - t_start
    return (img, info) if return_info else img


def _render_job(c, job, tile_pixels, passes, retries, progress):
    tiles, sample_ranges = plan(job.npixels, job.samples, _nworkers(c), tile_pixels, passes)
    if job.adaptive:
        sample_ranges = [(0, job.samples)]  # rounds end where a pixel's sums say: no sample passes
    total = np.zeros((job.npixels, 3), np.int64)
    counts = np.zeros(job.npixels, np.int64)
    pending = [dict() for _ in tiles]  # per tile: finished passes not yet added
    next_pass = [0] * len(tiles)
    task_info = []

    def on_result(tag, result):
        t, p = tag
        sums, info = result
        task_info.append(info)
        pending[t][p] = sums
        p0, n = tiles[t]
        while next_pass[t] in pending[t]:  # a tile's passes are added in pass order
            r = pending[t].pop(next_pass[t])
            if job.adaptive:
                total[p0:p0 + n] += r[0][:, :3]
                counts[p0:p0 + n] += r[1]
            else:
                total[p0:p0 + n] += r
            next_pass[t] += 1

    bundle_future = _upload(c, [job.bundle])[job.bundle.digest]
    run = uuid.uuid4().hex[:12]
    futures = {}
    for t, (p0, n) in enumerate(tiles):
        for p, (s0, sc) in enumerate(sample_ranges):
            f = c.submit(_render_task, bundle_future, job.options, job.packed, job.nwarnings, p0, n, s0, sc,
                         key=f"rtcl-render-{run}-t{t}-p{p}", pure=False, retries=retries)
            futures[f] = (t, p)
    ntasks = len(futures)
    try:
        _gather(c, futures, on_result, progress, ntasks)
    finally:
        bundle_future.release()
    assert all(n == len(sample_ranges) for n in next_pass)
    if job.adaptive:
        img = adaptive_mean(total, counts, job.samples).reshape(job.height, job.width, 3)
    else:
        img = fix_mean(total, job.samples).reshape(job.height, job.width, 3)
    info = {
        "width": job.width, "height": job.height, "samples": job.samples,
        "tiles": len(tiles), "passes": len(sample_ranges), "tasks": ntasks, "workers": _nworkers(c),
        "tile_pixels": tiles[0][1], "scene_files": sorted(job.bundle.files), "scene_bytes": job.bundle.size,
        "diagnostics": job.diagnostics,
        "worker_warnings": sorted({w for i in task_info for w in i["warnings"]}),
        "worker_processes": len({(i["host"], i["pid"]) for i in task_info}),
        "setup_seconds": sum(i["setup_seconds"] for i in task_info),
        "build_seconds": sum(i["build_seconds"] for i in task_info),
        "render_seconds": sum(i["render_seconds"] for i in task_info),
    }
    return img, info


def map_renders(client, jobs, retries=DEFAULT_RETRIES, progress=None, return_info=False):
    """Renders each (scene, options) of `jobs` as one task on `client`'s cluster (a sweep:
    the tradeoff tool's points). Every scene is opened on the client first, so a scene error
    is raised before any task is sent; each distinct scene is uploaded once. Returns the
    (H, W, 3) float32 images in the order of `jobs` (each as renderer.render gives it), or
    (image, info) pairs with return_info (info, from the worker: setup_seconds (unpack and
    open the scene; ~0 when the worker has it open already), build_seconds (kernel build;
    ~0 when cached), build_cached (the program was already built in this worker process),
    render_seconds (the kernel launches), host, pid, warnings)."""
    prepared = [_Job(scene, options) for scene, options in jobs]
    uploads = _upload(client, [j.bundle for j in prepared])
    out = [None] * len(prepared)
    run = uuid.uuid4().hex[:12]
    futures = {}
    for i, j in enumerate(prepared):
        f = client.submit(_render_task, uploads[j.bundle.digest], j.options, j.packed, j.nwarnings,
                          0, j.npixels, 0, j.samples, key=f"rtcl-job-{run}-{i}", pure=False, retries=retries)
        futures[f] = i

    def on_result(i, result):
        sums, info = result
        j = prepared[i]
        if j.adaptive:
            img = adaptive_mean(sums[0][:, :3], sums[1], j.samples).reshape(j.height, j.width, 3)
        else:
            img = fix_mean(sums, j.samples).reshape(j.height, j.width, 3)
        out[i] = (img, info) if return_info else img

    try:
        _gather(client, futures, on_result, progress, len(prepared))
    finally:
        for f in uploads.values():
            f.release()
    return out


# ---------------------------------------------------------------------------
# Writing images (librt's writer: the same bytes as rt)

def write_image(path, img):
    """Writes (H, W, 3) float32 linear radiance as rt does (rtcl.save: format by extension; atomic)."""
    _save(path, img)


# ---------------------------------------------------------------------------
# Command line

USAGE = """usage: python -m rtcl.farm SCENE -d OUT [--scheduler ADDR | --workers N]
                        [--tile-pixels K] [--passes P] [--retries R] [-Q] [rt options...]

Renders SCENE on a Dask cluster and writes OUT as rt does (.bmp .ppm .png .pfm).
  -d, --dest FILE      the image to write
  --scheduler ADDR     a running dask scheduler (tcp://host:8786)
  --workers N          else: a local cluster of N worker processes (default: CPU count)
  --tile-pixels K      pixels per task (default: automatic, ~%d tasks per worker)
  --passes P           sample passes per tile (default: automatic)
  --retries R          re-runs of a failed task (default %d; a lost worker's tasks always re-run)
  -Q, --quiet          no progress bar
  -H, --help           this text
Every other option is rt's own (rt --help): -z W H, -r, -j, -h, -f, --seed, ...

exit status: 0 done; 1 render, cluster or write error; 2 usage, scene or input error
""" % (TASKS_PER_WORKER, DEFAULT_RETRIES)


class _Usage(Exception):
    pass


def _parse_args(argv):
    opts = {"scene": None, "dest": None, "scheduler": None, "workers": None, "tile_pixels": None,
            "passes": None, "retries": DEFAULT_RETRIES, "quiet": False, "help": False}
    valued = {"-d": "dest", "--dest": "dest", "-s": "scene", "--source": "scene", "--scheduler": "scheduler",
              "--workers": "workers", "--tile-pixels": "tile_pixels", "--passes": "passes", "--retries": "retries"}
    ints = {"workers": 1, "tile_pixels": 1, "passes": 1, "retries": 0}  # minimum values
    rt = []
    args = list(argv)
    if args and not args[0].startswith("-"):
        opts["scene"] = args.pop(0)
    i = 0
    while i < len(args):
        a = args[i]
        if a in ("-H", "--help"):
            opts["help"] = True
        elif a in valued:
            if i + 1 >= len(args):
                raise _Usage(f"option {a} needs a value")
            name, v = valued[a], args[i + 1]
            if name in ints:
                try:
                    v = int(v)
                except ValueError:
                    raise _Usage(f"option {a}: '{args[i + 1]}' is not an integer") from None
                if v < ints[name]:
                    raise _Usage(f"option {a}: must be >= {ints[name]}")
            opts[name] = v
            i += 1
        elif a in ("-Q", "--quiet"):
            opts["quiet"] = True
        elif a in ("-I", "--noninteractive"):
            pass
        else:
            rt.append(a)
        i += 1
    if opts["help"]:
        return opts, rt
    if opts["scene"] is None:
        raise _Usage("no scene (python -m rtcl.farm SCENE -d OUT ...)")
    if opts["dest"] is None:
        raise _Usage("no destination (-d OUT)")
    if opts["scheduler"] is not None and opts["workers"] is not None:
        raise _Usage("--scheduler and --workers exclude each other")
    return opts, rt


def _fmt_time(s):
    if s < 0 or s > 1e7:
        return "--:--"
    t = int(s + 0.5)
    return f"{t // 3600}:{t // 60 % 60:02d}:{t % 60:02d}" if t >= 3600 else f"{t // 60:02d}:{t % 60:02d}"


class ProgressBar:
    """rt's progress line for finished tasks, on stderr: \\r-updated on a terminal, else a line per 10%."""

    def __init__(self, stream=None, width=30):
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.width, self.start, self.last = width, time.perf_counter(), -100

    def __call__(self, done, total):
        pct = int(100 * done / total) if total else 100
        if not self.tty and pct < 100 and pct - self.last < 10:
            return
        self.last = pct
        el = time.perf_counter() - self.start
        eta = el * (total - done) / done if done else -1
        fill = int(self.width * done / total) if total else self.width
        bar = "#" * fill + "." * (self.width - fill)
        line = f"[{bar}] {pct:3d}%  {done}/{total} tasks  elapsed {_fmt_time(el)}  eta {_fmt_time(eta)}"
        if self.tty:
            self.stream.write("\r" + line + ("\n" if done == total else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    err = sys.stderr
    try:
        opts, rt_opts = _parse_args(argv)
    except _Usage as e:
        err.write(f"rtcl.farm: error: {e}\n\n{USAGE}")
        return 2
    if opts["help"]:
        sys.stdout.write(USAGE)
        return 0
    if not image_format_ok(opts["dest"]):
        err.write(f"rtcl.farm: error: unsupported image type '{opts['dest']}' (use .bmp, .ppm, .png or .pfm)\n")
        return 2
    if opts["quiet"]:
        rt_opts.append("-Q")
    try:
        job = _Job(opts["scene"], rt_opts)
    except SceneError as e:
        for d in e.diagnostics or [f"rt: error: {e}"]:
            err.write(d + "\n")
        return 2
    for d in job.diagnostics:
        err.write(d + "\n")
    quiet = opts["quiet"]
    try:
        with connect(None, opts["scheduler"], opts["workers"]) as c:
            nw = _nworkers(c)
            tiles, passes = plan(job.npixels, job.samples, nw, opts["tile_pixels"], opts["passes"])
            if not quiet:
                err.write(f"farm: {job.width}x{job.height}, {job.samples} samples per pixel, {len(tiles)} tiles x "
                          f"{len(passes)} passes = {len(tiles) * len(passes)} tasks on {nw} workers; scene "
                          f"{len(job.bundle.files)} files, {job.bundle.size} bytes\n")
            img, _ = _render_job(c, job, tiles[0][1], len(passes), opts["retries"],
                                 None if quiet else ProgressBar(err))
    except KeyboardInterrupt:
        err.write("rtcl.farm: interrupted\n")
        return 1
    except SceneError as e:  # the bundle did not open as the original did (should not happen)
        err.write(f"rtcl.farm: error: {e}\n")
        return 2
    except Exception as e:  # a task that failed past its retries, a lost scheduler, ...
        err.write(f"rtcl.farm: error: {type(e).__name__}: {e}\n")
        return 1
    try:
        write_image(opts["dest"], img)
    except OSError as e:
        err.write(f"rtcl.farm: error: {e}\n")
        return 1
    return 0


if __name__ == "__main__":
    # Tasks must refer to rtcl.farm's functions (importable on workers, with their
    # per-process caches), not to copies of this __main__ module's.
    from rtcl.farm import main as _main

    sys.exit(_main())

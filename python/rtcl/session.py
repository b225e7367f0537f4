"""A loaded scene: librt parses, links and packs it once; renders, camera moves
and option changes reuse it (and, for librt's own renders, one OpenCL device
and program). Python sees the same flattened arrays and kernel build options
that the rt binary uses."""
from __future__ import annotations

import ctypes
import dataclasses
import errno
import os
import re
import signal
import threading
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from ._lib import PROGRESS, RenderStats as _CStats, Source, SourceFile, lib
from .image import Render

PathLike = Union[str, "os.PathLike[str]"]
Vec3 = Tuple[float, float, float]

# "FILE:LINE:COL: error: TEXT", "FILE: error: TEXT" or "rt: error: TEXT" (host/util/diag.h)
_DIAG = re.compile(r"^(?P<file>.*?)(?::(?P<line>\d+):(?P<col>\d+))?: (?P<kind>error|warning): (?P<text>.*)$", re.S)


class SceneError(Exception):
    """The scene was rejected (rt's exit code 2).

    Attributes: ``filename``, ``line``, ``column`` of the first error (``None``
    where the message has no location), ``text`` (the message without the
    location) and ``diagnostics`` (every warning and error, as rt prints them)."""

    def __init__(self, message: str, diagnostics: Iterable[str] = (), filename: Optional[str] = None,
                 line: Optional[int] = None, column: Optional[int] = None, text: Optional[str] = None):
        super().__init__(message)
        self.message = message
        self.diagnostics = list(diagnostics)
        self.filename, self.line, self.column = filename, line, column
        self.text = text if text is not None else message

    @classmethod
    def _from_diag(cls, message: str, diagnostics: Iterable[str] = ()) -> "SceneError":
        m = _DIAG.match(message)
        if not m:
            return cls(message, diagnostics)
        f = m.group("file")
        line = int(m.group("line")) if m.group("line") else None
        col = int(m.group("col")) if m.group("col") else None
        return cls(message, diagnostics, filename=None if f == "rt" else f, line=line, column=col,
                   text=m.group("text"))


class SceneFileNotFoundError(SceneError, FileNotFoundError):
    """A file the scene needs (the scene itself or an included rayfile) does not exist:
    both a :class:`SceneError` (with the location that names it) and a ``FileNotFoundError``."""

    def __init__(self, *args: Any, **kwargs: Any):
        SceneError.__init__(self, *args, **kwargs)
        self.errno = errno.ENOENT
        self.strerror = os.strerror(errno.ENOENT)

    def __str__(self) -> str:
        return self.message


class OptionsError(SceneError, ValueError):
    """A render option was rejected (an unknown option, a value out of range): a
    ``ValueError`` (and, as rt's exit code 2, a :class:`SceneError`)."""


class RenderError(Exception):
    """Device or render failure (rt's exit code 1)."""


class ClosedSessionError(ValueError):
    """The session was closed: it holds no scene any more."""


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera as #camera writes it: eye, viewing direction, up vector
    and the half-height angle of the view in degrees."""

    eye: Vec3
    dir: Vec3
    up: Vec3
    half_angle: float


@dataclasses.dataclass(frozen=True)
class RenderStats:
    """What a render counted and timed (host/api/rt.h rt_render_stats).

    ``scene_loads`` and ``program_builds`` count over the session's life: a render
    after a camera move shows the same numbers as the one before."""

    rays: float
    shadow_rays: float
    camera_rays: float
    node_visits: float
    prim_tests: float
    max_node_visits: int
    max_prim_tests: int
    stack_overflows: float
    loop_limits: float
    render_seconds: float
    build_seconds: float
    build_cached: int
    launches: int
    interrupted: int
    accel_nodes: int
    accel_depth: int
    accel_stack: int
    accel_refs: int
    accel_bytes: float
    accel_build_seconds: float
    parse_seconds: float
    render_cpu_seconds: float
    tiles: int
    max_launch_seconds: float
    max_launch_samples: float
    error_mean: float
    error_max: float
    samples_mean: float
    samples_max: int
    accel_prims: int
    program: str  # which kernel program rendered and why (--kernel auto's decision)
    program_defines: str
    program_key: str  # its binary cache key ("" without the cache)
    program_generic: int  # it was a prebuilt program (the generic one or a bucket), not the scene's own
    build_running: int  # an interrupted render left a specialised build running
    scene_loads: int
    program_builds: int  # real builds over the session: loads from the binary cache are not counted
    program_kept: int  # the program was kept on the device from an earlier render: nothing built or loaded

    @classmethod
    def _from_c(cls, st: _CStats) -> "RenderStats":
        def value(name: str) -> Any:
            v = getattr(st, name)
            return v.decode(errors="replace") if isinstance(v, bytes) else v
        return cls(**{name: value(name) for name, _ in _CStats._fields_})


# Keyword options of rtcl.load / Session.set_options and the rt option each stands for.
# A value of True adds a switch, False leaves it out; size takes (width, height).
_VALUE_OPTIONS = {
    "depth": "--depth", "contribution": "--contribution", "jitter": "--jitter", "shadow_rays": "--shadow-rays",
    "blur_rays": "--blur-rays", "fisheye": "--fisheye", "light_radius": "--light-radius", "seed": "--seed",
    "sampler": "--sampler", "accel": "--accel", "octree_depth": "--octree-depth", "octree_leaf": "--octree-leaf",
    "kernel": "--kernel", "precision": "--precision", "device": "--device", "max_texels": "--max-texels",
    "max_scene_texels": "--max-scene-texels", "max_memory": "--max-memory", "target_error": "--target-error",
}
_SWITCH_OPTIONS = {"bump": "--bump", "color_shadows": "--color-shadows"}
OPTION_NAMES = ("width", "height", "size") + tuple(_VALUE_OPTIONS) + tuple(_SWITCH_OPTIONS)


def _options_argv(options: Dict[str, Any]) -> List[str]:
    """rt's command line for keyword options (see OPTION_NAMES)."""
    args: List[str] = []
    size = options.get("size")
    w, h = options.get("width"), options.get("height")
    if size is not None:
        if w is not None or h is not None:
            raise OptionsError("give size or width/height, not both")
        w, h = size
    if w is not None or h is not None:
        if w is None or h is None:
            raise OptionsError("width and height go together (or size=(width, height))")
        args += ["--size", str(int(w)), str(int(h))]
    for k, v in options.items():
        if k in ("size", "width", "height") or v is None:
            continue
        if k in _VALUE_OPTIONS:
            args += [_VALUE_OPTIONS[k], str(v)]
        elif k in _SWITCH_OPTIONS:
            if v:
                args.append(_SWITCH_OPTIONS[k])
        else:
            raise OptionsError(f"unknown option {k!r} (options: {', '.join(OPTION_NAMES)})")
    return args


class _Options:
    """An rt_options parsed by librt (opaque bytes) and the argv its strings point into."""

    def __init__(self, argv: Sequence[str]):
        self.argv = ["-I"] + [str(a) for a in argv]
        self._bytes = [a.encode() for a in self.argv]
        self._arr = (ctypes.c_char_p * len(self._bytes))(*self._bytes)
        self.buf = ctypes.create_string_buffer(lib.rt_options_size())
        lib.rt_options_default(self.buf)
        err = ctypes.create_string_buffer(2048)
        if lib.rt_options_parse(self.buf, len(self._bytes), self._arr, err, len(err)):
            msg = err.value.decode(errors="replace")
            raise OptionsError(msg, [f"rt: error: {msg}"], text=msg)


def _first_error(diagnostics: Sequence[str], fallback: str) -> str:
    return next((d for d in diagnostics if ": error: " in d), fallback)


def _scene_error(message: str, diagnostics: Sequence[str]) -> SceneError:
    missing = ("cannot open scene file" in message or "cannot open included rayfile" in message) and \
        message.endswith(os.strerror(errno.ENOENT))
    return (SceneFileNotFoundError if missing else SceneError)._from_diag(message, diagnostics)


class Session:
    """A scene loaded by librt, ready to render.

    ``rtcl.Session("scene.ray", "-z", 64, 48, "-r", 2)`` takes rt's own options;
    :func:`rtcl.load` takes keyword options and scene text too. Close it (or use
    ``with``) to free the scene; any use after :meth:`close` raises
    :class:`ClosedSessionError`.

    ``files={path: bytes}``: librt reads the scene and every file it includes or maps
    from this mapping, never from the disk, by the path it resolves for each (the keys
    :meth:`files` names; a path not there is a missing file); the size limits and texel
    budgets apply as to files on disk. ``keep_files=True`` keeps the bytes librt read,
    for :meth:`file_contents` (how rtcl.farm ships a scene)."""

    def __init__(self, scene: Optional[PathLike] = None, *options: Any, text: Optional[str] = None,
                 base_dir: Optional[PathLike] = None, files: Optional[Mapping[str, bytes]] = None,
                 keep_files: bool = False, **keywords: Any):
        self._h = ctypes.c_void_p()
        self._lock = threading.Lock()
        self.diagnostics: List[str] = []
        self._argv = [str(a) for a in options]
        self._keywords: Dict[str, Any] = {}
        opts = self._parse(self._argv, keywords)
        if (scene is None) == (text is None):
            raise TypeError("give a scene file or text=")
        src = Source()
        keep: List[Any] = []
        if files is not None:
            table = (SourceFile * max(1, len(files)))()
            for i, (name, data) in enumerate(files.items()):
                data = bytes(data)
                keep += [os.fsencode(name), data]
                table[i].path, table[i].len = keep[-2], len(data)
                table[i].data = ctypes.cast(ctypes.c_char_p(data), ctypes.c_void_p)
            keep.append(table)
            src.files, src.nfiles = table, len(files)
        src.keep_files = bool(keep_files)
        if scene is not None:
            path = os.fspath(scene)
            if files is None and not os.path.exists(path):
                raise SceneFileNotFoundError(f"{path}: error: cannot open scene file '{path}': "
                                             f"{os.strerror(errno.ENOENT)}", filename=path)
            keep.append(os.fsencode(path))
            src.path = keep[-1]
        else:
            data = text.encode() if isinstance(text, str) else bytes(text)
            keep.append(data)
            src.text, src.len = data, len(data)
            if base_dir is not None:
                keep.append(os.fsencode(os.fspath(base_dir)))
                src.base_dir = keep[-1]
        err = ctypes.create_string_buffer(8192)
        rc = lib.rt_session_open(ctypes.byref(self._h), opts.buf, ctypes.byref(src), err, len(err))
        if self._h:
            n = lib.rt_session_ndiag(self._h)
            self.diagnostics = [lib.rt_session_diag(self._h, i).decode(errors="replace") for i in range(n)]
        if rc:
            msg = _first_error(self.diagnostics, err.value.decode(errors="replace") or "scene error")
            self.close()
            raise _scene_error(msg, self.diagnostics)
        self._opts = opts
        self._keywords = dict(keywords)
        self._pyopencl: Optional[Tuple[Any, Any]] = None

    # ---- lifetime -----------------------------------------------------------------

    def _handle(self) -> ctypes.c_void_p:
        if not self._h:
            raise ClosedSessionError("the session is closed")
        return self._h

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called (or the scene did not load)."""
        return not self._h

    def close(self) -> None:
        """Frees the scene, the device and the program; later calls do nothing."""
        if self._h:
            lib.rt_session_close(self._h)
            self._h = ctypes.c_void_p()
        self._pyopencl = None

    def __enter__(self) -> "Session":
        self._handle()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    def __repr__(self) -> str:
        if not self._h:
            return "<rtcl.Session (closed)>"
        return f"<rtcl.Session {self.width}x{self.height}, {self.samples} samples a pixel>"

    # ---- options and camera ---------------------------------------------------------

    def _parse(self, argv: Sequence[str], keywords: Dict[str, Any]) -> _Options:
        return _Options(list(argv) + _options_argv(keywords))

    @property
    def options(self) -> Dict[str, Any]:
        """The keyword options given so far (rt's own options given as strings are in ``argv``)."""
        return dict(self._keywords)

    @property
    def argv(self) -> List[str]:
        """rt's command line for the current options (without -s and -d)."""
        self._handle()
        return self._opts.argv[1:]

    def set_options(self, **options: Any) -> None:
        """Changes render options (see :data:`OPTION_NAMES`: size or width/height, depth,
        jitter, shadow_rays, ...) keeping the loaded scene: nothing is parsed again, and
        the hierarchy is rebuilt only for light_radius, accel, octree_depth or octree_leaf.
        Raises ``ValueError`` (:class:`OptionsError`) for a bad option; the session is
        unchanged then."""
        h = self._handle()
        merged = {**self._keywords, **options}
        if "size" in options:
            merged.pop("width", None), merged.pop("height", None)
        elif "width" in options or "height" in options:
            merged.pop("size", None)
            w, h0 = self.width, self.height
            merged.setdefault("width", w), merged.setdefault("height", h0)
        opts = self._parse(self._argv, merged)
        err = ctypes.create_string_buffer(8192)
        with self._lock:
            if lib.rt_session_set_options(h, opts.buf, err, len(err)):
                msg = err.value.decode(errors="replace")
                raise OptionsError(msg, [msg], text=msg)
        self._opts, self._keywords = opts, merged

    @property
    def camera(self) -> Camera:
        """The camera renders use: the scene's, or the one given to :meth:`set_camera`."""
        h = self._handle()
        eye, d, up, ha = (ctypes.c_double * 3)(), (ctypes.c_double * 3)(), (ctypes.c_double * 3)(), ctypes.c_double()
        lib.rt_session_camera(h, eye, d, up, ctypes.byref(ha))
        return Camera(tuple(eye), tuple(d), tuple(up), ha.value)

    @camera.setter
    def camera(self, cam: Camera) -> None:
        self.set_camera(cam.eye, cam.dir, cam.up, cam.half_angle)

    def set_camera(self, eye: Sequence[float], dir: Sequence[float], up: Sequence[float],
                   half_angle: Optional[float] = None) -> None:
        """Moves the camera (as #camera: eye, viewing direction, up, half-height angle in
        degrees; by default the current angle) without loading the scene again. Raises
        ``ValueError`` for a zero direction or up vector, or parallel ones."""
        h = self._handle()
        if half_angle is None:
            half_angle = self.camera.half_angle
        vec = [(ctypes.c_double * 3)(*[float(x) for x in v]) for v in (eye, dir, up)]
        for v, name in zip((eye, dir, up), ("eye", "dir", "up")):
            if len(v) != 3:
                raise ValueError(f"{name} needs 3 numbers")
        with self._lock:
            if lib.rt_session_set_camera(h, vec[0], vec[1], vec[2], float(half_angle)):
                raise ValueError("degenerate camera: dir or up is zero, or they are parallel")

    # ---- what librt made of the scene -------------------------------------------------

    @property
    def width(self) -> int:
        """Image width in pixels."""
        w, h = ctypes.c_int(), ctypes.c_int()
        lib.rt_session_image_size(self._handle(), ctypes.byref(w), ctypes.byref(h))
        return w.value

    @property
    def height(self) -> int:
        """Image height in pixels."""
        w, h = ctypes.c_int(), ctypes.c_int()
        lib.rt_session_image_size(self._handle(), ctypes.byref(w), ctypes.byref(h))
        return h.value

    @property
    def samples(self) -> int:
        """Camera samples per pixel: max(1, j) * max(1, f) (f only with #focal_blur)."""
        return lib.rt_session_samples(self._handle())

    @property
    def warnings(self) -> List[str]:
        """The scene's warnings, as rt prints them."""
        self._handle()
        return [d for d in self.diagnostics if ": warning: " in d]

    @property
    def defines(self) -> str:
        """-D defines of the program specialised to the scene and these options: the
        features it needs."""
        return lib.rt_session_defines(self._handle()).decode()

    @property
    def build_options(self) -> str:
        """The full OpenCL build options (defines, -I kernel directory, -cl-std) of the
        program rtcl.renderer builds: the generic one (every feature; one program for any
        scene), or the specialised one with --kernel specialised."""
        return lib.rt_session_build_options(self._handle()).decode()

    @property
    def packet(self) -> int:
        """Camera rays a work-item of the program built with build_options (its RT_PACKET)."""
        return lib.rt_session_packet(self._handle())

    def files(self) -> List[str]:
        """Every file the scene read, once per path, in the order read: the scene file (not
        for text), its includes and the maps it opened, each by the path librt opened (an
        include's or map's path joined with the naming file's directory: the keys that
        ``files=`` looks up)."""
        h = self._handle()
        return [os.fsdecode(lib.rt_session_file(h, i)) for i in range(lib.rt_session_nfiles(h))]

    def file_contents(self) -> Dict[str, bytes]:
        """{path: bytes} of every file in :meth:`files`, the bytes librt read (of a map, the
        part its format needs), for a session opened with ``keep_files=True``:
        ``Session(path, *options, files=s.file_contents())`` opens the same scene from memory,
        anywhere. ``ValueError`` without ``keep_files``."""
        h = self._handle()
        out: Dict[str, bytes] = {}
        for i in range(lib.rt_session_nfiles(h)):
            ptr, size = ctypes.c_void_p(), ctypes.c_size_t()
            if lib.rt_session_file_data(h, i, ctypes.byref(ptr), ctypes.byref(size)):
                raise ValueError("the session did not keep its files' bytes (open it with keep_files=True)")
            out[os.fsdecode(lib.rt_session_file(h, i))] = ctypes.string_at(ptr, size.value) if size.value else b""
        return out

    @staticmethod
    def kernel_dir() -> str:
        """The directory librt reads the kernel sources from."""
        return lib.rt_session_kernel_dir().decode()

    @staticmethod
    def kernel_buffers() -> List[str]:
        """Names of the kernel's buffer arguments, in order."""
        return lib.rt_session_kernel_buffers().decode().split()

    def buffer(self, name: str) -> bytes:
        """The named device buffer as bytes (a copy); ``KeyError`` for an unknown name."""
        h = self._handle()
        ptr, size = ctypes.c_void_p(), ctypes.c_size_t()
        if lib.rt_session_buffer(h, name.encode(), ctypes.byref(ptr), ctypes.byref(size)):
            raise KeyError(name)
        return ctypes.string_at(ptr, size.value)

    def buffers(self) -> Dict[str, bytes]:
        """Every kernel buffer by name (copies)."""
        return {n: self.buffer(n) for n in self.kernel_buffers()}

    @property
    def adaptive(self) -> Tuple[float, int, int, bool]:
        """(target_error, round, min_rounds, moments): adaptive sampling (target 0: uniform; samples
        a round; rounds at least) and whether the kernel writes moments (error estimates)."""
        h = self._handle()
        t, r, m, mo = ctypes.c_double(), ctypes.c_int(), ctypes.c_int(), ctypes.c_int()
        lib.rt_session_adaptive(h, ctypes.byref(t), ctypes.byref(r), ctypes.byref(m), ctypes.byref(mo))
        return t.value, r.value, m.value, bool(mo.value)

    # ---- rendering ------------------------------------------------------------------

    def render_native_ex(self, tile: int = 0) -> Tuple[np.ndarray, np.ndarray, np.ndarray, RenderStats]:
        """As render_native, also each pixel's estimated standard error and samples ((H, W)
        float32 each; with moments, see adaptive): (img, error, samples, stats)."""
        h = self._handle()
        img = np.zeros((self.height, self.width, 3), np.float32)
        er = np.zeros((self.height, self.width), np.float32)
        sp = np.zeros((self.height, self.width), np.float32)
        stats = _CStats()
        err = ctypes.create_string_buffer(8192)
        with self._lock:
            lib.rt_session_set_tile(h, int(tile))
            lib.rt_session_set_row_order(h, 0)
            if lib.rt_session_render_ex(h, img.ctypes.data, er.ctypes.data, sp.ctypes.data, PROGRESS(), None, None,
                                        ctypes.byref(stats), err, len(err)):
                raise RenderError(err.value.decode(errors="replace"))
        return img, er, sp, RenderStats._from_c(stats)

    def render(self, progress: Optional[Callable[[int, int], Optional[bool]]] = None, *, tile: int = 0,
               row_order: bool = False) -> Render:
        """Renders through librt's OpenCL host code (the rt binary's), on the device the
        session opened at its first render; the program is chosen each render (``--kernel``,
        as rt does) and loaded from the binary cache once built. Returns a :class:`rtcl.Render` (``.image``: (H, W, 3)
        float32 linear radiance, ``.stats``: :class:`RenderStats`).

        progress(done, total) is called after each launch with the pixels finished; if it
        returns False the render stops after the launches in flight (``stats.interrupted``;
        unfinished pixels are black). Ctrl-C stops it the same way and then raises
        ``KeyboardInterrupt``. tile: pixels a launch (0: adaptive); row_order: launches in
        row-major order (as the interactive view)."""
        h = self._handle()
        img = np.zeros((self.height, self.width, 3), np.float32)
        stats = _CStats()
        err = ctypes.create_string_buffer(8192)
        stop = ctypes.c_int(0)
        failure: List[BaseException] = []

        def on_progress(user: Any, done: int, total: int, elapsed: float, rays: float) -> None:
            try:
                if progress is not None and progress(int(done), int(total)) is False:
                    stop.value = 1
            except BaseException as e:  # noqa: B036 -- raised again once librt returns
                failure.append(e)
                stop.value = 1

        interrupted = []

        def on_sigint(signum: int, frame: Any) -> None:
            interrupted.append(signum)
            stop.value = 1

        cb = PROGRESS(on_progress)
        old = None
        if threading.current_thread() is threading.main_thread():
            old = signal.signal(signal.SIGINT, on_sigint)
        try:
            with self._lock:
                lib.rt_session_set_tile(h, int(tile))
                lib.rt_session_set_row_order(h, 1 if row_order else 0)
                rc = lib.rt_session_render(h, img.ctypes.data, cb, None, ctypes.byref(stop), ctypes.byref(stats),
                                           err, len(err))
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)
        if failure:
            raise failure[0]
        if interrupted:
            raise KeyboardInterrupt
        if rc:
            raise RenderError(err.value.decode(errors="replace"))
        return Render(img, RenderStats._from_c(stats))

    def render_native(self, tile: int = 0, row_order: bool = False) -> Tuple[np.ndarray, RenderStats]:
        """:meth:`render` as a tuple (image, stats)."""
        r = self.render(tile=tile, row_order=row_order)
        return r.image, r.stats

    def _cl(self) -> Tuple[Any, Any]:
        """The session's pyopencl context and queue (rtcl.renderer with no ctx): made at
        first use, the same for every later render."""
        self._handle()
        if self._pyopencl is None:
            import pyopencl as cl

            ctx = cl.create_some_context(interactive=False)
            self._pyopencl = (ctx, cl.CommandQueue(ctx))
        return self._pyopencl

"""A loaded scene: librt parses, links and packs it; Python sees the same
flattened arrays and kernel build options that the rt binary uses."""
import ctypes

import numpy as np

from ._lib import RenderStats, lib


class SceneError(Exception):
    """The scene or the options were rejected (rt's exit code 2)."""

    def __init__(self, message, diagnostics=()):
        super().__init__(message)
        self.diagnostics = list(diagnostics)


class RenderError(Exception):
    """Device or render failure (rt's exit code 1)."""


def _argv(scene, options):
    args = ["-I", "-s", str(scene)] + [str(a) for a in options]
    arr = (ctypes.c_char_p * len(args))(*[a.encode() for a in args])
    return len(args), arr


class Session:
    """rtcl.Session("scene.ray", "-z", 64, 48, "-r", 2): the options are rt's own."""

    def __init__(self, scene, *options):
        argc, argv = _argv(scene, options)
        handle = ctypes.c_void_p()
        err = ctypes.create_string_buffer(8192)
        rc = lib.rt_session_open(ctypes.byref(handle), argc, argv, err, len(err))
        self._h = handle
        self.diagnostics = []
        if handle:
            n = lib.rt_session_ndiag(handle)
            self.diagnostics = [lib.rt_session_diag(handle, i).decode() for i in range(n)]
        if rc:
            msg = next((d for d in self.diagnostics if ": error: " in d), err.value.decode() or "scene error")
            self.close()
            raise SceneError(msg, self.diagnostics)
        w, h = ctypes.c_int(), ctypes.c_int()
        lib.rt_session_image_size(handle, ctypes.byref(w), ctypes.byref(h))
        self.width, self.height = w.value, h.value

    @property
    def samples(self):
        """Camera samples per pixel: max(1, j) * max(1, f) (f only with #focal_blur)."""
        return lib.rt_session_samples(self._h)

    @property
    def warnings(self):
        return [d for d in self.diagnostics if ": warning: " in d]

    @property
    def defines(self):
        """-D defines of the program specialised to the scene: the features it needs."""
        return lib.rt_session_defines(self._h).decode()

    @property
    def build_options(self):
        """Build options of the program rtcl.renderer builds: the generic one (every feature;
        one program for any scene), or the specialised one with --kernel specialised."""
        return lib.rt_session_build_options(self._h).decode()

    @property
    def packet(self):
        """Camera rays a work-item of the program built with build_options (its RT_PACKET)."""
        return lib.rt_session_packet(self._h)

    @staticmethod
    def kernel_dir():
        return lib.rt_session_kernel_dir().decode()

    @staticmethod
    def kernel_buffers():
        return lib.rt_session_kernel_buffers().decode().split()

    def buffer(self, name):
        """The named device buffer as bytes (a copy)."""
        ptr, size = ctypes.c_void_p(), ctypes.c_size_t()
        if lib.rt_session_buffer(self._h, name.encode(), ctypes.byref(ptr), ctypes.byref(size)):
            raise KeyError(name)
        return ctypes.string_at(ptr, size.value)

    def buffers(self):
        return {n: self.buffer(n) for n in self.kernel_buffers()}

    @property
    def adaptive(self):
        """(target_error, round, min_rounds, moments): adaptive sampling (target 0: uniform; samples
        a round; rounds at least) and whether the kernel writes moments (error estimates)."""
        t, r, m, mo = ctypes.c_double(), ctypes.c_int(), ctypes.c_int(), ctypes.c_int()
        lib.rt_session_adaptive(self._h, ctypes.byref(t), ctypes.byref(r), ctypes.byref(m), ctypes.byref(mo))
        return t.value, r.value, m.value, bool(mo.value)

    def render_native_ex(self, tile=0):
        """As render_native, also each pixel's estimated standard error and samples ((H, W)
        float32 each; with moments, see adaptive): (img, error, samples, stats)."""
        if tile:
            lib.rt_session_set_tile(self._h, int(tile))
        img = np.zeros((self.height, self.width, 3), np.float32)
        er = np.zeros((self.height, self.width), np.float32)
        sp = np.zeros((self.height, self.width), np.float32)
        stats = RenderStats()
        err = ctypes.create_string_buffer(8192)
        if lib.rt_session_render_ex(self._h, img.ctypes.data, er.ctypes.data, sp.ctypes.data, None, None, None,
                                    ctypes.byref(stats), err, len(err)):
            raise RenderError(err.value.decode())
        return img, er, sp, stats

    def render_native(self, tile=0, row_order=False):
        """Render through librt's own OpenCL host code; returns (H, W, 3) float32 and the stats.
        tile: pixels a launch (0: adaptive); row_order: launch in row-major order instead of
        runs spread over the image (what the interactive view uses)."""
        if tile:
            lib.rt_session_set_tile(self._h, int(tile))
        lib.rt_session_set_row_order(self._h, 1 if row_order else 0)
        img = np.zeros((self.height, self.width, 3), np.float32)
        stats = RenderStats()
        err = ctypes.create_string_buffer(8192)
        if lib.rt_session_render(self._h, img.ctypes.data, None, None, None, ctypes.byref(stats), err, len(err)):
            raise RenderError(err.value.decode())
        return img, stats

    def close(self):
        if self._h:
            lib.rt_session_close(self._h)
            self._h = ctypes.c_void_p()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

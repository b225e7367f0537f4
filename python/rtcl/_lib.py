"""ctypes binding to librt (the C host): options, parser, packer, feature
analysis, renders. Python never re-parses a scene; it reads librt's arrays.

librt is looked for in $RTCL_LIB, then inside the installed package
(rtcl/lib/librt.so, with the kernel sources in rtcl/kernels), then in the
build tree this package sits in (../../build/librt.so)."""
from __future__ import annotations

import ctypes
import os
import pathlib

PACKAGE = pathlib.Path(__file__).resolve().parent
ROOT = PACKAGE.parents[1]


def _find_library() -> str:
    env = os.environ.get("RTCL_LIB")
    candidates = [env] if env else []
    candidates += [str(PACKAGE / "lib" / "librt.so"), str(ROOT / "build" / "librt.so")]
    for c in candidates:
        if c and os.path.exists(c):
            return c
    raise OSError("librt.so not found: install rtcl (pip install .), build rt (./setup.sh) or set RTCL_LIB")


def _use_packaged_kernels() -> None:
    """An installed rtcl carries its kernel sources; librt reads them from $RT_KERNEL_DIR
    (host/cl/program.c), which the user may still set to another directory."""
    kernels = PACKAGE / "kernels"
    if (kernels / "render.cl").exists() and not os.environ.get("RT_KERNEL_DIR"):
        os.environ["RT_KERNEL_DIR"] = str(kernels)


class RenderStats(ctypes.Structure):
    """host/api/rt.h rt_render_stats (its size is checked against librt's at load)."""

    _fields_ = [
        ("rays", ctypes.c_double),
        ("shadow_rays", ctypes.c_double),
        ("camera_rays", ctypes.c_double),
        ("node_visits", ctypes.c_double),
        ("prim_tests", ctypes.c_double),
        ("max_node_visits", ctypes.c_uint),
        ("max_prim_tests", ctypes.c_uint),
        ("stack_overflows", ctypes.c_double),
        ("loop_limits", ctypes.c_double),
        ("render_seconds", ctypes.c_double),
        ("build_seconds", ctypes.c_double),
        ("build_cached", ctypes.c_int),
        ("launches", ctypes.c_int),
        ("interrupted", ctypes.c_int),
        ("accel_nodes", ctypes.c_int),
        ("accel_depth", ctypes.c_int),
        ("accel_stack", ctypes.c_int),
        ("accel_refs", ctypes.c_int),
        ("accel_bytes", ctypes.c_double),
        ("accel_build_seconds", ctypes.c_double),
        ("parse_seconds", ctypes.c_double),
        ("render_cpu_seconds", ctypes.c_double),
        ("tiles", ctypes.c_int),
        ("max_launch_seconds", ctypes.c_double),
        ("max_launch_samples", ctypes.c_double),
        ("error_mean", ctypes.c_double),
        ("error_max", ctypes.c_double),
        ("samples_mean", ctypes.c_double),
        ("samples_max", ctypes.c_int),
        ("accel_prims", ctypes.c_int),
        ("program", ctypes.c_char * 512),
        ("program_defines", ctypes.c_char * 2048),
        ("program_key", ctypes.c_char * 20),
        ("program_generic", ctypes.c_int),
        ("build_running", ctypes.c_int),
        ("scene_loads", ctypes.c_int),
        ("program_builds", ctypes.c_int),
        ("program_kept", ctypes.c_int),
    ]


class SourceFile(ctypes.Structure):
    """host/api/rt.h rt_source_file: a file given in memory, by the path librt resolves."""

    _fields_ = [
        ("path", ctypes.c_char_p),
        ("data", ctypes.c_void_p),
        ("len", ctypes.c_size_t),
    ]


class Source(ctypes.Structure):
    """host/api/rt.h rt_source: a scene file, or text with a base directory; optionally
    every file read from memory, and the bytes read kept."""

    _fields_ = [
        ("path", ctypes.c_char_p),
        ("text", ctypes.c_char_p),
        ("len", ctypes.c_size_t),
        ("base_dir", ctypes.c_char_p),
        ("files", ctypes.POINTER(SourceFile)),
        ("nfiles", ctypes.c_size_t),
        ("keep_files", ctypes.c_int),
    ]


PROGRESS = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_double, ctypes.c_double)


def _load() -> ctypes.CDLL:
    _use_packaged_kernels()
    lib = ctypes.CDLL(_find_library())
    P, I, S, Z = ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t
    D3 = ctypes.POINTER(ctypes.c_double)
    sig = {
        "rt_options_size": (Z, []),
        "rt_options_default": (None, [P]),
        "rt_options_parse": (I, [P, I, ctypes.POINTER(S), S, Z]),
        "rt_render_stats_size": (Z, []),
        "rt_session_open": (I, [ctypes.POINTER(P), P, ctypes.POINTER(Source), S, Z]),
        "rt_session_set_options": (I, [P, P, S, Z]),
        "rt_session_close": (None, [P]),
        "rt_session_ndiag": (I, [P]),
        "rt_session_diag": (S, [P, I]),
        "rt_session_nfiles": (I, [P]),
        "rt_session_file": (S, [P, I]),
        "rt_session_file_data": (I, [P, I, ctypes.POINTER(P), ctypes.POINTER(Z)]),
        "rt_session_defines": (S, [P]),
        "rt_session_build_options": (S, [P]),
        "rt_session_packet": (I, [P]),
        "rt_session_kernel_dir": (S, []),
        "rt_session_kernel_buffers": (S, []),
        "rt_session_buffer": (I, [P, S, ctypes.POINTER(P), ctypes.POINTER(Z)]),
        "rt_session_render": (I, [P, P, PROGRESS, P, P, ctypes.POINTER(RenderStats), S, Z]),
        "rt_session_render_ex": (I, [P, P, P, P, PROGRESS, P, P, ctypes.POINTER(RenderStats), S, Z]),
        "rt_session_adaptive": (None, [P, ctypes.POINTER(ctypes.c_double), ctypes.POINTER(I), ctypes.POINTER(I),
                                        ctypes.POINTER(I)]),
        "rt_session_set_tile": (None, [P, I]),
        "rt_session_set_row_order": (None, [P, I]),
        "rt_session_camera": (None, [P, D3, D3, D3, D3]),
        "rt_session_set_camera": (I, [P, D3, D3, D3, ctypes.c_double]),
        "rt_launch_stride": (ctypes.c_long, [ctypes.c_long, ctypes.c_long]),
        "rt_launch_count": (ctypes.c_long, [ctypes.c_long, ctypes.c_long, ctypes.c_long]),
        "rt_launch_pixel": (ctypes.c_long, [ctypes.c_long, ctypes.c_long, ctypes.c_long, ctypes.c_long]),
        "rt_stats_rows": (ctypes.c_long, [ctypes.c_long, ctypes.c_long, I]),
        "rt_fix_bits": (I, [I]),
        "rt_adaptive_count": (ctypes.c_long, [I]),
        "rt_session_image_size": (None, [P, ctypes.POINTER(I), ctypes.POINTER(I)]),
        "rt_session_samples": (I, [P]),
        "rt_expr_eval": (ctypes.c_double, [S, ctypes.c_double]),
        "rt_image_write": (I, [S, I, I, P, S, Z]),
        "rt_image_format_from_path": (I, [S]),
    }
    for name, (res, args) in sig.items():
        if hasattr(lib, name):
            f = getattr(lib, name)
            f.restype, f.argtypes = res, args
    if lib.rt_render_stats_size() != ctypes.sizeof(RenderStats):
        raise ImportError(f"librt's rt_render_stats is {lib.rt_render_stats_size()} bytes, rtcl's "
                          f"{ctypes.sizeof(RenderStats)}: librt and rtcl come from different versions")
    return lib


lib = _load()

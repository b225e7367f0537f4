"""ctypes binding to librt (the C host): options, parser, packer, feature
analysis. Python never re-parses a scene; it reads librt's arrays."""
import ctypes
import os
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _find_library():
    env = os.environ.get("RTCL_LIB")
    candidates = [env] if env else []
    candidates += [str(ROOT / "build" / "librt.so")]
    for c in candidates:
        if c and os.path.exists(c):
            return c
    raise OSError("librt.so not found: build rt first (./setup.sh) or set RTCL_LIB")


class RenderStats(ctypes.Structure):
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
    ]


def _load():
    lib = ctypes.CDLL(_find_library())
    P, I, S = ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p
    sig = {
        "rt_session_open": (I, [ctypes.POINTER(P), I, ctypes.POINTER(S), S, ctypes.c_size_t]),
        "rt_session_close": (None, [P]),
        "rt_session_ndiag": (I, [P]),
        "rt_session_diag": (S, [P, I]),
        "rt_session_defines": (S, [P]),
        "rt_session_build_options": (S, [P]),
        "rt_session_packet": (I, [P]),
        "rt_session_kernel_dir": (S, []),
        "rt_session_kernel_buffers": (S, []),
        "rt_session_buffer": (I, [P, S, ctypes.POINTER(P), ctypes.POINTER(ctypes.c_size_t)]),
        "rt_session_render": (I, [P, P, P, P, P, ctypes.POINTER(RenderStats), S, ctypes.c_size_t]),
        "rt_session_render_ex": (I, [P, P, P, P, P, P, P, ctypes.POINTER(RenderStats), S, ctypes.c_size_t]),
        "rt_session_adaptive": (None, [P, ctypes.POINTER(ctypes.c_double), ctypes.POINTER(I), ctypes.POINTER(I),
                                        ctypes.POINTER(I)]),
        "rt_session_set_tile": (None, [P, I]),
        "rt_session_set_row_order": (None, [P, I]),
        "rt_launch_stride": (ctypes.c_long, [ctypes.c_long, ctypes.c_long]),
        "rt_launch_count": (ctypes.c_long, [ctypes.c_long, ctypes.c_long, ctypes.c_long]),
        "rt_launch_pixel": (ctypes.c_long, [ctypes.c_long, ctypes.c_long, ctypes.c_long, ctypes.c_long]),
        "rt_stats_rows": (ctypes.c_long, [ctypes.c_long, ctypes.c_long, I]),
        "rt_fix_bits": (I, [I]),
        "rt_session_image_size": (None, [P, ctypes.POINTER(I), ctypes.POINTER(I)]),
        "rt_session_samples": (I, [P]),
        "rt_expr_eval": (ctypes.c_double, [S, ctypes.c_double]),
    }
    for name, (res, args) in sig.items():
        if hasattr(lib, name):
            f = getattr(lib, name)
            f.restype, f.argtypes = res, args
    return lib


lib = _load()

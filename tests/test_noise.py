"""Procedural-texture building blocks (extensions.md 2, 3 and 8.5): Perlin
noise, gradients and summation expressions, on the host (librt, C double),
on the device (kernels/pattern.cl, float, through one small test kernel)
and in an independent float64 numpy implementation (tests/maps_ref.py).

Tolerances: host C and numpy compute the same double operations in a
different order: 1e-12. The device computes in float32: the cell offsets
and fades of a point with coordinates up to ~40 carry relative errors of a
few 1e-7, through gradients of size <= ~3 and a few lerps, so 1e-5 absolute
(measured worst ~1e-6). Expressions: float32 math functions (a few ulps)
on arguments of size ~10: 1e-5 relative + 1e-6 absolute.
"""
import ctypes
import math

import numpy as np
import pyopencl as cl
import pytest

import maps_ref as mr
import rtcl
from rtcl._lib import lib
from rtutil import ROOT, run_rt

lib.rt_noise1.restype = lib.rt_noise2.restype = lib.rt_noise3.restype = lib.rt_noise4.restype = ctypes.c_double
lib.rt_noise1.argtypes = [ctypes.c_double]
lib.rt_noise2.argtypes = [ctypes.c_double] * 2
lib.rt_noise3.argtypes = [ctypes.c_double] * 3
lib.rt_noise4.argtypes = [ctypes.c_double] * 4
lib.rt_pattern_value.restype = ctypes.c_double
lib.rt_pattern_value.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_char_p,
                                 ctypes.POINTER(ctypes.c_double)]
HOST_NOISE = {1: lib.rt_noise1, 2: lib.rt_noise2, 3: lib.rt_noise3, 4: lib.rt_noise4}

DEV_TOL = 1e-5

# summation functions: host (rt_expr_eval) and device (the kernel's stack machine over the packed program) must agree
EXPRS = [
    "x", "abs(x)", "-x^2", "1-abs(x)^2", "sin(x*8.0)", "cos(3*x)+tan(x/2)", "sqrt(abs(x))", "exp(x)-1",
    "log(abs(x)+1)", "floor(x*4)/4", "fract(x*3)", "min(x,0.2)+max(x,-0.1)", "pow(abs(x),1.5)",
    "clamp(x*2,-0.5,0.75)", "2^3^x", "-(x-1)*(x+1)/(2+x)",
]

KERNELS = r"""
#include "real.h"
#include "layout.h"
#include "pattern.cl"

__kernel void noise_k(int dim, __global const float4 *p, __global float *out)
{
    int i = get_global_id(0);
    float4 q = p[i];
    out[i] = dim == 1 ? noise1(q.x) : dim == 2 ? noise2(q.x, q.y) : dim == 3 ? noise3(q.x, q.y, q.z)
                                                                    : noise4(q.x, q.y, q.z, q.w);
}

__kernel void expr_k(int e, __global const int4 *code, __global const float *x, __global float *out)
{
    int i = get_global_id(0);
    out[i] = pattern_fn(code, e, x[i]);
}

__kernel void grad_k(__global const float4 *keys, int first, int n, __global const float *t, __global float4 *out)
{
    int i = get_global_id(0);
    float3 c = gradient_lookup(keys + first, n, t[i]);
    out[i] = (float4)(c, 0);
}

__kernel void pattern_k(__global const rt_dev_pattern *pats, __global const float4 *keys, __global const int4 *code,
                        int k, __global const float4 *p, __global float4 *out)
{
    int i = get_global_id(0);
    float3 q = p[i].xyz;
    float3 c = pattern_color(pats + k, keys, code, q);
    out[i] = (float4)(c, pattern_value(pats + k, code, q));
}
"""


def _scene_text(exprs, grad=None):
    lines = ["#version HMCCS155FALL2005", "#camera 0 0 5  0 0 -1  0 1 0  30"]
    if grad:
        lines.append("#grad_begin -n g -- " + "  ".join(" ".join(map(str, k)) for k in grad) + " #grad_end")
    for i, e in enumerate(exprs):
        pf = f" -pf {e}" if e else ""
        pg = " -pg g" if grad else ""
        lines.append(f"#material -n m{i} -p -po 3 -pp 0.6 -ps 1.7 -pa 0.3{pf}{pg} -- "
                     "0 0 0  1 1 1  0 0 0  0 0 0  0 0 1")
        lines.append(f"#sphere -m m{i} -t -- {i} 0 0  0.4")
    lines.append("#rayfile_end")
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def expr_session(tmp_path_factory):
    path = tmp_path_factory.mktemp("noise") / "exprs.ray"
    path.write_text(_scene_text(EXPRS))
    s = rtcl.Session(path, "-z", 8, 8)
    yield s
    s.close()


def _code(session):
    """The scene's packed -pf programs (kernels/layout.h RT_PF_OP_*), an int32 (n, 4) array."""
    return np.frombuffer(session.buffer("pf_code"), np.int32).reshape(-1, 4).copy()


@pytest.fixture(scope="module")
def program(cl_context):
    """The test kernels (no expression is compiled in: they are data)."""
    opts = ["-cl-std=CL1.2", "-I", str(ROOT / "kernels")]
    prg = cl.Program(cl_context, KERNELS).build(options=opts)

    class Kernels:  # each kernel retrieved once
        pass

    k = Kernels()
    for name in ("noise_k", "expr_k", "grad_k", "pattern_k"):
        setattr(k, name, cl.Kernel(prg, name))
    return k


def _run(queue, knl, n, *args, out_dtype=np.float32, out_width=1):
    ctx = queue.context
    mf = cl.mem_flags
    cargs = []
    for a in args:
        if isinstance(a, np.ndarray):
            cargs.append(cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a)))
        else:
            cargs.append(a)
    out = np.empty((n, out_width) if out_width > 1 else n, out_dtype)
    ob = cl.Buffer(ctx, mf.WRITE_ONLY, out.nbytes)
    knl(queue, (n,), None, *cargs, ob)
    cl.enqueue_copy(queue, out, ob)
    queue.finish()
    return out


def _device_noise(queue, program, pts):
    p4 = np.zeros((len(pts), 4), np.float32)
    p4[:, :pts.shape[1]] = pts
    return _run(queue, program.noise_k, len(pts), np.int32(pts.shape[1]), p4).astype(np.float64)


def _host_noise(pts):
    f = HOST_NOISE[pts.shape[1]]
    return np.array([f(*map(float, q)) for q in pts])


def _points(dim, n, lo, hi, seed):
    # float32-representable points, so every implementation sees the same input
    return np.random.default_rng(seed).uniform(lo, hi, (n, dim)).astype(np.float32).astype(np.float64)


# -- noise ---------------------------------------------------------------------


def test_perlin_reference_value():
    """Perlin's own ImprovedNoise.java: noise(3.14, 42, 7) = 0.13691995878400012."""
    assert lib.rt_noise3(3.14, 42, 7) == pytest.approx(0.13691995878400012, abs=1e-15)
    assert mr.noise(3.14, 42, 7) == pytest.approx(0.13691995878400012, abs=1e-15)


@pytest.mark.parametrize("dim", [1, 2, 3, 4])
def test_noise_host_numpy_device_agree(cl_queue, program, dim):
    pts = _points(dim, 400, -40, 40, dim)
    want = mr.noise(*pts.T)
    assert np.abs(_host_noise(pts) - want).max() < 1e-12
    assert np.abs(_device_noise(cl_queue, program, pts) - want).max() < DEV_TOL
    assert want.std() > 0.1  # a real signal, not a constant


# fixed points and their values from the numpy implementation (regression anchors: a change of the
# algorithm, the table or the gradient sets shows here even if host and device change together)
FIXED = {
    1: ([(0.5,), (-3.25,), (17.8,)], None),
    2: ([(0.5, 0.5), (-3.25, 1.75), (17.8, -9.1)], None),
    3: ([(0.5, 0.5, 0.5), (-3.25, 1.75, 2.5), (17.8, -9.1, 0.3)], None),
    4: ([(0.5, 0.5, 0.5, 0.5), (-3.25, 1.75, 2.5, -0.75), (17.8, -9.1, 0.3, 4.4)], None),
}


@pytest.mark.parametrize("dim", [1, 2, 3, 4])
def test_noise_fixed_points(cl_queue, program, dim):
    pts = np.array(FIXED[dim][0], np.float32).astype(np.float64)
    want = mr.noise(*pts.T)
    assert np.allclose(_host_noise(pts), want, atol=1e-12, rtol=0)
    assert np.allclose(_device_noise(cl_queue, program, pts), want, atol=DEV_TOL, rtol=0)
    assert np.abs(want).max() > 0.01


@pytest.mark.parametrize("dim", [1, 2, 3, 4])
def test_noise_zero_at_lattice_points(cl_queue, program, dim):
    pts = np.random.default_rng(10 + dim).integers(-300, 300, (200, dim)).astype(np.float64)
    assert np.all(_host_noise(pts) == 0)
    assert np.all(_device_noise(cl_queue, program, pts) == 0)
    assert np.all(mr.noise(*pts.T) == 0)


@pytest.mark.parametrize("dim", [1, 2, 3, 4])
def test_noise_range_and_continuity(cl_queue, program, dim):
    """Values in [-1, 1]; along lines through many cells, neighbouring samples 1e-3 apart differ by
    < 0.01 (the noise's slope is bounded by a few units: no jump at cell faces)."""
    rng = np.random.default_rng(20 + dim)
    n, h = 2000, 1e-3
    starts = rng.uniform(-20, 20, (4, dim))
    dirs = rng.normal(size=(4, dim))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    s = np.arange(n) * h
    for a, d in zip(starts, dirs):
        pts = a + s[:, None] * d  # a 2-unit segment: crosses several cell faces
        host = _host_noise(pts)
        dev = _device_noise(cl_queue, program, pts.astype(np.float32).astype(np.float64))
        for v in (host, dev):
            assert v.min() >= -1 and v.max() <= 1
            assert np.abs(np.diff(v)).max() < 0.01
    big = _points(dim, 3000, -1000, 1000, 30 + dim)
    for v in (_host_noise(big), _device_noise(cl_queue, program, big)):
        assert v.min() >= -1 and v.max() <= 1


def test_noise_non_finite_is_zero(cl_queue, program):
    pts = np.array([[np.inf, 0.5, 0.5], [0.5, -np.inf, 0.5], [np.nan, 0.1, 0.2]])
    assert np.all(_host_noise(pts) == 0)
    assert np.all(_device_noise(cl_queue, program, pts) == 0)


# -- gradients -----------------------------------------------------------------


def _grad_session(tmp_path, keys):
    path = tmp_path / "grad.ray"
    path.write_text(_scene_text([None], grad=keys))
    return rtcl.Session(path, "-z", 8, 8)


def _device_gradient(queue, program, session, t):
    pats = np.frombuffer(session.buffer("patterns"), np.int32).reshape(-1, 8)
    first, n = int(pats[0, 4]), int(pats[0, 5])
    keys = np.frombuffer(session.buffer("gradients"), np.float32).reshape(-1, 4).copy()
    t = np.asarray(t, np.float32)
    out = _run(queue, program.grad_k, len(t), keys, np.int32(first), np.int32(n), t, out_width=4)
    return out[:, :3].astype(np.float64)


def test_gradient_manual_example(cl_queue, program, tmp_path):
    """ray manual: 0 -> black, 0.25 -> medium blue, 0.5 -> bright blue, 0.75 -> blue-green, 1 -> green;
    clamped to the end colours outside the keys."""
    keys = [(0.0, 0, 0, 0), (0.5, 0, 0, 1), (1.0, 0, 1, 0)]
    with _grad_session(tmp_path, keys) as s:
        got = _device_gradient(cl_queue, program, s, [0, 0.25, 0.5, 0.75, 1.0, -5, 9, 0.1])
    want = [(0, 0, 0), (0, 0, 0.5), (0, 0, 1), (0, 0.5, 0.5), (0, 1, 0), (0, 0, 0), (0, 1, 0), (0, 0, 0.2)]
    assert np.allclose(got, want, atol=1e-6)
    assert np.allclose(mr.gradient(keys, [0.25, 0.75]), [(0, 0, 0.5), (0, 0.5, 0.5)])


def test_gradient_sorts_keys_and_makes_hard_steps(cl_queue, program, tmp_path):
    # out of order; two entries at 0.5 (the later one, blue, applies from 0.5 on); a key below zero
    keys = [(1.0, 1, 1, 1), (0.5, 0, 1, 0), (-0.5, 1, 0, 0), (0.5, 0, 0, 1)]
    t = np.array([-1, -0.5, 0.0, 0.49, 0.5, 0.51, 0.75, 1.0, 2.0])
    with _grad_session(tmp_path, keys) as s:
        got = _device_gradient(cl_queue, program, s, t)
    want = mr.gradient(keys, t)
    assert np.allclose(got, want, atol=1e-5)
    assert np.allclose(want[4], (0, 0, 1)) and np.allclose(want[3], (0.01, 0.99, 0), atol=1e-9)
    assert np.allclose(want[6], (0.5, 0.5, 1))
    assert np.allclose(want[0], (1, 0, 0)) and np.allclose(want[-1], (1, 1, 1))


def test_default_gradient_is_grey_ramp(cl_queue, program, expr_session):
    pats = np.frombuffer(expr_session.buffer("patterns"), np.int32).reshape(-1, 8)
    keys = np.frombuffer(expr_session.buffer("gradients"), np.float32).reshape(-1, 4)
    first, n = pats[0, 4], pats[0, 5]
    assert n == 2 and np.array_equal(keys[first:first + 2], [[-1, 0, 0, 0], [1, 1, 1, 1]])


# -- expressions -------------------------------------------------------------------


def test_expressions_host_and_device_agree(cl_queue, program, expr_session):
    x = np.random.default_rng(5).uniform(-1, 1, 500).astype(np.float32)
    x = np.concatenate([x, np.float32([0, 1, -1, 0.5, -0.5])])
    pats = np.frombuffer(expr_session.buffer("patterns"), np.int32).reshape(-1, 8)
    ids = pats[:, 6]
    assert len(set(ids)) == len(EXPRS)  # all distinct, one program each
    code = _code(expr_session)
    for e, k in zip(EXPRS, ids):
        dev = _run(cl_queue, program.expr_k, len(x), np.int32(k), code, x).astype(np.float64)
        host = np.array([lib.rt_expr_eval(e.encode(), float(v)) for v in x])
        assert np.all(np.isfinite(host)), e
        assert np.allclose(dev, host, rtol=1e-5, atol=1e-6), (e, np.abs(dev - host).max())
    # spot checks of the grammar (8.5): ^ above unary minus, right-associative
    assert lib.rt_expr_eval(b"-x^2", 3.0) == -9.0
    assert lib.rt_expr_eval(b"2^3^x", 2.0) == 2.0**9
    assert lib.rt_expr_eval(b"fract(x*3)", 0.5) == 0.5


def test_identical_expressions_share_code(tmp_path):
    path = tmp_path / "same.ray"
    path.write_text(_scene_text(["abs(x)", "abs(x)", "sin(x)", "abs(x)"]))
    with rtcl.Session(path, "-z", 8, 8) as s:
        code = _code(s)
        ids = np.frombuffer(s.buffer("patterns"), np.int32).reshape(-1, 8)[:, 6]
    # postfix programs: x abs end, x sin end (kernels/layout.h RT_PF_OP_X 2, _ABS 9, _SIN 10, _END 0)
    assert list(ids) == [0, 0, 3, 0]
    assert code[:, 0].tolist() == [2, 9, 0, 2, 10, 0]


def test_no_pattern_code_unless_used(tmp_path):
    """-p without any shape taking a map from it: no pattern code, no expression in the kernel."""
    path = tmp_path / "unused.ray"
    path.write_text(_scene_text(["abs(x)"]).replace(" -t --", " --"))
    with rtcl.Session(path, "-z", 8, 8, "--kernel", "specialised") as s:
        assert "RT_PATTERN" not in s.defines and "RT_TEXTURE" not in s.defines


@pytest.mark.parametrize("expr, why", [
    ("x+", "expected"), ("foo(x)", "foo"), ("min(x)", "min"), ("(x", ")"), ("x y", None), ("2*y", "y"),
    ("clamp(x,1)", "clamp"), ("", None),
])
def test_bad_expression_is_a_scene_error(tmp_path, expr, why):
    path = tmp_path / "bad.ray"
    text = _scene_text(["abs(x)"]).replace("-pf abs(x)", f"-pf {expr}" if expr else "-pf")
    path.write_text(text)
    line = next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith("#material"))
    r = run_rt("-I", "-Q", "-s", path, "-d", tmp_path / "o.ppm", "-z", 8, 8)
    assert r.returncode == 2, r.stderr
    assert f"{path}:{line}:" in r.stderr and "error" in r.stderr, r.stderr
    if why:
        assert why in r.stderr
    assert not (tmp_path / "o.ppm").exists()


# -- the octave sum ---------------------------------------------------------------


@pytest.mark.parametrize("expr, octaves, pers, scale, offset", [
    (None, 3, 0.5, 1.0, 0.0), ("abs(x)", 4, 0.6, 1.7, 0.3), ("sin(x*8.0)", 1, 0.5, 2.5, -1.0),
])
def test_pattern_value_host_numpy_device(cl_queue, program, tmp_path, expr, octaves, pers, scale, offset):
    keys = [(-1, 0, 0, 0), (0, 1, 0.5, 0), (1, 1, 1, 1)]
    text = _scene_text([expr], grad=keys).replace("-po 3 -pp 0.6 -ps 1.7 -pa 0.3",
                                                 f"-po {octaves} -pp {pers} -ps {scale} -pa {offset}")
    path = tmp_path / "pat.ray"
    path.write_text(text)
    with rtcl.Session(path, "-z", 8, 8) as s:
        pats = np.frombuffer(s.buffer("patterns"), np.int32).reshape(-1, 8).copy()
        keysb = np.frombuffer(s.buffer("gradients"), np.float32).reshape(-1, 4).copy()
        code = _code(s)
    pts = _points(3, 300, -3, 3, 7)
    p4 = np.zeros((len(pts), 4), np.float32)
    p4[:, :3] = pts
    dev = _run(cl_queue, program.pattern_k, len(pts), pats, keysb, code, np.int32(0), p4, out_width=4).astype(np.float64)
    f = {None: None, "abs(x)": np.abs, "sin(x*8.0)": lambda v: np.sin(v * 8.0)}[expr]
    want = mr.pattern_value(pts, octaves, pers, scale, offset, f)
    host = np.array([lib.rt_pattern_value(octaves, pers, scale, offset, expr.encode() if expr else None,
                                          (ctypes.c_double * 3)(*p)) for p in pts])
    assert np.abs(host - want).max() < 1e-12
    assert np.abs(dev[:, 3] - want).max() < 8 * DEV_TOL  # sin(8x) amplifies noise errors 8x
    assert np.abs(dev[:, :3] - mr.gradient(keys, want)).max() < 8 * DEV_TOL
    assert want.std() > 0.02

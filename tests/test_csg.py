"""CSG objects (extensions.md 5, kernels/csg.cl) against the float64 reference of tests/csg_reference.py.

The kernel side is rt's own: scenes are RAY text packed by librt (rtcl.Session), and a
probe kernel compiled from render.cl (with the session's build options and buffers; its
arguments and scene setup are copied from rt_render) calls scene_intersect for given
rays, returning t, the primitive hit, the unit normal and the ray's loop-bound count.
Images come from the real rt_render kernel (rtcl.renderer).

Tolerances:
- hit masks (and the member hit) are compared on "certain" rays: those whose reference
  answer (miss, or the same member with t and normal nearly equal) does not change when
  the direction is turned by DELTA = 1e-4 rad (1/100 of the ray spacing of the 48 x 48
  views here) four ways. The others lie within that of a silhouette, an edge or a seam,
  where float rounding may decide either way. Their share is bounded (MAX_UNCERTAIN:
  1 %; measured at most 0.69 %, small_1e-3, the others 0.09-0.39 %: the share depends on
  the scene and the reference only, so the margin is for the reference's rounding
  elsewhere), and a test fails if the object hardly shows (under 5 % of the rays).
  Crossings within GROUP = 4e-6 of the length scale are one event, in rt and in the
  reference (a sliver of solid thinner than that along the ray is not seen); "certain"
  also asks that halving or doubling GROUP changes nothing. Where another member crosses
  the ray within 1e-6 of the length scale of the hit (coincident faces) which member comes
  first is a tie: the member and its normal are not compared there, t is.
- depth: |t - t_ref| |d| <= K_T float ulps of the length scale L = |o| + t |d| + the
  hit member's size (its farthest bounding point from the origin), divided by the
  cosine of the incidence (floored at 0.05); K_T = 16. Measured worst: about 1 ulp.
- normal: the unit normal pointing out of the resulting solid; dot with the reference's
  >= 1 - 1e-3 (the hit-point error over the curvature radius is far below that).
"""
import os
import re
import subprocess

import numpy as np
import pytest

cl = pytest.importorskip("pyopencl")

import rtcl
from rtcl import renderer
from conftest import KERNELS
from csg_reference import (GROUP, Tree, box, camera_rays, cone, csg, cylinder, group, sphere, torus, triangle,
                           write_ray)
from rtutil import ROOT, RT, run_rt

EPS32 = float(np.finfo(np.float32).eps)
K_T = 16
DELTA = 1e-4
MAX_UNCERTAIN = 0.01
W = H = 24
GENERIC = ("--kernel", "generic")  # one kernel for every scene here (the loop-bound define aside)


# ---------------------------------------------------------------- the probe kernel

def _probe_source():
    # the scene's buffers and scene_t as rt_render sets them up (RT_SCENE_ARGS,
    # RT_SCENE_MAKE in render.cl); its stats are per lane (a camera-ray packet),
    # the probe's are one ray's
    return """#include "render.cl"
__kernel void csg_probe(RT_SCENE_ARGS, int nrays, __global const float *rays, __global float *out)
{
    int gid = get_global_id(0);
    if (gid >= nrays) return;
    stats_t st = {0, 0, 0, 0, 0, 0, 0, 0};
    RT_SCENE_MAKE(S);
    S.loop_limit = &st.loop_limit;
    __global const float *r = rays + 8 * gid;
    real3 o = (real3)(r[0], r[1], r[2]), d = (real3)(r[3], r[4], r[5]);
    hit_t h;
    bool b = scene_intersect(&S, o, d, (real)r[6], (real)r[7], &h, &st);
    __global float *w = out + 8 * gid;
    w[0] = b ? (float)h.t : INFINITY;
    w[1] = b ? (float)h.prim : -1.0f;
    w[2] = b ? (float)h.n.x : 0.0f;
    w[3] = b ? (float)h.n.y : 0.0f;
    w[4] = b ? (float)h.n.z : 0.0f;
    w[5] = (float)st.loop_limit;
    w[6] = (float)st.tests;
    w[7] = 0.0f;
}
"""


class Probe:
    def __init__(self, ctx, queue):
        self.ctx, self.queue = ctx, queue
        self.src = _probe_source()
        self.programs = {}

    def program(self, build_options):
        if build_options not in self.programs:
            prg = cl.Program(self.ctx, self.src).build(options=build_options)
            self.programs[build_options] = prg
            # the same program holds rt_render: let rtcl.renderer use it rather than build another
            renderer._programs[(self.ctx.int_ptr, build_options)] = prg
        return self.programs[build_options]

    def run(self, session, O, D, tmin=0.0, tmax=np.inf):
        prg = self.program(session.build_options)
        n = len(O)
        rays = np.zeros((n, 8), np.float32)
        rays[:, 0:3], rays[:, 3:6], rays[:, 6], rays[:, 7] = O, D, tmin, tmax
        mf = cl.mem_flags
        bufs = [cl.Buffer(self.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.frombuffer(session.buffer(b), np.uint8))
                for b in session.kernel_buffers()]
        rb = cl.Buffer(self.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=rays)
        out = np.empty((n, 8), np.float32)
        ob = cl.Buffer(self.ctx, mf.WRITE_ONLY, out.nbytes)
        k = cl.Kernel(prg, "csg_probe")
        k(self.queue, (-(-n // 64) * 64,), (64,), *bufs, np.int32(n), rb, ob)
        cl.enqueue_copy(self.queue, out, ob)
        self.queue.finish()
        return out


@pytest.fixture(scope="module")
def probe(cl_context, cl_queue):
    return Probe(cl_context, cl_queue)


def open_scene(tmp_path, objects, *options, name="s.ray", **kw):
    path = tmp_path / name
    path.write_text(write_ray(objects, **kw))
    s = rtcl.Session(path, "-z", W, H, *GENERIC, *options)
    assert s.warnings == [], s.warnings
    return s


# ---------------------------------------------------------------- comparison

def _shifted(D, basis, delta=DELTA):
    r, u = basis
    out = []
    for v in (r, -r, u, -u):
        d2 = D + delta * v
        out.append(d2 / np.linalg.norm(d2, axis=1)[:, None])
    return out


def certain_mask(tree, O, D, basis, tmin=0.0, skip=0.0, delta=DELTA):
    """Rays whose reference answer is the same when turned by delta four ways, and when the
    grouping of near crossings into one event (GROUP) is halved or doubled."""
    t0, id0, n0, near0 = tree.trace(O, D, tmin, skip=skip)
    ok = np.ones(len(O), bool)
    others = [tree.trace(O, d2, tmin, skip=skip) for d2 in _shifted(D, basis, delta)]
    others += [tree.trace(O, D, tmin, skip=skip, group=g) for g in (GROUP / 2, GROUP * 2)]
    for t1, id1, n1, near1 in others:
        # where members cross together (coincident faces) which one is reported is a tie
        same = ((id1 == id0) | near0 | near1) & (np.isinf(t0) == np.isinf(t1))
        hit = np.isfinite(t0)
        with np.errstate(invalid="ignore"):
            same &= ~hit | ((np.abs(t1 - t0) <= 1e-3 * (1 + np.abs(t0))) & (np.einsum("ij,ij->i", n0, n1) > 0.99))
        ok &= same
    return ok


def compare(tree, out, O, D, basis=None, tmin=0.0, skip=0.0, prim_base=1, certain=None, label="", delta=DELTA):
    """Asserts agreement on the certain rays; returns the share of uncertain ones and the
    largest depth error in ulps of the length scale (times the cosine)."""
    t_ref, id_ref, n_ref, near = tree.trace(O, D, tmin, skip=skip)
    if certain is None:
        certain = certain_mask(tree, O, D, basis, tmin, skip, delta)
    t, prim, n = out[:, 0].astype(float), out[:, 1].astype(int), out[:, 2:5].astype(float)
    assert np.all(np.isfinite(out[:, 1:])) and not np.isnan(out[:, 0]).any(), "NaN from the kernel"
    assert np.all(out[:, 5] == 0), f"{label}: loop bound reached on {int((out[:, 5] > 0).sum())} rays"
    hit_ref, hit = np.isfinite(t_ref), np.isfinite(t)
    bad = certain & (hit != hit_ref)
    assert not bad.any(), f"{label}: hit masks differ on {bad.sum()} certain rays, e.g. ray {np.nonzero(bad)[0][:5]}"
    both = certain & hit & hit_ref
    member = both & ~near
    wrong = member & (prim - prim_base != id_ref)
    assert not wrong.any(), f"{label}: other member hit on {wrong.sum()} rays, e.g. {np.nonzero(wrong)[0][:5]}"
    dl = np.linalg.norm(D, axis=1)
    sizes = np.array([m.size() for m in tree.members])
    msize = np.where(id_ref >= 0, sizes[np.maximum(id_ref, 0)], 0)
    L = np.linalg.norm(O, axis=1) + np.where(hit_ref, t_ref, 0) * dl + msize
    cosi = np.abs(np.einsum("ij,ij->i", n_ref, D)) / dl
    tol = K_T * EPS32 * L / np.maximum(cosi, 0.05)
    with np.errstate(invalid="ignore"):
        err = np.where(both, np.abs(t - t_ref) * dl, 0)
    assert np.all(err <= tol), f"{label}: depth off by {np.max(err / np.where(both, tol, 1)):.2f} x tolerance"
    dots = np.einsum("ij,ij->i", n, n_ref)
    assert np.all(dots[member] >= 1 - 1e-3), f"{label}: normal off, min dot {dots[member].min()}"
    return 1 - certain.mean(), (err / (EPS32 * L / np.maximum(cosi, 0.05)))[both].max(initial=0)


CAM = ((0.5, -7.5, 3.2), (-0.06, 7.5, -3.0), (0, 0, 1), 14)


def check_scene(tmp_path, probe, objects, camera=CAM, label="", n=48, delta=DELTA):
    s = open_scene(tmp_path, objects, camera=camera)
    tree = Tree(objects[0])
    O, D, basis = camera_rays(camera[0], camera[1], camera[2], camera[3], n, n)
    out = probe.run(s, O, D)
    unc, ulps = compare(tree, out, O, D, basis, label=label, delta=delta)
    assert unc < MAX_UNCERTAIN, f"{label}: {unc:.1%} of the rays are uncertain"
    hit_share = np.isfinite(out[:, 0]).mean()
    assert hit_share > 0.05, f"{label}: the object is barely in view ({hit_share:.1%})"
    return s, tree, unc, ulps


# ---------------------------------------------------------------- operators

T1 = [("translate", 0.1, 0.2, 1.0), ("rotate", 33, 0.3, 0.2, 1), ("scale", 1.1, 0.9, 1.2)]
T2 = [("rotate", -21, 1, 0.4, 0.2)]

OPERATOR_CASES = {
    "union_sphere_box": csg("union", sphere((0, 0, 0), 0.9), group(T2, box((0.6, 0.2, 0.3), (1.1, 1.3, 0.9), "b"))),
    "intersection_box_sphere": csg("intersection", box((0, 0, 0), (1.6, 1.6, 1.6)), sphere((0, 0, 0), 1.05, "b")),
    "difference_cylinder_sphere": csg("difference", cylinder((0, 0, -0.8), 0.9, 1.6),
                                      sphere((0.3, -0.6, 0.4), 0.7, "b")),
    "difference_cone_box": csg("difference", cone((0, 0, -0.9), 1.0, 1.9), group(T2, box((0.2, -0.5, 0), (0.8, 0.9, 0.8), "b"))),
    "difference_torus_box": csg("difference", torus((0, 0, 0), 0.9, 0.35), box((0.6, -0.6, 0), (1.2, 1.2, 1.0), "b")),
    "xor_sphere_box": csg("xor", sphere((0, 0, 0), 0.9), box((0.5, -0.5, 0.4), (1.0, 1.0, 1.0), "b")),
    "inv_in_intersection": csg("intersection", box((0, 0, 0), (1.8, 1.4, 1.4)), csg("inv", sphere((0, -0.7, 0.5), 0.8, "b"))),
    "inv_alone": csg("inv", torus((0, 0, 0), 0.8, 0.3)),
    "open_cylinder_minus_sphere": csg("difference", cylinder((0, 0, -0.7), 0.8, 1.4, closed=False),
                                      sphere((0, 0, 0.7), 0.5, "b")),
    "nested_groups": csg("difference",
                         csg("union", group([("scale", 1, 1, 0.6)], sphere((0, 0, 0), 1.0)), torus((0, 0, 0.4), 0.9, 0.25, "c")),
                         csg("intersection", cylinder((0, -0.3, -1), 0.5, 2, m="b"),
                             group([("rotate", 90, 1, 0, 0)], cone((0, 0, -1.5), 1.8, 3.0, m="b")))),
}


@pytest.mark.parametrize("name", list(OPERATOR_CASES))
def test_operator_against_reference(tmp_path, probe, name):
    check_scene(tmp_path, probe, [group(T1, OPERATOR_CASES[name])], label=name)


# ---------------------------------------------------------------- stability

R360 = [("rotate", 360, 0.2, 0.3, 1)]  # not exactly the identity in float: faces equal only up to rounding
COINCIDENT = {
    # A - B with B sharing five of A's faces (x = 1, y = +-0.5, z = +-0.5): the half x < 0 remains
    "difference": csg("difference", box((0, 0, 0), (2, 1, 1)), box((0.5, 0, 0), (1, 1, 1), "b")),
    "difference_rounded": csg("difference", box((0, 0, 0), (2, 1, 1)), group(R360, box((0.5, 0, 0), (1, 1, 1), "b"))),
    # A n B sharing those faces: B remains, its shared faces drawn
    "intersection": csg("intersection", box((0, 0, 0), (2, 1, 1)), group(R360, box((0.5, 0, 0), (1, 1, 1), "b"))),
    # a cylinder minus a shorter one sharing its top cap, and a sphere minus a box face through its centre
    "cylinders": csg("difference", cylinder((0, 0, -0.6), 0.8, 1.2), cylinder((0, 0, 0), 0.5, 0.6, m="b")),
}


T3 = [("translate", 0.2, 0, 0.8), ("rotate", -40, 0.1, 0.2, 1)]  # shows the cut faces x = 0 to the camera


@pytest.mark.parametrize("name", list(COINCIDENT))
def test_coincident_faces(tmp_path, probe, name):
    """No film where faces coincide and nothing remains, no hole where a coincident face remains."""
    s, tree, unc, _ = check_scene(tmp_path, probe, [group(T3, COINCIDENT[name])], label=name)
    assert unc < MAX_UNCERTAIN


def _tangent_rays(eye, c, r, n):
    """Rays from eye exactly tangent to the sphere |p - c| = r (in float64, then rounded to float32)."""
    e = np.asarray(eye, float) - c
    dist = np.linalg.norm(e)
    w = -e / dist
    a = np.cross(w, [0.3, 0.1, 1.0])
    a /= np.linalg.norm(a)
    b = np.cross(w, a)
    ang = np.sqrt(dist * dist - r * r) / dist  # cos of the half angle of the tangent cone
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.1
    D = ang * w + np.sqrt(1 - ang * ang) * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b)
    D = D.astype(np.float32).astype(float)
    O = np.broadcast_to(np.asarray(eye, float), D.shape).astype(np.float32).astype(float)
    return O, D, (a, b, w)


GRAZING = {
    # union: a ray grazing the sphere goes on to the box behind it
    "union": (csg("union", sphere((0, 0, 0), 1.0), box((0, 2.5, 0), (4, 1, 4), "b")), (0.2, -6, 0.3)),
    # difference seen from inside the box: the ray grazes the removed sphere and must still leave the box
    "difference_from_inside": (csg("difference", box((0, 0, 0), (8, 8, 8), "b"), sphere((0, 0, 0), 1.0)), (0.2, -3, 0.3)),
    # intersection: grazing the sphere is the silhouette of the whole object
    "intersection": (csg("intersection", sphere((0, 0, 0), 1.0), torus((0, 0, 0), 0.8, 0.5, "b")), (0.2, -6, 0.3)),
}


@pytest.mark.parametrize("name", list(GRAZING))
def test_grazing_rays(tmp_path, probe, name):
    """Rays tangent to a member (to float32 rounding): each finds what the reference finds for the
    same ray or for it turned by 1e-7 into or past the member (t within 2e-3 of the length scale:
    a ray 3e-7 inside a unit sphere has a chord of 8e-4), never a hole or a NaN."""
    obj, eye = GRAZING[name]
    s = open_scene(tmp_path, [obj], camera=(eye, (0, 1, 0), (0, 0, 1), 20))
    tree = Tree(obj)
    O, D, (a, b, w) = _tangent_rays(eye, np.zeros(3), 1.0, 400)
    out = probe.run(s, O, D)
    assert not np.isnan(out).any() and np.all(out[:, 5] == 0)
    t = out[:, 0].astype(float)
    answers = [tree.trace(O, D)]  # the float32 ray itself passes within 1e-7 of the tangent, either side
    toward = -(D - np.einsum("ij,j->i", D, w)[:, None] * w)  # points from the ray toward the sphere's axis
    toward /= np.linalg.norm(toward, axis=1)[:, None]
    for k in (-1, 1):  # turned by 1e-7 toward / away from the sphere: float32 decides within that
        answers.append(tree.trace(O, D + k * 1e-7 * toward))
    dl = np.linalg.norm(D, axis=1)
    tol = 2e-3 * (np.linalg.norm(O, axis=1) + np.where(np.isfinite(t), t, 0))
    ok = np.zeros(len(O), bool)
    for tr, idr, _, _ in answers:
        same_miss = np.isinf(tr) & np.isinf(t)
        with np.errstate(invalid="ignore"):
            same_hit = np.isfinite(tr) & np.isfinite(t) & (np.abs(tr - t) * dl <= tol) & (out[:, 1] - 1 == idr)
        ok |= same_miss | same_hit
    assert ok.all(), f"{(~ok).sum()} grazing rays found neither answer, e.g. {np.nonzero(~ok)[0][:5]}"
    if name != "intersection":  # something lies behind: every grazing ray must find a surface
        assert np.isfinite(t).all()


def test_rays_starting_on_a_surface(tmp_path, probe):
    """Origins exactly on the top face of A and on the removed sphere B of A - B (as float32 rounds
    them), directions into and out of the solid: each finds the reference's next boundary, the
    surface it starts on excepted (rt skips hits within its tolerance of the origin)."""
    obj = csg("difference", box((0, 0, 0), (2, 2, 2)), sphere((0.2, -0.1, 1.0), 0.6, "b"))
    s = open_scene(tmp_path, [obj])
    tree = Tree(obj)
    rng = np.random.default_rng(5)
    n = 600
    xy = rng.uniform(-0.95, 0.95, (n, 2))
    on_face = np.column_stack([xy, np.ones(n)])
    on_face = on_face[np.hypot(xy[:, 0] - 0.2, xy[:, 1] + 0.1) > 0.65]
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    u[:, 2] = -np.abs(u[:, 2])  # the part of the sphere inside the box
    on_sphere = np.array([0.2, -0.1, 1.0]) + 0.6 * u
    O = np.vstack([on_face, on_sphere]).astype(np.float32).astype(float)
    D = rng.normal(size=O.shape)
    D = (D / np.linalg.norm(D, axis=1)[:, None]).astype(np.float32).astype(float)
    start = np.concatenate([np.full(len(on_face), 1), np.full(len(on_sphere), 2)])  # the prim started on
    out = probe.run(s, O, D)
    # A ray leaving its surface at a grazing angle may re-find it at t up to a few ulps of the
    # length scale over cos(incidence) (the root's error), beyond rt's skip: that self-hit is
    # allowed (it is the surface's own rounding, as for any primitive), and must be rare.
    L = np.linalg.norm(O, axis=1) + 1.0
    cosi = np.abs(np.einsum("ij,ij->i", out[:, 2:5], D))
    selfhit = (out[:, 1] == start) & (out[:, 0] <= K_T * EPS32 * L / np.maximum(cosi, 1e-3))
    assert selfhit.mean() < 0.01
    a = np.cross(D, [0.3, 0.2, 1.0])
    a /= np.linalg.norm(a, axis=1)[:, None]
    b = np.cross(D, a)
    certain = np.ones(len(O), bool)
    t0, id0, _, _ = tree.trace(O, D, skip=1e-5)
    for d2 in (D + 1e-4 * a, D - 1e-4 * a, D + 1e-4 * b, D - 1e-4 * b):
        t1, id1, _, _ = tree.trace(O, d2, skip=1e-5)
        with np.errstate(invalid="ignore"):
            certain &= (id1 == id0) & ((np.isinf(t0) & np.isinf(t1)) | (np.abs(t1 - t0) < 1e-3))
    unc, _ = compare(tree, out, O, D, certain=certain & ~selfhit, skip=1e-5, label="on-surface")
    assert unc < MAX_UNCERTAIN  # measured 0.61 %
    assert np.isfinite(out[:, 0]).mean() > 0.3  # many of them do hit something


def _deep_tree():
    """Eight CSG levels, every operator, operands on both sides, two-node operands (evaluation
    order swapped), transforms on the way, 9 members."""
    x = sphere((0, 0, 0), 1.0)
    x = csg("union", x, box((0.6, 0, 0.5), (0.8, 0.8, 0.8), "b"))
    x = csg("difference", x, group([("rotate", 30, 0, 0, 1)], cylinder((0, 0, -2), 0.3, 4, m="c")))
    x = csg("intersection", box((0.2, 0, 0.2), (1.9, 1.9, 1.6)), x)
    x = csg("xor", x, torus((0, 0, -0.6), 0.8, 0.2, "c"))
    x = csg("difference", x, csg("union", sphere((-0.7, -0.7, 0.5), 0.35, "b"), cone((0.5, -0.8, -1), 0.4, 1.2, m="b")))
    x = csg("inv", csg("inv", x))
    x = csg("union", csg("union", sphere((-0.9, 0.3, -0.7), 0.3, "c"), sphere((0.9, 0.6, -0.7), 0.25, "b")), x)
    return group(T1, x)


def test_deeply_nested_tree(tmp_path, probe):
    s, tree, unc, _ = check_scene(tmp_path, probe, [_deep_tree()], label="depth 8")
    assert len(tree.members) == 9
    nodes = np.frombuffer(s.buffer("csg_nodes"), np.int32).reshape(-1, 8)
    assert len(nodes) == 10 and np.any(nodes[:, 0] & 8)  # RT_CSG_SWAP: the deeper operand evaluated first


SCALES = {
    # a pit 1e-3 of the box's size, seen through a narrow camera aimed at it
    "small_1e-3": (csg("difference", box((0, 0, 0), (2, 2, 2)),
                       csg("union", sphere((0.1, -0.05, 1.0), 1e-3, "b"), sphere((0.1, -1.0, 0.3), 1e-3, "c"))),
                   ((0.1, -3.0, 3.2), (0.0, 2.95, -2.2), (0, 0, 1), 0.03), 1e-7),
    "small_whole": (csg("difference", box((0, 0, 0), (2, 2, 2)),
                        csg("union", sphere((0.1, -0.05, 1.0), 1e-3, "b"), sphere((0.1, -1.0, 0.3), 1e-3, "c"))),
                    CAM, DELTA),
    # a sphere 1e3 times the box's size cuts it nearly flat (intersection) or carves it (difference)
    "large_1e3_intersection": (csg("intersection", box((0, 0, 0), (2, 2, 2)), sphere((0, 0, -2000 + 0.4), 2000, "b")),
                               CAM, DELTA),
    "large_1e3_difference": (csg("difference", box((0, 0, 0), (2, 2, 2)), sphere((0.3, 0, 1000.5), 1000, "b")),
                             CAM, DELTA),
}


@pytest.mark.parametrize("name", list(SCALES))
def test_scale_ratios(tmp_path, probe, name):
    obj, cam, delta = SCALES[name]
    check_scene(tmp_path, probe, [obj], camera=cam, label=name, delta=delta)


# ---------------------------------------------------------------- the loop bound

def _stats_loops(stderr):
    m = re.search(r"loop bounds reached (\d+)", stderr)
    assert m, stderr
    return int(m.group(1))


def test_loop_bound_is_counted_never_silent(tmp_path):
    """scenes/csg.ray never reaches its bound (2 per convex member, 4 per torus, + 2); with the
    bound forced down to 2 (RT_TEST_CSG_LOOP, a test hook of host/api/features.c) the rays
    through the die (21 pips: many re-casts) reach it and --stats reports them."""
    scene = ROOT / "scenes" / "csg.ray"
    out = tmp_path / "o.pfm"
    r = run_rt("-I", "-Q", "-s", scene, "-d", out, "-z", 40, 30, "--stats")
    assert r.returncode == 0, r.stderr
    assert _stats_loops(r.stderr) == 0
    env = dict(os.environ, RT_TEST_CSG_LOOP="2", POCL_WORK_GROUP_SPECIALIZATION="0")
    r = subprocess.run([str(RT), "-I", "-Q", "-s", str(scene), "-d", str(out), "-z", "40", "30", "--stats"],
                       capture_output=True, text=True, env=env, timeout=300, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stderr
    assert _stats_loops(r.stderr) > 0  # the cap is a frame value: the same program


def test_loop_bound_in_the_probe(tmp_path, probe):
    """The per-ray count: an intersection of five spheres in a row needs four re-casts on the
    axis; within the bound (12) none is counted."""
    obj = csg("intersection", csg("intersection", sphere((0, -0.4, 0), 1), sphere((0, -0.2, 0), 1)),
              csg("intersection", sphere((0, 0, 0), 1), csg("intersection", sphere((0, 0.2, 0), 1), sphere((0, 0.4, 0), 1))))
    s = open_scene(tmp_path, [obj])
    tree = Tree(obj)
    O = np.array([[0.0, -5, 0], [0.01, -5, 0.02]])
    D = np.array([[0.0, 1, 0], [0, 1, 0.0]])
    out = probe.run(s, O, D)
    t_ref, id_ref, _, _ = tree.trace(O, D)
    assert np.allclose(out[:, 0], t_ref, atol=1e-5) and np.all(out[:, 1] - 1 == id_ref)
    assert np.all(out[:, 5] == 0)


# ---------------------------------------------------------------- images, shading

STABILITY_SCENES = {**{f"coincident_{k}": [group(T3, v)] for k, v in COINCIDENT.items()},
                    "deep": [_deep_tree()], **{f"scale_{k}": [v[0]] for k, v in SCALES.items()},
                    **{f"grazing_{k}": [v[0]] for k, v in GRAZING.items()}}


def test_stability_scenes_render_finite(tmp_path, cl_context, cl_queue, probe):
    """Through the real rt_render (shadows, a mirror-ish specular material, -r 2): no NaN or inf, no
    loop bound reached, the object visible."""
    mats = {"a": "0.2 0.1 0.1  0.8 0.3 0.2  0.4 0.4 0.4  0 0 0  0.5 0 1",
            "b": "0.1 0.1 0.2  0.2 0.4 0.8  0.5 0.5 0.5  0 0 0  0.5 0.5 1.4",
            "c": "0.1 0.2 0.1  0.3 0.8 0.3  0.3 0.3 0.3  0 0 0  0.5 0 1"}
    for name, objs in STABILITY_SCENES.items():
        s = open_scene(tmp_path, objs, "-r", 2, name=f"{name}.ray", materials=mats,
                       lights=("#light_point -- 1 1 1  -3 -6 6  1 0 0", "#light_dir -- 0.5 0.5 0.5  0.3 0.5 -1"))
        probe.program(s.build_options)
        img, st = renderer.render(s, cl_context, cl_queue)
        assert np.isfinite(img).all(), name
        assert st[:, 7].sum() == 0, name  # RT_STAT_LOOP_LIMIT
        assert np.abs(img - np.asarray([0.1, 0.1, 0.1], np.float32)).max() > 0.05, name


GLASS = {"glass": "0 0 0  0.9 0.95 1  0.15 0.15 0.15  0 0 0  0.9 0.85 1.5",
         "mirror": "0 0 0  0.05 0.05 0.05  0.8 0.8 0.8  0 0 0  0.9 0 1",
         "red": "0.3 0 0  0.8 0.1 0.1  0 0 0  0 0 0  0 0 1",
         "floor": "0.2 0.2 0.2  0.7 0.7 0.7  0 0 0  0 0 0  0 0 1",
         "a": "0.2 0.1 0.1  0.8 0.3 0.2  0.3 0.3 0.3  0 0 0  0.5 0 1"}
ROOM = [triangle((-6, -6, -1), (6, -6, -1), (6, 6, -1), "floor"), triangle((-6, -6, -1), (6, 6, -1), (-6, 6, -1), "floor"),
        box((-1.2, 2.5, 0), (0.6, 0.6, 2), "red"), group([("translate", 2, 1.5, 0), ("rotate", 30, 0, 0, 1)],
                                                         box((0, 0, 0), (0.1, 1.6, 1.6), "mirror"))]
FAR = csg("union", sphere((0, 60, 40), 0.1, "a"), group([]))  # out of view: keeps the kernel's defines equal


@pytest.mark.parametrize("variant", ["inv_inv", "intersection_big_box", "union_self"])
def test_csg_object_shades_like_its_solid(tmp_path, cl_context, cl_queue, probe, variant):
    """A glass sphere as a CSG object that is the sphere itself renders as the plain sphere:
    refraction in and out (the normal's side decides entering), its coloured shadow (-k),
    its reflection in a mirror and the reflections on it, through prim_hit like any object."""
    ball = sphere((0, 0, 0.2), 1.0, "glass")
    wrapped = {"inv_inv": csg("inv", csg("inv", ball)),
               "intersection_big_box": csg("intersection", box((0, 0, 0), (30, 30, 30), "red"), ball),
               "union_self": csg("union", ball, sphere((0, 0, 0.2), 0.5, "red"))}[variant]
    cam = ((0.3, -7, 2.5), (0, 7, -2.6), (0, 0, 1), 22)
    lights = ("#light_point -- 1 1 1  -3 -5 6  1 0 0",)
    imgs = []
    for k, obj in enumerate((ball, wrapped)):
        s = open_scene(tmp_path, ROOM + [obj, FAR], "-r", 5, "-k", name=f"g{k}.ray", camera=cam, lights=lights,
                       materials=GLASS)
        probe.program(s.build_options)
        img, st = renderer.render(s, cl_context, cl_queue)
        assert st[:, 7].sum() == 0
        imgs.append(img)
    diff = np.abs(imgs[0] - imgs[1]).max(axis=2)
    # equal but for rounding where a ray grazes a surface: nearly every pixel within 1e-3
    assert np.mean(diff > 1e-3) < 0.01 and diff.mean() < 1e-3, (np.mean(diff > 1e-3), diff.mean())


def test_triangles_have_no_inside(tmp_path, probe):
    """A triangle contains nothing; it shows where the tree depends on it: in an intersection
    only inside the other operand (a disk cut from it), in a union only outside it."""
    tri = triangle((-2, 0, -2), (2, 0, -2), (0, 0, 2), "b")
    ball = sphere((0, 0, 0), 1.0)
    xs = np.linspace(-1.5, 1.5, 31)
    O = np.column_stack([xs, np.full_like(xs, -5), np.full_like(xs, -0.3)])
    D = np.tile([0.0, 1.0, 0.0], (len(xs), 1))
    inside = np.hypot(xs, -0.3) < 1 - 1e-3
    outside = np.hypot(xs, -0.3) > 1 + 1e-3
    on_tri = np.abs(xs) < 2 - (-0.3 + 2) / 2 - 1e-3  # the triangle's width at z = -0.3
    for op in ("intersection", "union", "difference"):
        s = open_scene(tmp_path, [csg(op, tri, ball)], name=f"{op}.ray")
        out = probe.run(s, O, D)
        prim, t = out[:, 1], out[:, 0]
        if op == "intersection":  # the disk of the triangle inside the ball; the ball never (nothing is inside a triangle)
            assert np.all(prim[inside & on_tri] == 1) and np.allclose(t[inside & on_tri], 5, atol=1e-5)
            assert np.all(np.isinf(t[outside]))
        elif op == "union":  # the ball everywhere it is hit, the triangle outside it
            assert np.all(prim[inside] == 2)
            assert np.all(prim[outside & on_tri] == 1) and np.allclose(t[outside & on_tri], 5, atol=1e-5)
        else:  # the triangle minus the ball: a hole in it, the ball not drawn (not inside the triangle)
            assert np.all(prim[outside & on_tri] == 1) and np.all(np.isinf(t[inside]))
        assert np.all(out[:, 5] == 0)


def test_subtracted_surface_normal_points_into_the_removed_volume(tmp_path, probe):
    obj = csg("difference", box((0, 0, 0), (2, 2, 2)), sphere((0, -1, 0), 0.5, "b"))
    s = open_scene(tmp_path, [obj])
    O = np.array([[0.0, -5, 0], [0.2, -5, 0.1]])
    D = np.array([[0.0, 1, 0], [0, 1, 0]])
    out = probe.run(s, O, D)
    assert np.all(out[:, 1] == 2)  # the sphere's surface, its material
    p = O + out[:, :1] * D
    into = (np.array([0, -1, 0]) - p) / 0.5  # toward the sphere's centre: the removed volume
    assert np.all(np.einsum("ij,ij->i", out[:, 2:5], into) > 0.999)
    assert np.allclose(out[:, 0], 5 - 1 + np.sqrt(0.25 - np.sum((O[:, [0, 2]]) ** 2, axis=1)), atol=1e-5)


def test_inverted_scene_sized_solid(tmp_path, cl_context, cl_queue, probe):
    """The manual warns that inv of a solid (its unbounded complement) may not give what was
    expected: rt draws only the member's surface, with its normal turned inward. A room made
    as inv of a big sphere around the camera (the camera is inside the solid: in reality it
    would see nothing) renders like the plain sphere seen from inside; its bounds are the
    sphere's, never infinite."""
    room = {"plain": sphere((0, 0, 0), 20.0, "c"), "inv": csg("inv", sphere((0, 0, 0), 20.0, "c"))}
    imgs = []
    for name, obj in room.items():
        s = open_scene(tmp_path, [obj, sphere((0, 3, 0), 1.0, "a"), FAR], "-r", 1, name=f"{name}.ray",
                       camera=((0, -5, 1), (0, 1, -0.1), (0, 0, 1), 30),
                       lights=("#light_point -- 1 1 1  2 -2 5  1 0 0",))
        b = np.frombuffer(s.buffer("bounds"), np.float32).reshape(-1, 6)
        assert np.isfinite(b).all() and np.all(np.abs(b[0]) < 21)
        probe.program(s.build_options)
        img, st = renderer.render(s, cl_context, cl_queue)
        assert np.isfinite(img).all() and st[:, 7].sum() == 0
        imgs.append(img)
    diff = np.abs(imgs[0] - imgs[1]).max(axis=2)
    assert np.mean(diff > 1e-3) < 0.01


# ---------------------------------------------------------------- packing

def test_packing_top_level_objects_and_bounds(tmp_path):
    """CSG objects are one top-level prim each (type RT_PRIM_CSG = 6), members after every
    top-level object with prim.csg their parent node; the acceleration structure references
    only top-level objects; an intersection's bounds are those of what can be visible."""
    a = csg("intersection", sphere((0, 0, 0), 1.0), box((0.9, 0, 0), (1, 1, 1), "b"))
    b = group([("translate", 3, 0, 0)], csg("difference", box((0, 0, 0), (1, 1, 1)), sphere((0.5, 0, 0), 0.3)))
    s = open_scene(tmp_path, [a, sphere((-3, 0, 0), 0.5), b])
    prims = np.frombuffer(s.buffer("prims"), np.int32).reshape(-1, 24)
    assert list(prims[:, 0]) == [6, 0, 6, 0, 2, 2, 0]  # types: csg, sphere, csg | members of a, of b
    assert list(prims[:3, 5]) == [-1, -1, -1] and np.all(prims[3:, 5] >= 0)  # rt_prim.csg
    leaf = np.frombuffer(s.buffer("leaf_prims"), np.int32)
    assert set(leaf) <= {0, 1, 2}
    bounds = np.frombuffer(s.buffer("bounds"), np.float32).reshape(-1, 6)
    assert np.allclose(bounds[0], [0.4, -0.5, -0.5, 1.0, 0.5, 0.5], atol=1e-5)  # sphere n box
    assert np.allclose(bounds[2], [2.5, -0.5, -0.5, 3.5, 0.5, 0.5], atol=1e-5)  # box - sphere: the box
    # the box csg_hit tests first (d[1..6]): the bounds padded outward by 2^-16 of the
    # magnitude plus the extent, and a float ulp (pack.c csg_kernel_box)
    kbox = np.frombuffer(s.buffer("prims"), np.float32).reshape(-1, 24)[[0, 2], 9:15]
    for k, i in zip(kbox, (0, 2)):
        lo, hi = bounds[i, :3].astype(np.float64), bounds[i, 3:].astype(np.float64)
        pad = (np.maximum(abs(lo), abs(hi)) + (hi - lo)) / 65536 + 1e-6
        assert np.all(k[:3] < lo) and np.all(k[:3] >= lo - pad), (k, lo)
        assert np.all(k[3:] > hi) and np.all(k[3:] <= hi + pad), (k, hi)
    nodes = np.frombuffer(s.buffer("csg_nodes"), np.int32).reshape(-1, 8)
    assert len(nodes) == 2 and list(nodes[:, 0]) == [1, 2]  # intersection, difference
    assert list(nodes[:, 4:6].ravel()) == [3, 2, 5, 2]  # each root's members

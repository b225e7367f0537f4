"""Acceleration structures (host/accel, kernels/accel.cl): the octree and the
bounding-box hierarchy find exactly the hits that testing every primitive
finds, on random scenes and on degenerate ones, within bounded build cost,
and the traversal stack never overflows on the scenes of the suite.

Images are compared bit for bit (no tolerance): every kind tests the same
primitives with the same ray and takes the nearest hit, so the same
primitive wins each pixel, and shading is the same code. The only freedom
would be a tie between two primitives at exactly the same t; the random
scenes have no coincident surfaces, and the degenerate scenes whose copies do
coincide give every copy the same material, so either winner shades alike.

Renders go through librt's own OpenCL host (rtcl.Session.render_native), at
48x48 or smaller; scenes that share a feature set share one cached kernel.
"""
import importlib.util
import math

import numpy as np
import pytest

from conftest import EXTERNAL, ROOT

rtcl = pytest.importorskip("rtcl")

RT_STAT_STACK_OVERFLOW = 6
NODE_BYTES = 48  # sizeof(rt_node), kernels/layout.h
REF_BYTES = 48  # sizeof(rt_ref): a leaf reference with its copy of a plain sphere or triangle (small scenes)


def _gen():
    spec = importlib.util.spec_from_file_location("gen_scenes", ROOT / "bench" / "gen_scenes.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


HEADER = """#version HMCCS155FALL2005
#camera 0 -14 5  0 14 -5  0 0 1  24
#background 0.2 0.25 0.3
#ambient 0.2 0.2 0.2
#light_point -- 0.9 0.9 0.8  4 -6 9  1 0 0
#light_dir -- 0.3 0.3 0.35  -0.3 0.5 -1
#material -n m0 -- 0.2 0.1 0.1  0.8 0.3 0.2  0.2 0.2 0.2  0 0 0  0.3 0 1
#material -n m1 -- 0.1 0.2 0.1  0.2 0.7 0.3  0.5 0.5 0.5  0 0 0  0.6 0 1
#material -n m2 -- 0.1 0.1 0.2  0.2 0.3 0.8  0.1 0.1 0.1  0 0 0  0.2 0 1
#material -n glass -- 0 0 0  0.9 0.9 0.95  0.4 0.4 0.4  0 0 0  0.8 0.7 1.4
// every primitive type under a transform, out of sight below the scene: all
// scenes of this file then build the same kernel features (fewer builds)
#group_begin -- #translate 0 0 -60 #rotate 30 1 1 0
#sphere -m m0 -- 0 0 0 0.3
#triangle -m m0 -- 0 0 0  0.5 0 0  0 0.5 0
#box -m m0 -- 1 0 0  0.3 0.3 0.3
#cylinder -m m0 -- 0 1 0  0.2 0.4
#cone -m m0 -- 1 1 0  0.2 0.4
#torus -m m0 -- 0 -1 0  0.3 0.1
#group_end
"""


def _f(*xs):
    return " ".join(f"{x:.5f}" for x in xs)


def _shape(rng, kind, c, s, mat):
    if kind == "sphere":
        return f"#sphere -m {mat} -- {_f(*c, s)}"
    if kind == "triangle":
        p = [c[k % 3] + rng.uniform(-s, s) for k in range(9)]
        return f"#triangle -m {mat} -- {_f(*p)}"
    if kind == "box":
        return f"#box -m {mat} -- {_f(*c, *rng.uniform(0.2, 2, 3) * s)}"
    closed = "-c " if rng.random() < 0.5 else ""
    if kind == "cylinder":
        return f"#cylinder {closed}-m {mat} -- {_f(*c, 0.5 * s, rng.uniform(0.5, 2) * s)}"
    if kind == "cone":
        return f"#cone {closed}-m {mat} -- {_f(*c, 0.6 * s, rng.uniform(0.5, 2) * s)}"
    return f"#torus -m {mat} -- {_f(*c, 0.7 * s, 0.25 * s)}"


SHAPES = ("sphere", "triangle", "box", "cylinder", "cone", "torus")


def random_scene(seed, n=70):
    """n primitives of every type, about half under random (non-uniform) group transforms."""
    rng = np.random.default_rng(seed)
    out = [HEADER, "#triangle -m m2 -- -40 -40 -2  40 -40 -2  40 40 -2", "#triangle -m m2 -- -40 -40 -2  40 40 -2  -40 40 -2"]
    for i in range(n):
        kind = SHAPES[i % len(SHAPES)]
        mat = ("m0", "m1", "m2", "glass")[rng.integers(4)]
        s = rng.uniform(0.2, 1.1)
        c = rng.uniform(-4.5, 4.5, 3)
        if rng.random() < 0.5:
            axis = rng.normal(size=3)
            out.append(f"#group_begin -- #translate {_f(*c)} #rotate {_f(rng.uniform(0, 360), *axis)} "
                       f"#scale {_f(*rng.uniform(0.5, 1.6, 3))}")
            out.append(_shape(rng, kind, (0, 0, 0), s, mat))
            out.append("#group_end")
        else:
            out.append(_shape(rng, kind, c, s, mat))
    return "\n".join(out) + "\n"


def render(path, *opts):
    with rtcl.Session(path, *map(str, opts)) as s:
        img, st = s.render_native()
    return img, st


def assert_same(a, b, what):
    diff = np.argwhere(np.any(a != b, axis=-1))
    assert len(diff) == 0, f"{what}: {len(diff)} pixels differ, first at {diff[:5].tolist()}"


@pytest.mark.parametrize("accel", ["bbox", "octree"])
def test_slim_references_render_the_same_image(tmp_path, monkeypatch, accel):
    """Slim leaf references (the object's index alone, a large scene's: layout.h
    RT_FRAME_SLIM_REFS) and the 48-byte ones with their copy of the geometry test the
    same primitives with the same code: the same image bit for bit on a random scene
    of every kind (transformed ones among them), on the packet path (float) and the
    scalar one (double); the stats count each format's bytes."""
    path = tmp_path / "random.ray"
    path.write_text(random_scene(4))
    for precision in ("float", "double"):
        imgs = {}
        for slim, ref_bytes in (("0", REF_BYTES), ("1", 4)):
            monkeypatch.setenv("RT_TEST_SLIM_REFS", slim)
            img, st = render(path, "-z", 48, 48, "-r", 2, "--accel", accel, "--precision", precision)
            assert st.accel_bytes == NODE_BYTES * st.accel_nodes + ref_bytes * st.accel_refs
            assert st.prim_tests > 0 and st.rays > 0
            imgs[slim] = img
        assert_same(imgs["1"], imgs["0"], f"slim references, {precision}")
        assert imgs["0"].max() > 0  # something is drawn


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_scenes_identical_for_every_kind(tmp_path, seed):
    path = tmp_path / f"random{seed}.ray"
    path.write_text(random_scene(seed))
    base = ("-z", 48, 48, "-r", 2)
    ref, st0 = render(path, *base, "--accel", "none")
    assert st0.rays > 0 and st0.shadow_rays > 0
    for opts in (("--accel", "bbox"), ("--accel", "octree"),
                 ("--accel", "octree", "--octree-leaf", 1, "--octree-depth", 20),
                 ("--accel", "bbox", "--octree-leaf", 1)):
        img, st = render(path, *base, *opts)
        assert_same(img, ref, " ".join(map(str, opts)))
        assert st.stack_overflows == 0
        assert st.prim_tests < st0.prim_tests  # it does skip work
        assert st.accel_bytes == NODE_BYTES * st.accel_nodes + REF_BYTES * st.accel_refs
        assert 1 <= st.accel_stack and 0 <= st.accel_depth <= 48


def _write(path, lines):
    path.write_text(HEADER + "\n".join(lines) + "\n")
    return path


def _scatter(rng, n):
    return [_shape(rng, SHAPES[i % 6], rng.uniform(-4, 4, 3), rng.uniform(0.2, 0.8), ("m0", "m1")[i % 2])
            for i in range(n)]


def _degenerate_check(path, n, size=40):
    """Every kind renders like `none`; the build stays small (references and nodes
    linear in n: what keeps it quick; build times are for bench/accel_bench.py)."""
    ref, _ = render(path, "-z", size, size, "-r", 2, "--accel", "none")
    for kind in ("bbox", "octree"):
        img, st = render(path, "-z", size, size, "-r", 2, "--accel", kind)
        assert_same(img, ref, kind)
        assert st.stack_overflows == 0
        assert st.accel_refs <= 8 * n + 4096  # the octree's reference budget (host/accel/octree.c)
        assert st.accel_nodes <= 2 * st.accel_refs + 1
    return st


def test_coincident_primitives(tmp_path):
    rng = np.random.default_rng(7)
    lines = ["#sphere -m m0 -- 0.5 0.5 0.5 1.2"] * 300 + ["#triangle -m m1 -- -3 0 0  -1 0 0  -2 0 2"] * 200
    _degenerate_check(_write(tmp_path / "coincident.ray", lines + _scatter(rng, 30)), 530)


def test_all_objects_at_one_point(tmp_path):
    # tiny spheres (a radius must be > 0) and zero-size triangles all at the
    # origin, plus a few visible objects
    lines = ["#sphere -m m0 -- 0 0 0 1e-6"] * 300 + ["#triangle -m m1 -- 0 0 0  0 0 0  0 0 0"] * 300
    lines += ["#sphere -m m1 -- 2 0 1 1", "#box -m m0 -- -2 0 0  1 1 1"]
    st = _degenerate_check(_write(tmp_path / "point.ray", lines), 602)
    assert st.accel_depth <= 4


def test_one_huge_primitive_spanning_everything(tmp_path):
    rng = np.random.default_rng(8)
    huge = ["#triangle -m m2 -- -1e6 -1e6 -1  1e6 -1e6 -1  1e6 1e6 -1",
            "#triangle -m m2 -- -1e6 -1e6 -1  1e6 1e6 -1  -1e6 1e6 -1",
            "#sphere -m glass -- 0 0 -5e5 4.999e5"]
    _degenerate_check(_write(tmp_path / "huge.ray", huge + _scatter(rng, 400)), 403)


def test_zero_area_triangles(tmp_path):
    rng = np.random.default_rng(9)
    lines = []
    for _ in range(300):
        a, d = rng.uniform(-4, 4, 3), rng.uniform(-1, 1, 3)
        if rng.random() < 0.5:  # collinear
            lines.append(f"#triangle -m m0 -- {_f(*a, *(a + d), *(a + 2.5 * d))}")
        else:  # two vertices equal
            lines.append(f"#triangle -m m1 -- {_f(*a, *a, *(a + d))}")
    _degenerate_check(_write(tmp_path / "zero_area.ray", lines + _scatter(rng, 200)), 500)


def test_many_copies_of_one_sphere(tmp_path):
    """20k copies of one sphere (the issue's 100k, scaled to run in seconds):
    bounded build, and the image of one copy."""
    n = 20000
    one = _write(tmp_path / "one.ray", ["#sphere -m m1 -- 0 0 1 2.5", "#box -m m0 -- 3 2 0  1 1 1"])
    many = _write(tmp_path / "many.ray", ["#sphere -m m1 -- 0 0 1 2.5"] * n + ["#box -m m0 -- 3 2 0  1 1 1"])
    ref, _ = render(one, "-z", 32, 32, "-r", 2, "--accel", "none")
    for kind in ("bbox", "octree"):
        img, st = render(many, "-z", 32, 32, "-r", 2, "--accel", kind)
        assert_same(img, ref, kind)
        assert st.accel_refs <= 2 * n + 100 and st.accel_nodes <= 64


def test_tests_per_ray_grow_slowly(tmp_path):
    """Uniform spheres at constant density: 8x the primitives, not 8x the tests."""
    gen = _gen()
    per_ray = {}
    for n in (1000, 8000):
        p = tmp_path / f"s{n}.ray"
        gen.write("spheres", n, p)
        _, st = render(p, "-z", 32, 32, "--accel", "octree")
        per_ray[n] = (st.prim_tests / st.rays, st.node_visits / st.rays)
        assert st.stack_overflows == 0
    assert per_ray[8000][0] < 2 * per_ray[1000][0] and per_ray[8000][0] < 0.01 * 8000
    assert per_ray[8000][1] < 2.5 * per_ray[1000][1]


def test_stack_overflow_is_counted_and_harmless(tmp_path, cl_context, cl_queue):
    """A kernel built with a 1-entry node stack overflows on a deep octree:
    every overflow is counted and the image is still exact (the subtree is
    tested linearly)."""
    from rtcl.renderer import render as cl_render

    path = tmp_path / "deep.ray"
    path.write_text(random_scene(4))

    class Shrunk:
        """The session, with RT_NODE_STACK=1 in its build options."""

        def __init__(self, s):
            self._s = s
            opts = s.build_options
            assert "-DRT_NODE_STACK=" in opts
            self.build_options = " ".join("-DRT_NODE_STACK=1" if o.startswith("-DRT_NODE_STACK=") else o
                                          for o in opts.split())

        def __getattr__(self, name):
            return getattr(self._s, name)

    args = ("-z", 32, 32, "-r", 2, "--accel", "octree", "--octree-leaf", 1, "--octree-depth", 20)
    with rtcl.Session(path, *map(str, args)) as s:
        ref, st = s.render_native()
        assert st.stack_overflows == 0 and st.accel_stack > 1
        img, stats = cl_render(Shrunk(s), cl_context, cl_queue)
    assert stats[:, RT_STAT_STACK_OVERFLOW].sum() > 0
    assert_same(img, ref, "RT_NODE_STACK=1")


SUITE = sorted(EXTERNAL.rglob("*.ray")) + sorted((ROOT / "scenes").glob("*.ray"))


@pytest.mark.slow  # every scene; the fast tier keeps the per-kind comparisons above
def test_no_stack_overflow_on_the_suite():
    """Every scene of ../shared/external-scenes and scenes/, octree, 32x32.
    The generic kernel (every feature compiled in) keeps it to one or two
    kernel builds for all of them."""
    assert len(SUITE) >= 30
    for path in SUITE:
        try:
            s = rtcl.Session(path, "-z", "32", "32", "-r", "2", "--accel", "octree", "--kernel", "generic")
        except rtcl.SceneError:
            continue
        with s:
            _, st = s.render_native()
        assert st.stack_overflows == 0, path
        assert st.accel_stack >= 1 and math.isfinite(st.accel_build_seconds)


AUTO_RE = r"stats: accel auto chose (\w+): "


def test_auto_picks_by_the_cost_model(tmp_path):
    """--accel auto (the default) on two small fixed scenes, by the --stats line: a scene of
    two spheres is cheapest tested whole (none: 2 tests a ray against a tree's node tests);
    a scene of 70 scattered primitives gets the hierarchy. Either way the image is the one
    the chosen kind renders by name (bit for bit)."""
    import re

    from rtutil import read_pfm, run_rt

    few = tmp_path / "few.ray"
    few.write_text("#version HMCCS155FALL2005\n#camera 0 -6 0  0 1 0  0 0 1  30\n#background 0.1 0.1 0.1\n"
                   "#ambient 0.2 0.2 0.2\n#light_point -- 1 1 1  2 -4 3  1 0 0\n"
                   "#material -n m -- 0.2 0.1 0.1  0.8 0.3 0.2  0.2 0.2 0.2  0 0 0  0.3 0 1\n"
                   "#sphere -m m -- -1 0 0 0.8\n#sphere -m m -- 1 0 0 0.8\n")
    many = tmp_path / "many.ray"
    many.write_text(random_scene(1))
    for scene, want in ((few, "none"), (many, "bbox")):
        r = run_rt("-I", "-Q", "-s", scene, "-d", tmp_path / "auto.pfm", "-z", 32, 32, "--stats")
        assert r.returncode == 0, r.stderr
        m = re.search(AUTO_RE, r.stderr)
        assert m and m.group(1) == want, r.stderr
        assert "est. primitive tests a ray" in r.stderr
        r2 = run_rt("-I", "-Q", "-s", scene, "-d", tmp_path / "named.pfm", "-z", 32, 32, "--accel", want, "--stats")
        assert r2.returncode == 0 and not re.search(AUTO_RE, r2.stderr)  # by name: no choice printed
        assert np.array_equal(read_pfm(tmp_path / "auto.pfm"), read_pfm(tmp_path / "named.pfm"))

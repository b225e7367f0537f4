"""Camera-ray packets (kernels/packet.cl): a work-item traces the camera rays of
RT_PACKET neighbouring pixels together (16 by default: a 4 x 4 tile), slab-testing nodes and testing
untransformed spheres and triangles for all lanes at once. The promise is
that this changes nothing but speed: every lane's nearest hit (primitive and
t, to the bit) and so every image is what one ray a work-item
(RT_PACKET=1, the scalar traversal of accel.cl) gives. These tests hold
packets of 4, 8 and 16 to that on scenes built to find a difference: exact ties
(coincident triangles and spheres, where the smaller primitive id must win
whatever the order of the tests), closed meshes seen edge-on (shared edges:
the watertight test's arithmetic in lanes), tiny and huge primitives,
transformed, cut-out and CSG primitives (tested lane by lane), with the octree (duplicate references) and the bounding-box
hierarchy; and they check rt_cast (camera rays only, what
bench/embree_bench.py times) against the rendered image. The shadow rays of
a packet's camera hits are traced as packets too, with any-hit traversal
(render.cl packet_shadows): the same answers as one ray at a time, checked
on rt_shadow (shadow rays only) and on whole images, and rt_shadow's answers
against the geometry."""
import math

import numpy as np
import pytest

from rtcl import Session
from rtcl._lib import lib
from rtcl.renderer import ShadowCast, cast, render
from rtutil import ROOT, read_pfm, run_rt

SIZE = ("-z", "48", "36")


def soup_scene(path, seed=3, angle=25):
    """Random spheres and triangles, each with an exact duplicate somewhere in
    the list (ties), a closed octahedron mesh seen edge-on, a tiny and a huge
    sphere."""
    rng = np.random.default_rng(seed)
    eye = 12 if angle < 45 else 6
    L = ["#version HMCCS155FALL2002", f"#camera 0 0 {eye} 0 0 -1 0 1 0 {angle}", "#background 0.1 0.2 0.3",
         "#ambient 0.3 0.3 0.3",
         "#material -n m1 -- 0.2 0.2 0.2 0.7 0.3 0.1 0 0 0 0 0 0 0 0 1",
         "#material -n m2 -- 0.3 0.1 0.1 0.2 0.6 0.3 0.3 0.3 0.3 0 0 0 10 0 1",
         "#light_point -- 1 1 1 5 5 10 1 0 0"]
    items = []
    for _ in range(120):
        c = rng.uniform(-5, 5, 3)
        if rng.random() < 0.5:
            items.append(f"#sphere -m m1 -- {c[0]:.6g} {c[1]:.6g} {c[2]:.6g} {rng.uniform(0.05, 0.6):.6g}")
        else:
            v = c + rng.normal(0, 0.8, (3, 3))
            items.append("#triangle -m m2 -- " + " ".join(f"{x:.6g}" for x in v.ravel()))
    # exact duplicates in the other material: which one wins shows in the image
    swap = {"-m m1": "-m m2", "-m m2": "-m m1"}
    items += [swap[items[i][items[i].index("-m"):][:5]].join(items[i].split(items[i][items[i].index("-m"):][:5], 1))
              for i in rng.choice(len(items), 30, replace=False)]
    rng.shuffle(items)
    L += items
    # a closed octahedron: every edge shared, seen edge-on from the camera
    P = [(2, 0, 0), (-2, 0, 0), (0, 2, 0), (0, -2, 0), (0, 0, 2), (0, 0, -2)]
    for a, b in ((0, 2), (2, 1), (1, 3), (3, 0)):
        for z in (4, 5):
            tri = [P[a], P[b], P[z]]
            L.append("#triangle -m m2 -- " + " ".join(f"{x + 1.5:.6g} {y - 1:.6g} {w:.6g}" for x, y, w in tri))
    L.append("#sphere -m m1 -- 0.3 0.2 0 1e-3")
    L.append("#sphere -m m2 -- 0 0 -1000 200")
    path.write_text("\n".join(L) + "\n")
    return path


def session(path, *opts, packet, monkeypatch):
    monkeypatch.setenv("RT_PACKET", str(packet))
    accel = () if "--accel" in opts else ("--accel", "octree")  # packets need a hierarchy (auto may pick none)
    s = Session(str(path), *SIZE, *opts, *accel, "--kernel", "specialised")  # a program of each packet width
    assert s.packet == (packet if packet > 1 else 1), s.build_options
    return s


@pytest.mark.parametrize("accel,angle", [("octree", 25), ("bbox", 25), ("octree", 60)])
def test_packet_hits_are_the_scalar_hits(tmp_path, cl_context, cl_queue, monkeypatch, accel, angle):
    """rt_cast with packets of 4, 8 and 16 (in the batch launch order: 4 x 4
    tiles, 8 their halves) against one ray a work-item: the same primitive and
    the same t bits at every pixel, jittered rays included. At a
    half-angle of 60 degrees some packets hold rays whose largest direction
    axis differs (|d.x| > |d.z| near the image's sides), so the triangle lane
    test takes its lane-by-lane axis path there, elsewhere the shared one."""
    path = soup_scene(tmp_path / "soup.ray", angle=angle)
    out = {}
    for packet in ((1, 4, 8, 16) if accel == "octree" and angle < 45 else (1, 16)):
        with session(path, "--accel", accel, "-j", "4", packet=packet, monkeypatch=monkeypatch) as s:
            out[packet] = cast(s, cl_context, cl_queue)
    prim, t = out[1]
    assert 0.3 < np.mean(prim >= 0) < 1, "the scene fills part of the image"
    assert len(np.unique(prim[prim >= 0])) > 40, "many primitives are hit"
    for packet, (p, tt) in out.items():
        assert np.array_equal(p, prim), f"RT_PACKET={packet}: {np.count_nonzero(p != prim)} pixels hit another primitive"
        assert np.array_equal(tt.view(np.uint32), t.view(np.uint32)), f"RT_PACKET={packet}: t differs"


def test_exact_ties_go_to_the_smaller_id(tmp_path, cl_context, cl_queue, monkeypatch):
    """Two identical spheres and two identical triangles: whichever the lane
    tests meet first, the pixel's hit is the primitive of the smaller id."""
    path = tmp_path / "ties.ray"
    path.write_text("#version HMCCS155FALL2002\n#camera 0 0 10 0 0 -1 0 1 0 20\n"
                    "#material -n m -- 0.2 0.2 0.2 0 0 0 0 0 0 0 0 0 0 0 1\n"
                    "#sphere -m m -- -1.5 0 0 1\n#triangle -m m -- 0 -1 0 3 -1 0 1.5 1.5 0\n"
                    "#sphere -m m -- -1.5 0 0 1\n#triangle -m m -- 0 -1 0 3 -1 0 1.5 1.5 0\n")
    for packet in (1, 16):
        with session(path, packet=packet, monkeypatch=monkeypatch) as s:
            prim, _ = cast(s, cl_context, cl_queue)
        assert set(np.unique(prim)) == {-1, 0, 1}, (packet, np.unique(prim))


@pytest.mark.parametrize("scene,opts", [
    ("soup", ("-j", "2", "-r", "2")),
    ("showcase.ray", ("-j", "2", "-r", "3")),
    ("csg.ray", ("-r", "2")),
    ("maps.ray", ("-r", "1")),
    ("primitives.ray", ("-r", "2")),
    ("lights.ray", ("-j", "2", "-r", "1")),
    ("lights.ray", ("-h", "4", "-r", "1")),
    ("glass.ray", ("-k", "-r", "2")),
])
def test_packet_images_are_bit_identical(tmp_path, cl_context, cl_queue, monkeypatch, scene, opts):
    """Whole renders (shading, shadows, reflection, refraction; CSG, maps,
    cut-outs and transforms take the lane-by-lane path): RT_PACKET=16 gives
    the very image of RT_PACKET=1, and the same count of rays and of shadow
    rays. The camera hits' shadow rays go as packets toward each light
    (directional, point with attenuation, spot: lights.ray); with -h 4 the
    point and spot lights' soft shadows stay one ray at a time beside the
    directional light's packets, and colour shadows (-k, glass.ray) stay one
    at a time."""
    path = soup_scene(tmp_path / "soup.ray") if scene == "soup" else ROOT / "scenes" / scene
    imgs, rays, shadow = {}, {}, {}
    for packet in (1, 16):
        with session(path, *opts, packet=packet, monkeypatch=monkeypatch) as s:
            imgs[packet], st = render(s, cl_context, cl_queue)
            rays[packet] = int(st[:, 0].astype(np.int64).sum())
            shadow[packet] = int(st[:, 1].astype(np.int64).sum())
            expect_rows = lib.rt_stats_rows(0, s.width * s.height, packet)
        assert st.shape == (expect_rows, 8), "one row of counters a block (kernels/layout.h)"
    assert np.array_equal(imgs[1], imgs[16]), f"{np.count_nonzero(np.any(imgs[1] != imgs[16], -1))} pixels differ"
    assert rays[1] == rays[16]
    assert shadow[1] == shadow[16]
    if scene in ("soup", "lights.ray", "showcase.ray"):
        assert shadow[1] > 0, "the scene traces shadow rays"


@pytest.mark.parametrize("accel", ["octree", "bbox"])
def test_packet_shadow_rays_are_the_scalar_answers(tmp_path, cl_context, cl_queue, monkeypatch, accel):
    """rt_shadow (shadow rays only, what bench/embree_bench.py times) with
    packets of 4 and 16 and any-hit traversal (a block of fewer than
    RT_PACKET_MIN_LANES rays goes one by one) against one ray at a time: the
    same rays (to the bit) and the same answer, blocked or not, at every
    pixel, on a scene of exact duplicates and shared edges."""
    path = soup_scene(tmp_path / "soup.ray")
    out = {}
    for packet in ((1, 4, 16) if accel == "octree" else (1, 16)):
        with session(path, "--accel", accel, packet=packet, monkeypatch=monkeypatch) as s:
            sc = ShadowCast(s, cl_context, cl_queue)
            out[packet] = sc.run(), sc.rays()
    occ, rays = out[1]
    assert 0.2 < np.mean(occ >= 0) < 0.9, "many pixels trace a shadow ray"
    assert np.array_equal(occ >= 0, rays[..., 7] == 1), "a ray where there is an answer"
    assert 0.1 < np.mean(occ[occ >= 0] == 1) < 0.9, "some are blocked, some are not"
    for packet, (o, r) in out.items():
        assert np.array_equal(r.view(np.uint32), rays.view(np.uint32)), f"RT_PACKET={packet}: the rays differ"
        assert np.array_equal(o, occ), f"RT_PACKET={packet}: {np.count_nonzero(o != occ)} answers differ"


def test_shadow_rays_against_the_geometry(tmp_path, cl_context, cl_queue, monkeypatch):
    """A sphere over a floor under a point light. rt_shadow's answer for each
    floor pixel is whether its ray (origin, direction, tmax as returned)
    passes through the sphere, computed here in double; a sphere pixel has a
    ray (that nothing blocks) where it faces the light and none where it
    faces away (opaque: the light adds nothing there). Pixels whose ray
    passes within 1e-3 of the sphere's radius of its silhouette, or whose
    surface is within 1e-3 of the terminator, are left out: float rounding
    decides them either way."""
    path = tmp_path / "shadow.ray"
    path.write_text("#version HMCCS155FALL2002\n#camera 0 -8 5 0 8 -5 0 0 1 12\n#background 0 0 0\n"
                    "#material -n m -- 0.1 0.1 0.1 0.8 0.8 0.8 0 0 0 0 0 0 0 0 1\n"
                    "#light_point -- 1 1 1 2.5 0.5 3 1 0 0\n"
                    "#triangle -m m -- -6 -6 0 6 -6 0 6 6 0\n#triangle -m m -- -6 -6 0 6 6 0 -6 6 0\n"
                    "#sphere -m m -- 0 0 1.2 0.8\n")
    light, c, r = np.array([2.5, 0.5, 3.0]), np.array([0.0, 0.0, 1.2]), 0.8
    for packet in (1, 16):
        with session(path, packet=packet, monkeypatch=monkeypatch) as s:
            prim, t, n = cast(s, cl_context, cl_queue, normals=True)
            sc = ShadowCast(s, cl_context, cl_queue)
            occ, rays = sc.run(), sc.rays()
        o, tmax, d = rays[..., :3].astype(float), rays[..., 3].astype(float), rays[..., 4:7].astype(float)
        floor = (prim == 0) | (prim == 1)
        assert np.all(occ[floor] >= 0), "every floor point faces the light"
        # nearest approach of each floor ray's segment to the sphere's centre
        s_c = np.clip(np.einsum("hwk,hwk->hw", c - o, d), 0, tmax)
        dist = np.linalg.norm(o + s_c[..., None] * d - c, axis=-1)
        sure = floor & (np.abs(dist - r) > 1e-3 * r)
        assert np.count_nonzero(sure & (dist < r)) > 20, "the sphere's shadow is in view"
        assert np.array_equal(occ[sure], (dist[sure] < r).astype(np.int32))
        ball = prim == 2
        p = c + r * n.astype(float)  # a sphere hit's point, from its unit normal
        facing = np.einsum("hwk,hwk->hw", n.astype(float), light - p) / np.linalg.norm(light - p, axis=-1)
        sure_b = ball & (np.abs(facing) > 1e-3)
        assert np.count_nonzero(sure_b & (facing > 0)) > 20 and np.count_nonzero(sure_b & (facing < 0)) > 20
        assert np.all(occ[sure_b & (facing > 0)] == 0), "nothing lies between the sphere's lit side and the light"
        assert np.all(occ[sure_b & (facing < 0)] == -1), "no shadow ray from the side facing away"



def test_a_gpu_gets_the_scalar_path_with_the_same_image(tmp_path):
    """The rule of host/cl/device.c through the rt binary: a device taken for a
    GPU (RT_TEST_DEVICE_TYPE=gpu, as a device whose type includes GPU is)
    renders one pixel a work-item, one taken for a CPU renders packets. The
    primitive-test counts of --stats tell the paths apart (a packet tests a
    leaf's primitives for all its lanes), and the GPU's are exactly those of
    RT_PACKET=1; every image, the device's own choice's included, is the same
    to the bit."""
    path = soup_scene(tmp_path / "soup.ray")
    runs = {"default": {}, "cpu": {"RT_TEST_DEVICE_TYPE": "cpu"}, "gpu": {"RT_TEST_DEVICE_TYPE": "gpu"},
            "scalar": {"RT_PACKET": "1"}}
    imgs, tests = {}, {}
    for name, env in runs.items():
        out = tmp_path / f"{name}.pfm"
        r = run_rt("-I", "-Q", "-s", path, "-d", out, *SIZE, "-j", "2", "-r", "2", "--stats",
                   unset=("RT_TEST_DEVICE_TYPE", "RT_PACKET"), extra_env=env)
        assert r.returncode == 0, r.stderr
        imgs[name] = read_pfm(out)
        tests[name] = next(line for line in r.stderr.splitlines() if "primitive tests per ray" in line)
    assert tests["gpu"] == tests["scalar"], (tests["gpu"], tests["scalar"])
    assert tests["cpu"] != tests["scalar"], "the packet path ran on the device taken for a CPU"
    for name, img in imgs.items():
        assert np.array_equal(img, imgs["scalar"]), f"{name}: {np.count_nonzero(np.any(img != imgs['scalar'], -1))} pixels differ"


def test_cast_finds_what_the_render_shows(tmp_path, cl_context, cl_queue):
    """rt_cast's misses are exactly the pixels that show the background in a
    one-sample render without lights (ambient only: every hit is darker than
    the bright background), and its t is the distance to a visible surface:
    for the big sphere at the image centre, |eye - c| - r."""
    path = tmp_path / "one.ray"
    path.write_text("#version HMCCS155FALL2002\n#camera 0 0 10 0 0 -1 0 1 0 20\n#background 1 1 1\n"
                    "#ambient 1 1 1\n#material -n m -- 0.2 0.2 0.2 0 0 0 0 0 0 0 0 0 0 0 1\n"
                    "#sphere -m m -- 0 0 0 2\n#triangle -m m -- 2 2 -1 4 2 -1 3 3.5 -1\n")
    with Session(str(path), *SIZE, "-j", "1", "-r", "0") as s:
        img, _ = render(s, cl_context, cl_queue)
        prim, t = cast(s, cl_context, cl_queue)
        w, h = s.width, s.height
    bg = np.all(img == 1.0, axis=-1)
    assert np.array_equal(bg, prim < 0)
    assert {0, 1} <= set(np.unique(prim))
    assert np.isinf(t[prim < 0]).all() and (t[prim >= 0] > 0).all()
    # the centre pixel's ray passes within half a pixel of the axis: t = 8 to float precision
    assert math.isclose(float(t[h // 2, w // 2]), 8.0, rel_tol=1e-3)


@pytest.mark.parametrize("first,n,packet", [(0, 1, 8), (0, 8, 8), (3, 5, 8), (3, 6, 8), (7, 10, 8), (100, 333, 4),
                                            (5, 7, 1), (0, 0, 8)])
def test_stats_rows_are_the_blocks_a_launch_touches(first, n, packet):
    assert lib.rt_stats_rows(first, n, packet) == len({q // packet for q in range(first, first + n)})


def test_generic_program_shadow_packets_same_image(tmp_path):
    """The generic program (packets switched on by the frame, every feature
    compiled in) traces the camera hits' shadow rays as packets too: its
    image of three kinds of light over an octree is the one-ray-a-work-item
    image of the specialised program, to the bit."""
    imgs = {}
    for name, env, kernel in (("generic", {}, "generic"), ("scalar", {"RT_PACKET": "1"}, "specialised")):
        out = tmp_path / f"{name}.pfm"
        r = run_rt("-I", "-Q", "-s", ROOT / "scenes" / "lights.ray", "-d", out, *SIZE, "-r", "1", "--accel", "octree",
                   "--kernel", kernel, "--stats", unset=("RT_PACKET",), extra_env=env, timeout=1800)
        assert r.returncode == 0, r.stderr
        assert "shadow 0," not in r.stderr, "the render traces shadow rays"
        imgs[name] = read_pfm(out)
    assert np.array_equal(imgs["generic"], imgs["scalar"]), \
        f"{np.count_nonzero(np.any(imgs['generic'] != imgs['scalar'], -1))} pixels differ"


def csg_grid_scene(path):
    """A floor under a 5 x 4 grid of CSG objects a little apart, alternately a
    die (a box and a sphere intersected, a sphere subtracted) and a glass lens
    (two spheres intersected): the hierarchy's leaves hold several objects,
    so most rays that reach a leaf miss most of its CSG objects' boxes (the
    box test made for a packet's lanes at once, packet.cl csg_box_lanes)."""
    L = ["#version HMCCS155FALL2005", "#camera 0 -7.5 6 0 7.5 -6 0 0 1 30", "#background 0.1 0.1 0.2",
         "#ambient 0.2 0.2 0.2", "#light_point -- 1 1 1 -4 -6 10 1 0 0",
         "#material -n ivory -- 0.3 0.3 0.3 0.8 0.8 0.7 0.3 0.3 0.3 0 0 0 0.5 0 1",
         "#material -n red -- 0.3 0.05 0.05 0.8 0.1 0.1 0.2 0.2 0.2 0 0 0 0.5 0 1",
         "#material -n glass -- 0 0 0 0.9 0.95 1 0.1 0.1 0.1 0 0 0 0.9 0.9 1.5",
         "#material -n floor -- 0.2 0.2 0.2 0.6 0.6 0.6 0.1 0.1 0.1 0 0 0 0.2 0 1",
         "#triangle -m floor -- -10 -10 0 10 -10 0 10 10 0", "#triangle -m floor -- -10 -10 0 10 10 0 -10 10 0"]
    for i in range(5):
        for j in range(4):
            x, y = -4 + 2 * i, -3 + 2 * j
            if (i + j) % 2:
                L += ["#csg_begin -o intersection --", f"#sphere -m glass -- {x} {y} 0.2 0.8",
                      f"#sphere -m glass -- {x} {y} 1.2 0.8", "#csg_end"]
            else:
                L += ["#csg_begin -o difference --", "#csg_begin -o intersection --",
                      f"#box -m ivory -- {x} {y} 0.6 1.2 1.2 1.2", f"#sphere -m ivory -- {x} {y} 0.6 0.82", "#csg_end",
                      f"#sphere -m red -- {x + 0.3} {y - 0.3} 1.15 0.35", "#csg_end"]
    path.write_text("\n".join(L) + "\n")
    return path


@pytest.mark.parametrize("accel", ["octree", "bbox"])
def test_packets_of_many_csg_objects(tmp_path, cl_context, cl_queue, monkeypatch, accel):
    """Camera-ray and shadow-ray packets over many CSG objects a leaf, whose
    boxes are tested for the packet's lanes at once before the lanes that
    enter one are tested one by one: the image (reflection and refraction
    to depth 3) and every shadow ray's answer are those of one ray a
    work-item, to the bit; a box test that dropped a lane that reaches its
    object would lose that object's surface there."""
    path = csg_grid_scene(tmp_path / "grid.ray")
    imgs, occs = {}, {}
    for packet in (1, 16):
        with session(path, "--accel", accel, "-r", "3", packet=packet, monkeypatch=monkeypatch) as s:
            imgs[packet], _ = render(s, cl_context, cl_queue)
            prim, _ = cast(s, cl_context, cl_queue)
            occs[packet] = ShadowCast(s, cl_context, cl_queue).run()
        # a CSG hit is its member's id: the members follow the 22 top-level objects (2 triangles, 20 CSG)
        assert np.mean(prim >= 22) > 0.1, "the CSG objects fill much of the image"
    assert np.array_equal(imgs[1], imgs[16]), f"{np.count_nonzero(np.any(imgs[1] != imgs[16], -1))} pixels differ"
    assert np.mean(occs[1] == 1) > 0.05, "the objects block some shadow rays"
    assert np.array_equal(occs[1], occs[16]), f"{np.count_nonzero(occs[1] != occs[16])} shadow answers differ"

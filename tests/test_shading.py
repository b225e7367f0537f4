"""Shading regression tests: rt's float image against the float64 reference
tracer of tests/reference.py (written from extensions.md 8.1-8.3 and
ray-format.md, independently of kernels/shade.cl).

Each case writes its scene (one dict) as RAY text, renders it with rt through
rtcl (float32 kernels on the OpenCL device) and with the reference, and
compares:

* 8-bit values (rtcl.to_8bit, extensions.md 8.6): |diff| <= 1 (TOL_8BIT) on
  every "interior" pixel, i.e. one whose 3x3 neighbourhood has one ray-tree
  signature in the reference (same primitive hit by every ray of the tree,
  same shadow / spot-cone / front-behind / TIR decisions). Elsewhere a
  float32 hit or shadow test may legitimately flip. The excluded edge pixels
  are counted and bounded per case (max_edge: the share measured, rounded
  up, plus 0.02; the edge set is a function of the scene and the float64
  reference alone, not of rt, so the margin only absorbs the reference's own
  rounding elsewhere; the default 0.31 is the largest default case's 0.29
  plus that margin), and rt may differ there by
  more than 1 level on at most EDGE_FLIPS of them (a flip needs the pixel
  centre within float32 noise of an edge, which is rare).
* float radiance on interior pixels: |E_rt - E_ref| <= rtol |E_ref| + ATOL,
  rtol = RTOL_BASE + RTOL_PER_EXP * (largest exponent in the scene)
  + RTOL_SPAWN * (levels of the pixel's ray tree); RTOL_DOUBLE for
  --precision double. The constants below say why.
* rt's stats: no traversal-stack overflow, no loop limit reached.

Every case asserts it can fail: the compared region is non-empty (min_interior)
and the reference shows several distinct 8-bit colours there; most cases also
render a "mutant" reference (the scene with one deliberate bug, e.g. no
attenuation) and assert rt differs from it by more than the tolerance on
enough interior pixels.

Scenes are grouped so that cases with the same primitive types, light types
and depth share one kernel build (same -D defines; with_kernel_of adds unseen
tiny primitives to complete a feature set): 15 builds for 43 cases.

RT_SHADING_STATS=1 (with pytest -s) prints each case's edge count, worst
error relative to its tolerance and the edge flips.
"""
import os

import numpy as np
import pytest

import reference as ref
import rtcl
from rtcl.renderer import render

# -- tolerances --------------------------------------------------------------
# 8-bit: rt rounds a float32 E, the reference a float64 E; an E within a
# rounding error of a k+0.5 boundary can go either way, so one level.
TOL_8BIT = 1
# Float radiance. float32 has u = 2^-24 = 6e-8. A hit point, normal and
# N.L come out of ~10-20 roundings of numbers of the scene's size (the
# quadratic's sqrt, normalisations, object-space transforms, the scene
# numbers themselves stored as float32), i.e. relative errors ~1e-6; spawned
# rays start 1e-5 relative off the surface (shade.cl's offset), which moves
# secondary hits by ~1e-5 of the scene size. RTOL_BASE = 1e-4 covers that
# with a margin of ~10 over the measured worst case (1e-5, depth 0).
RTOL_BASE = 1e-4
# pow(x, e) turns a relative error dx/x into e * dx/x: with dx/x ~ 1e-6
# (R.V, axis.L), exponent 128 gives ~1.3e-4. Allow 4e-6 per unit of exponent
# (128 -> 5e-4), a margin of ~4 over that estimate.
RTOL_PER_EXP = 4e-6
# A reflected or transmitted ray starts off the surface by 1e-5 relative to
# the magnitudes involved (shade.cl's ray_offset; the spec only says "just off
# the surface"): ~2e-4 units in these scenes, where the reference's float64
# offset is ~1e-8, and the shifts compound over the bounces. On grazing mirror
# pixels the radiance changes by ~1.5 per unit of shift per bounce (measured
# by moving the reference's offset); measured worst cases 3.7e-4 at depth 1,
# 1.6e-3 at depth 2 (the corridor), and with the reference's offset set to
# rt's size these drop ~3x, which confirms the cause. So each pixel gets
# RTOL_SPAWN per level of its ray tree that hit something (depth 2: 3e-3,
# under an 8-bit level at E = 1; the 8-bit check above still applies).
RTOL_SPAWN = 1.5e-3
# --precision double: the kernels compute in double but the scene numbers are
# stored as float32 (relative 6e-8 each: positions, colours, the camera) and
# spawned rays start 1e-9 of the scene's extent (~1e-7 units) off the surface,
# so ~1e-6 relative at most after a few bounces; allow 1e-5 (no exponent or
# depth terms: those amplify float32 rounding, gone here).
RTOL_DOUBLE = 1e-5
# Absolute floor for values near 0 (the terminator, N.L -> 0, where the
# relative error is unbounded): N.L has an absolute error ~1e-6 per unit of
# light; 2e-5 is 1/200 of an 8-bit level, so it cannot hide a real error.
ATOL = 2e-5
# Edge pixels (excluded from the comparison) where rt may still differ by more
# than one level: at most this many per image.
EDGE_FLIPS = 3

STAT_STACK_OVERFLOW, STAT_LOOP_LIMIT = 6, 7  # columns of rt's per-pixel stats (kernels/layout.h)

# -- common scene pieces -----------------------------------------------------
CAM = {"eye": (0, 0, 6), "dir": (0, 0, -1), "up": (0, 1, 0), "half_angle": 14}
CAM_FLOOR = {"eye": (0, 2.0, 4.0), "dir": (0, -0.5, -1), "up": (0, 1, 0), "half_angle": 22}
BG = (0.05, 0.07, 0.1)


def mat(ambient=(0, 0, 0), diffuse=(0, 0, 0), specular=(0, 0, 0), emissive=(0, 0, 0), kshine=0.0, ktrans=0.0,
        refind=1.0):
    return dict(ambient=ambient, diffuse=diffuse, specular=specular, emissive=emissive, kshine=kshine,
                ktrans=ktrans, refind=refind)


def floor(m, y=-1.0, flip=False):
    """One big triangle (no diagonal edge through the picture), normal +y (-y if flip)."""
    v = ((-30, y, 10), (30, y, 10), (0, y, -50))
    return [{"type": "triangle", "material": m, "v": v[::-1] if flip else v}]


def wall(m, z):
    """One big triangle in the plane z, normal +z."""
    return [{"type": "triangle", "material": m, "v": ((-40, -40, z), (40, -40, z), (0, 40, z))}]


def sphere(m, c=(0, 0, 0), r=1.0):
    return {"type": "sphere", "material": m, "center": c, "radius": r}


MATTE = mat(ambient=(0.2, 0.2, 0.2), diffuse=(0.7, 0.5, 0.3), specular=(0.3, 0.3, 0.3), kshine=0.25)
FLOORM = mat(ambient=(0.1, 0.1, 0.1), diffuse=(0.4, 0.6, 0.5))


def scene(objects, lights, materials, camera=CAM, ambient=(0.1, 0.1, 0.1), background=BG, version="FALL2005"):
    return {"version": version, "camera": camera, "background": background, "ambient": ambient,
            "lights": lights, "materials": materials, "objects": objects}


def with_kernel_of(sc, *types):
    """Adds tiny objects of the given types far behind the camera, where no ray
    of these scenes goes (the reference traces them all the same), so that
    scenes share the kernel build of their feature set (the -D defines list
    the primitive types present)."""
    eye, d = np.array(sc["camera"]["eye"], float), np.array(sc["camera"]["dir"], float)
    c = eye - 200 * d / np.linalg.norm(d)
    m = next(iter(sc["materials"]))
    extra = []
    for k, t in enumerate(types):
        p = tuple(c + (0.5 * k, 0, 0))
        o = {"sphere": {"radius": 0.05, "center": p}, "box": {"center": p, "size": (0.1, 0.1, 0.1)},
             "triangle": {"v": (p, tuple(np.add(p, (0.1, 0, 0))), tuple(np.add(p, (0, 0.1, 0))))},
             "cylinder": {"base": p, "radius": 0.05, "length": 0.1},
             "cone": {"base": p, "radius": 0.05, "height": 0.1},
             "torus": {"center": p, "R": 0.05, "r": 0.02}}[t]
        extra.append(dict(o, type=t, material=m))
    return dict(sc, objects=list(sc["objects"]) + extra)


def max_exponent(sc):
    e = [128 * min(max(m.get("kshine", 0), 0), 1) for m in sc["materials"].values()]
    e += [128 * min(max(L["dropoff"], 0), 1) for L in sc["lights"] if L["type"] == "spot"]
    return max(e + [0])


# -- the comparison ----------------------------------------------------------


class Result:
    pass


@pytest.fixture
def check(tmp_path, cl_context, cl_queue):
    counter = [0]

    def run(sc, W=32, H=32, depth=0, contribution=0.0, max_edge=0.31, min_interior=0.5, min_colors=3,
            mutants=(), min_mutant=8, warnings=0, options=(), precision="float", color_shadows=False):
        """Renders sc with rt and the reference and compares them (see the module doc).

        mutants: (label, scene or None, mutations) whose reference rt must NOT
        match: at least min_mutant interior pixels beyond TOL_8BIT."""
        counter[0] += 1
        path = tmp_path / f"scene{counter[0]}.ray"
        path.write_text(ref.write_ray(sc))
        R = ref.render(sc, W, H, depth, contribution, color_shadows=color_shadows)
        opts = ("-k",) if color_shadows else ()
        with rtcl.Session(path, "-z", W, H, "-r", depth, "-c", contribution, "--precision", precision,
                          *opts, *options) as s:
            assert len(s.warnings) == warnings, s.warnings
            img, stats = render(s, cl_context, cl_queue)
        assert not stats[:, STAT_STACK_OVERFLOW].any(), "traversal stack overflow"
        assert not stats[:, STAT_LOOP_LIMIT].any(), "loop limit reached"
        img = img.astype(np.float64)
        assert img.shape == R.E.shape
        n = W * H
        inter = R.interior()
        edges = ~inter
        # the case can fail: a meaningful compared region with structure in it
        assert inter.sum() >= min_interior * n, f"only {inter.sum()} of {n} pixels compared"
        assert edges.sum() <= max_edge * n, f"{edges.sum()} of {n} pixels are edges (bound {max_edge})"
        r8, t8 = ref.to_8bit(R.E), rtcl.to_8bit(img).astype(np.int32)
        ncol = len(np.unique(r8[inter].reshape(-1, 3), axis=0))
        assert ncol >= min_colors, f"reference too uniform: {ncol} colours in the compared region"
        d8 = np.abs(t8 - r8).max(axis=2)
        bad = inter & (d8 > TOL_8BIT)
        if bad.any():
            ys, xs = np.nonzero(bad)
            lines = [f"  pixel (x={x}, y={y}): rt {t8[y, x]} ref {r8[y, x]} (E rt {img[y, x]} ref {R.E[y, x]})"
                     for y, x in list(zip(ys, xs))[:6]]
            raise AssertionError(f"{bad.sum()} interior pixels differ by > {TOL_8BIT}/255:\n" + "\n".join(lines))
        if precision == "double":
            rtol = np.full(R.E.shape, RTOL_DOUBLE)
        else:
            rtol = RTOL_BASE + RTOL_PER_EXP * max_exponent(sc) + RTOL_SPAWN * np.maximum(R.maxdepth, 0)[..., None]
        err = np.abs(img - R.E) - (rtol * np.abs(R.E) + ATOL)
        if os.environ.get("RT_SHADING_STATS"):
            rel = (np.abs(img - R.E) / (np.abs(R.E) + ATOL / rtol) / rtol).max(axis=2)[inter]
            print(f"\nSTATS edges {edges.sum()}/{n} ({edges.mean():.2f}) err/tol {rel.max():.2f} "
                  f"abs {np.abs(img - R.E).max(axis=2)[inter].max():.2e} rtol {rtol.max():.1e} flips "
                  f"{(edges & (d8 > TOL_8BIT)).sum()} d8max {d8[inter].max()}")
        fbad = inter & (err.max(axis=2) > 0)
        if fbad.any():
            y, x = np.argwhere(fbad)[0]
            raise AssertionError(f"{fbad.sum()} interior pixels beyond rtol {rtol[y, x, 0]:.1e} / atol {ATOL}: first "
                                 f"(x={x}, y={y}) rt {img[y, x]} ref {R.E[y, x]}")
        flips = edges & (d8 > TOL_8BIT)
        assert flips.sum() <= EDGE_FLIPS, f"{flips.sum()} edge pixels differ by > {TOL_8BIT}: {np.argwhere(flips)}"
        for label, msc, muts in mutants:
            M = ref.render(msc if msc is not None else sc, W, H, depth, contribution, mutations=muts,
                           color_shadows=color_shadows)
            both = inter & M.interior()
            dm = (np.abs(t8 - ref.to_8bit(M.E)).max(axis=2) > TOL_8BIT) & both
            assert dm.sum() >= min_mutant, f"mutant '{label}' is indistinguishable ({dm.sum()} pixels differ)"
        out = Result()
        out.ref, out.img, out.interior, out.r8, out.t8 = R, img, inter, r8, t8
        return out

    return run


# -- direct lighting on a sphere (sphere only, depth 0: one kernel) -----------


def test_directional_light_sphere(check):
    sc = scene([sphere("m")], [{"type": "dir", "color": (1, 0.9, 0.8), "dir": (-1, -1, -1)}], {"m": MATTE})
    check(sc, mutants=[("light travelling the other way", scene([sphere("m")], [
        {"type": "dir", "color": (1, 0.9, 0.8), "dir": (1, 1, 1)}], {"m": MATTE}), ())])


def test_point_light_sphere(check):
    L = {"type": "point", "color": (1, 1, 1), "pos": (2, 2, 3), "atten": (1, 0, 0)}
    sc = scene([sphere("m")], [L], {"m": MATTE})
    far = dict(L, pos=(20, 20, 30))  # a point light is not a directional one
    check(sc, mutants=[("light far away", scene([sphere("m")], [far], {"m": MATTE}), ())])


def test_ambient_and_emissive_terms(check):
    """No lights: EA = #ambient * CA on one sphere, EE alone on the other."""
    mats = {"amb": mat(ambient=(0.8, 0.6, 0.4), diffuse=(1, 1, 1), specular=(1, 1, 1)),
            "emi": mat(emissive=(0.3, 0.2, 0.9), diffuse=(1, 1, 1))}
    sc = scene([sphere("amb", (-1.1, 0, 0), 0.9), sphere("emi", (1.1, 0, 0), 0.9)], [], mats,
               ambient=(0.3, 0.5, 0.7))
    res = check(sc, max_edge=0.22, min_interior=0.4)
    R = res.ref
    a = res.interior & (R.hit == 0)
    e = res.interior & (R.hit == 1)
    assert a.sum() > 50 and e.sum() > 50
    # one float32 product of two float32-rounded inputs: a few ulps
    np.testing.assert_allclose(res.img[a], np.broadcast_to([0.24, 0.30, 0.28], (a.sum(), 3)), rtol=1e-6)
    np.testing.assert_allclose(res.img[e], np.broadcast_to([0.3, 0.2, 0.9], (e.sum(), 3)), rtol=1e-6)


def test_specular_highlight_exponent_64(check):
    """kshine 0.5 -> Phong exponent 64."""
    m = mat(ambient=(0.05, 0.05, 0.05), diffuse=(0.2, 0.1, 0.1), specular=(0.9, 0.9, 0.9), kshine=0.5)
    L = [{"type": "point", "color": (1, 1, 1), "pos": (3, 3, 6), "atten": (1, 0, 0)}]
    sc = scene([sphere("m")], L, {"m": m})
    alt = scene([sphere("m")], L, {"m": dict(m, kshine=0.5 / 128)})  # exponent 0.5 instead of 64
    res = check(sc, W=40, H=40, mutants=[("exponent kshine, not 128*kshine", alt, ())])
    assert res.ref.E.max() > 0.8  # the highlight is in the picture


def test_specular_kshine_zero_pow00(check):
    """kshine 0: pow(max(0, R.V), 0) = 1 even where R.V <= 0 (the rim, with the
    light along the view direction), so ES = CS * I over the whole lit side."""
    m = mat(ambient=(0.05, 0.05, 0.05), diffuse=(0.3, 0.2, 0.1), specular=(0.4, 0.4, 0.4), kshine=0.0)
    sc = scene([sphere("m")], [{"type": "dir", "color": (1, 1, 1), "dir": (0, 0, -1)}], {"m": m})
    check(sc, mutants=[("pow(0, 0) = 0", None, ("pow00_zero",))])


# -- spot, attenuation, shadows (sphere + triangles) --------------------------


SPOT = {"type": "spot", "color": (1.5, 1.5, 1.5), "pos": (0, 2.5, 0.5), "dir": (0, -1, -0.4), "atten": (1, 0, 0),
        "cutoff": 25, "dropoff": 0.05}


def test_spot_light_sphere(check):
    """A spot whose cone holds the whole sphere: spot factor max(0, axis.-L)^(128*dropoff)."""
    L = dict(SPOT, cutoff=60, dropoff=0.1)
    sc = scene([sphere("m", (0, -0.2, 0), 0.8)] + floor("f"), [L], {"m": MATTE, "f": FLOORM}, camera=CAM_FLOOR)
    check(sc, mutants=[("spot exponent dropoff, not 128*dropoff", None, ("spot_exponent_unscaled",))])


def test_spot_cone_edge(check):
    """The cutoff edge crosses the floor: lit inside, nothing outside (EA only)."""
    sc = scene([sphere("m", (0.8, -0.5, -1), 0.5)] + floor("f"), [SPOT], {"m": MATTE, "f": FLOORM}, camera=CAM_FLOOR)
    res = check(sc, mutants=[("spot exponent dropoff, not 128*dropoff", None, ("spot_exponent_unscaled",))])
    R = res.ref
    on_floor = res.interior & (R.hit >= 1)
    assert (on_floor & R.spot_in).sum() > 40 and (on_floor & R.spot_out).sum() > 40


def test_point_light_attenuation(check):
    L = {"type": "point", "color": (3, 3, 3), "pos": (0.5, 1.5, 1), "atten": (0.5, 0.3, 0.2)}
    sc = scene([sphere("m", (0, 0, -1), 0.7)] + floor("f"), [L], {"m": MATTE, "f": FLOORM}, camera=CAM_FLOOR)
    check(sc, mutants=[("no attenuation", None, ("no_attenuation",)),
                       ("attenuation 0.5 0.3 0", scene(sc["objects"], [dict(L, atten=(0.5, 0.3, 0))],
                                                       sc["materials"], camera=CAM_FLOOR), ())])


def test_input_clamping_and_sanitising(check):
    """kshine 2 -> 1 (exponent 128); spot dropoff 1.5 -> 1 (exponent 128);
    spot attenuation 0 0 0 -> 1 0 0 and point attenuation -1 0.4 0.1 -> 0 0.4 0.1
    (8.1: the spot's are sanitised like the point light's)."""
    m = dict(MATTE, kshine=2.0)
    spot = dict(SPOT, atten=(0, 0, 0), dropoff=1.5, cutoff=40)
    point = {"type": "point", "color": (1, 1, 1), "pos": (-1.5, 1, 1), "atten": (-1, 0.4, 0.1)}
    sc = scene([sphere("m", (0.3, -0.3, -1), 0.6)] + floor("f"), [spot, point], {"m": m, "f": FLOORM},
               camera=CAM_FLOOR)
    alt = scene(sc["objects"], [dict(spot, atten=(1e-3, 0, 0)), dict(point, atten=(1e-3, 0.4, 0.1))],
                sc["materials"], camera=CAM_FLOOR)
    check(sc, warnings=1, mutants=[("attenuation not sanitised (c -> 0)", alt, ())], min_mutant=20)


def test_sphere_shadow_on_triangle_floor(check):
    L = {"type": "dir", "color": (1, 1, 1), "dir": (0.8, -1, 0.4)}
    cam = {"eye": (0, 4, 2.5), "dir": (0, -1, -0.7), "up": (0, 1, 0), "half_angle": 22}
    # the floor's normal points down: seen from above it is lit on its back (N faces the ray)
    sc = scene([sphere("m", (-0.8, 0.0, -1.2), 0.7)] + floor("f", flip=True), [L], {"m": MATTE, "f": FLOORM},
               camera=cam)
    res = check(sc, mutants=[("no shadows", None, ("no_shadows",))], min_mutant=20)
    R = res.ref
    shadow = res.interior & (R.hit >= 1) & R.shadowed
    assert shadow.sum() > 20, shadow.sum()
    # in the shadow the floor has EA only
    np.testing.assert_allclose(res.img[shadow], np.broadcast_to([0.01, 0.01, 0.01], (shadow.sum(), 3)), rtol=1e-5)


def test_point_light_between_sphere_and_wall(check):
    """sphere - light - wall on one line: the shadow ray from the wall stops
    at the light, so the sphere behind the light casts no shadow there."""
    cam = {"eye": (0, 0, 10), "dir": (0, 0, -1), "up": (0, 1, 0), "half_angle": 22}
    L = {"type": "point", "color": (2, 2, 2), "pos": (0, 0, -2), "atten": (1, 0, 0)}
    sc = scene([sphere("m", (2.2, 0, 0.2), 1.4)] + wall("w", -4), [L], {"m": MATTE, "w": FLOORM}, camera=cam)
    res = check(sc, mutants=[("shadow rays past the light", None, ("shadow_past_light",))], min_mutant=20)
    assert not (res.interior & (res.ref.hit >= 1) & res.ref.shadowed).any()


def test_light_behind_transparent_surface(check):
    """ED = CD (1-kt) [front + kt * sum_behind I |N.L|]; depth 0 (no ET)."""
    mats = {"t": mat(ambient=(0.1, 0.1, 0.1), diffuse=(0.8, 0.7, 0.6), specular=(0.5, 0.5, 0.5), kshine=0.3,
                     ktrans=0.6)}
    lights = [{"type": "point", "color": (2, 2, 2), "pos": (0.3, 0.2, -1.2), "atten": (1, 0, 0)},
              {"type": "dir", "color": (0.3, 0.3, 0.3), "dir": (0.2, 0.1, -1)}]
    sc = with_kernel_of(scene(wall("t", 0), lights, mats, camera=CAM), "sphere")
    res = check(sc, mutants=[("no behind term", None, ("no_behind_term",))], min_mutant=50)
    assert (res.interior & res.ref.behind).sum() > 100


def test_color_shadows(check):
    """-k: CH = product of CD * kt over the surfaces crossed (a sphere twice):
    a coloured glass sphere's shadow is tinted, an opaque one's black."""
    mats = {"f": FLOORM, "o": MATTE,
            "g": mat(ambient=(0.05, 0.05, 0.05), diffuse=(0.9, 0.6, 0.3), specular=(0.2, 0.2, 0.2), kshine=0.5,
                     ktrans=0.8, refind=1.3)}
    L = [{"type": "point", "color": (2, 2, 2), "pos": (-2.5, 2.5, -1.2), "atten": (1, 0, 0.02)}]
    cam = {"eye": (0, 4, 2.5), "dir": (0, -1, -0.7), "up": (0, 1, 0), "half_angle": 24}
    sc = scene([sphere("g", (-1.0, -0.2, -1.5), 0.55), sphere("o", (-0.6, -0.5, 0.2), 0.4)] + floor("f"), L, mats,
               camera=cam)
    res = check(sc, W=40, H=40, color_shadows=True, min_mutant=10,
                mutants=[("only the first surface counts", None, ("color_shadow_once",)),
                         ("hard shadows", None, ("no_shadows",))])
    R = res.ref
    tinted = res.interior & (R.hit == 2) & R.shadowed & (res.img[..., 0] > 0.05)
    assert tinted.sum() > 15, tinted.sum()


# -- reflection: two facing mirrors and a sphere (depth 0, 1, 2, 3) ------------


def corridor(cs=0.8):
    """Two parallel mirrors (x = -1.5, x = 1.5; specular cs), an end wall and a
    sphere between them, lit by a point light inside the corridor."""
    cs = (cs, cs, cs) if np.ndim(cs) == 0 else tuple(cs)
    cam = {"eye": (0, 0.3, 5), "dir": (0, -0.05, -1), "up": (0, 1, 0), "half_angle": 22}
    mats = {"ma": mat(ambient=(0.1, 0.1, 0.2), diffuse=(0.1, 0.1, 0.3), specular=cs, kshine=1.0),
            "mb": mat(ambient=(0.1, 0.2, 0.1), diffuse=(0.1, 0.3, 0.1), specular=cs, kshine=1.0),
            "e": mat(ambient=(0.3, 0.3, 0.1), diffuse=(0.6, 0.6, 0.2)),
            "s": mat(ambient=(0.2, 0.1, 0.1), diffuse=(0.9, 0.2, 0.1), specular=(0.2, 0.2, 0.2), kshine=0.2)}
    left = [{"type": "triangle", "material": "ma", "v": ((-1.5, -40, 10), (-1.5, 0, -60), (-1.5, 40, 10))}]
    right = [{"type": "triangle", "material": "mb", "v": ((1.5, -40, 10), (1.5, 40, 10), (1.5, 0, -60))}]
    objs = left + right + wall("e", -20) + [sphere("s", (0.5, -0.3, -2.5), 0.7)]
    lights = [{"type": "point", "color": (1.5, 1.5, 1.5), "pos": (-0.5, 1.5, 1), "atten": (1, 0, 0.01)}]
    return scene(objs, lights, mats, camera=cam, background=(0.3, 0.3, 0.35))


@pytest.mark.parametrize("depth", [0, 1, 2])
def test_mirror_depth(check, depth):
    sc = corridor()
    res = check(sc, W=80, H=64, depth=depth, max_edge=0.32, min_interior=0.45)
    # rt at depth d must differ visibly from the reference at the other depths
    others = [ref.render(sc, 80, 64, d) for d in (0, 1, 2) if d != depth]
    for o in others:
        diff = (np.abs(ref.to_8bit(o.E) - res.t8).max(axis=2) > TOL_8BIT) & res.interior & o.interior()
        assert diff.sum() >= 20, diff.sum()
    assert res.ref.maxdepth.max() == depth


@pytest.mark.parametrize("limit, levels", [(0.5, 1), (0.6, 1), (0.7, 0)])
def test_contribution_limit(check, limit, levels):
    """Mirrors of specular (0.6, 0.45, 0.3), -r 3. The largest weight component
    decides: -c 0.5 keeps the first reflection (0.6; the mean would be 0.45)
    and cuts the second (0.36); -c 0.6 keeps it too (>=); -c 0.7 cuts all."""
    sc = corridor(cs=(0.6, 0.45, 0.3))
    res = check(sc, W=40, H=32, depth=3, contribution=limit, max_edge=0.39, min_interior=0.6)
    assert res.ref.maxdepth.max() == levels
    for d, c in ((3, 0.0), (levels + 1, 0.0)):
        o = ref.render(sc, 40, 32, d, c)
        diff = (np.abs(ref.to_8bit(o.E) - res.t8).max(axis=2) > TOL_8BIT) & res.interior & o.interior()
        assert diff.sum() >= 20, (d, c, diff.sum())


# -- refraction -----------------------------------------------------------------


def glass_scene(refind=1.5):
    """A glass sphere (ktrans 0.9, no specular: transmission only) before a
    wall of two colours meeting at x = 0.2; a point light between sphere and
    wall (so the sphere casts no shadow there, and lights it from behind)."""
    mats = {"a": mat(ambient=(0.3, 0.1, 0.1), diffuse=(0.3, 0.8, 0.6)),
            "b": mat(ambient=(0.1, 0.1, 0.4), diffuse=(0.8, 0.7, 0.1)),
            "g": mat(ambient=(0.02, 0.02, 0.02), diffuse=(0.95, 0.95, 1.0), ktrans=0.9, refind=refind)}
    back = [{"type": "triangle", "material": "a", "v": ((0.2, -40, -3), (0.2, 40, -3), (-60, 0, -3))},
            {"type": "triangle", "material": "b", "v": ((0.2, -40, -3), (60, 0, -3), (0.2, 40, -3))}]
    lights = [{"type": "point", "color": (1.5, 1.5, 1.5), "pos": (0.6, 0.4, -2), "atten": (1, 0, 0.05)},
              {"type": "dir", "color": (0.3, 0.3, 0.3), "dir": (-0.3, -0.2, -1)}]
    return with_kernel_of(scene(back + [sphere("g", (0, 0, 0), 1.1)], lights, mats, camera=CAM,
                                ambient=(0.3, 0.3, 0.3)), "box")


def test_glass_sphere_refraction(check):
    """Camera ray -> enters (eta 1/1.5) -> leaves (eta 1.5) -> the wall: depth 3."""
    res = check(glass_scene(), W=32, H=32, depth=3, max_edge=0.39, min_interior=0.5, min_colors=6,
                mutants=[("refind 1", glass_scene(1.0), ())], min_mutant=40)
    R = res.ref
    assert (res.interior & (R.hit == 2) & (R.maxdepth == 2)).sum() > 150  # through the sphere to the wall


def test_transparency_clamping(check):
    """ktrans 1.4 -> 1 (clear: no ED, ET weight CD) and refind 0.6 -> 1 (no
    bending), each with a warning (8.1)."""
    sc = glass_scene()
    sc["materials"] = dict(sc["materials"], g=dict(sc["materials"]["g"], ktrans=1.4, refind=0.6))
    res = check(sc, depth=3, warnings=2, max_edge=0.45, min_interior=0.5, min_colors=6)
    bent = ref.render(glass_scene(), 32, 32, 3)
    assert ((np.abs(ref.to_8bit(bent.E) - res.t8).max(axis=2) > 1) & res.interior).sum() > 40


def pane_scene(facing_camera=False):
    """A thin transparent triangle (refind 1.5) tilted 42 deg about y, its
    normal (v1-v0)x(v2-v0) pointing away from the camera; a lit wall behind."""
    a = np.radians(42)
    u, v = np.array([np.cos(a), 0, -np.sin(a)]), np.array([0, 1.0, 0])
    A = -20 * u - 20 * v
    B, C = A + 60 * v, A + 60 * u
    if facing_camera:
        B, C = C, B
    mats = {"p": mat(ambient=(0.05, 0.05, 0.05), diffuse=(0.9, 0.95, 1.0), specular=(0.1, 0.1, 0.1), kshine=0.5,
                     ktrans=0.8, refind=1.5),
            "w": mat(ambient=(0.2, 0.1, 0.1), diffuse=(0.4, 0.7, 0.5))}
    objs = [{"type": "triangle", "material": "p", "v": (tuple(A), tuple(B), tuple(C))}] + wall("w", -4)
    L = [{"type": "point", "color": (2, 2, 2), "pos": (0.5, 0.5, -2.5), "atten": (1, 0, 0.05)}]
    return with_kernel_of(scene(objs, L, mats, camera=CAM, background=(0.3, 0.3, 0.6)), "box", "sphere")


def test_refraction_back_facing_triangle(check):
    """d.Ng > 0 on a back-facing triangle means leaving (8.3): eta = refind,
    so beyond asin(1/1.5) = 41.8 deg of incidence (the right part of the
    picture) total internal reflection, ET = 0; on the left the wall shows."""
    res = check(pane_scene(), depth=3, max_edge=0.14, min_interior=0.7,
                mutants=[("the same pane facing the camera (entering)", pane_scene(True), ())], min_mutant=100)
    assert (res.interior & res.ref.tir).sum() > 200 and (res.interior & ~res.ref.tir).sum() > 200


def octahedron(m, r=1.0):
    """Eight triangles, counter-clockwise seen from outside (normals outward)."""
    tris = []
    for sx in (1, -1):
        for sy in (1, -1):
            for sz in (1, -1):
                a, b, c = (sx * r, 0, 0), (0, sy * r, 0), (0, 0, sz * r)
                tris.append({"type": "triangle", "material": m, "v": (a, b, c) if sx * sy * sz > 0 else (a, c, b)})
    return tris


def glass_mesh_scene(mirrored):
    """A glass octahedron made of triangles (closed, normals outward) in front
    of the two-coloured wall. mirrored: inside a group #scale -1 1 1, which maps
    the octahedron onto itself (so the picture must not change) but reverses
    the winding of every triangle."""
    sc = glass_scene()
    mesh = octahedron("g", 1.1)
    if mirrored:
        mesh = [{"type": "group", "transform": [("scale", -1, 1, 1)], "children": mesh}]
    g = {"type": "group", "transform": [("rotate", 25, 0.3, 1, 0.2)], "children": mesh}
    objs = [o for o in sc["objects"] if o["type"] != "sphere" or o["radius"] < 0.1]
    return with_kernel_of(dict(sc, objects=objs + [g]), "sphere")


def test_glass_triangle_mesh(check):
    res = check(glass_mesh_scene(False), depth=3, max_edge=0.39, min_interior=0.45, min_colors=6)
    assert res.ref.maxdepth.max() >= 2


def test_glass_triangle_mesh_mirrored(check):
    """A mirror transform that maps a closed glass mesh onto itself must not
    change the picture: the outward normals must stay outward."""
    plain = ref.render(glass_mesh_scene(False), 32, 32, 3)
    mirrored = glass_mesh_scene(True)
    np.testing.assert_allclose(ref.render(mirrored, 32, 32, 3).E, plain.E, atol=1e-9)  # the reference agrees
    check(mirrored, depth=3, max_edge=0.39, min_interior=0.45, min_colors=6)


def tir_scene(tir_bg=(0.2, 0.5, 0.8)):
    """A thick slab (box, refind 2, critical angle 30 deg) seen through its top
    face at 45 deg: inside, the rays meet the side face at ~69 deg."""
    cam = {"eye": (-4, 7, 0.3), "dir": (1, -1, -0.05), "up": (0, 1, 0), "half_angle": 16}
    mats = {"g": mat(ambient=(0.05, 0.05, 0.05), diffuse=(0.8, 0.9, 1.0), specular=(0.3, 0.3, 0.3),
                     kshine=0.5, ktrans=0.9, refind=2.0)}
    box = {"type": "box", "material": "g", "center": (0, 0, 0), "size": (1.0, 6, 2)}
    lights = [{"type": "dir", "color": (0.8, 0.8, 0.8), "dir": (0.2, -1, -0.3)}]
    return with_kernel_of(scene([box], lights, mats, camera=cam, background=tir_bg), "sphere", "triangle")


def test_total_internal_reflection(check):
    """TIR at the side face: no transmitted ray, ET = 0 (a bright background
    would show through if the ray escaped)."""
    res = check(tir_scene(), W=32, H=32, depth=3, max_edge=0.25, min_interior=0.3,
                mutants=[("TIR transmits along the face", None, ("tir_grazing",))], min_mutant=20)
    assert (res.interior & res.ref.tir).sum() > 50


# -- the six primitives under non-uniform scale and rotation --------------------

PRIMS = {
    "sphere": {"type": "sphere", "center": (0.1, 0, 0), "radius": 1.0},
    "triangle": {"type": "triangle", "v": ((-1.2, -1, 0), (1.3, -0.8, 0.2), (0.1, 1.2, -0.1))},
    "box": {"type": "box", "center": (0, 0, 0), "size": (1.4, 1.0, 0.8)},
    "cylinder": {"type": "cylinder", "base": (0, 0, -1), "radius": 0.6, "length": 2.0},
    "cone": {"type": "cone", "base": (0, 0, -1), "radius": 0.9, "height": 2.0},
    "torus": {"type": "torus", "center": (0, 0, 0), "R": 0.9, "r": 0.35},
}
PRIM_MAT = {"p": mat(ambient=(0.2, 0.2, 0.2), diffuse=(0.7, 0.6, 0.5), emissive=(0.12, 0.12, 0.12),
                     specular=(0.3, 0.3, 0.3), kshine=0.2)}
PRIM_CAM = {"eye": (0, 0, 6), "dir": (0, 0, -1), "up": (0, 1, 0), "half_angle": 15}
PRIM_LIGHT = [{"type": "point", "color": (1.2, 1.2, 1.2), "pos": (1.5, 2.5, 3), "atten": (1, 0, 0.02)}]


def _mat2002():
    """A FALL2002 matrix: translate . rotate(50 about (1,2,0.5)) . shear . scale(1.3, 0.6, 0.9)."""
    sh = np.eye(4)
    sh[0, 1] = 0.3
    m = ref.translate(0.1, -0.1, 0) @ ref.rotate(50, 1, 2, 0.5) @ sh @ ref.scale(1.3, 0.6, 0.9)
    m[3] = (0.1, -0.2, 0.05, 1.5)  # the bottom row is read but ignored (ray-format.md 6.1)
    return [float(x) for x in m.ravel()]


def prim_scene(name, version):
    p = dict(PRIMS[name], material="p")
    if version == "FALL2005":
        g = {"type": "group", "transform": [("translate", 0.1, 0, 0), ("rotate", 35, 1, 0.3, 0.2),
                                            ("scale", 1.4, 0.7, 1.1)], "children": [p]}
    else:
        if name in ("cylinder", "cone"):
            p["closed"] = True
        if name == "box":
            p["size"] = (-1.4, 1.0, -0.8)  # absolute values are taken
        g = {"type": "group", "matrix": _mat2002(), "children": [p]}
    sc = scene([g], PRIM_LIGHT, PRIM_MAT, camera=PRIM_CAM, ambient=(0.2, 0.2, 0.2), background=(0, 0, 0),
               version=version)
    return with_kernel_of(sc, *PRIMS)


@pytest.mark.parametrize("version", ["FALL2005", "FALL2002"])
@pytest.mark.parametrize("name", list(PRIMS))
def test_primitive_silhouette_transformed(check, name, version):
    sc = prim_scene(name, version)
    res = check(sc, W=32, H=32, max_edge=0.34, min_interior=0.5, min_colors=4,
                mutants=[("no transform", dict(sc, objects=[sc["objects"][0]["children"][0]]), ())])
    # the hit mask: every hit pixel is at least the emissive 0.12, the background 0
    R = res.ref
    mask_ref = R.hit >= 0
    mask_rt = res.img.max(axis=2) > 0.06
    assert mask_ref.sum() > 60 and (~mask_ref).sum() > 60
    wrong = mask_rt != mask_ref
    assert not (wrong & res.interior).any()
    assert wrong.sum() <= EDGE_FLIPS, np.argwhere(wrong)


def test_nested_groups(check):
    """world = parent . child: a torus scaled in an inner group, rotated and
    moved by the outer one; a sphere in the outer group only."""
    inner = {"type": "group", "transform": [("scale", 1.0, 0.5, 1.5)],
             "children": [{"type": "torus", "material": "p", "center": (0, 0, 0), "R": 0.9, "r": 0.3}]}
    outer = {"type": "group", "transform": [("translate", 0.2, 0.1, 0), ("rotate", 60, 1, 0, 0)],
             "children": [inner, {"type": "sphere", "material": "p", "center": (0, 0, 0), "radius": 0.35}]}
    sc = with_kernel_of(scene([outer], PRIM_LIGHT, PRIM_MAT, camera=PRIM_CAM, ambient=(0.2, 0.2, 0.2),
                              background=(0, 0, 0)), *PRIMS)
    swapped = dict(outer, transform=outer["transform"][::-1])  # T R vs R T
    check(sc, min_colors=4, mutants=[("transforms in the other order", dict(sc, objects=[swapped] + sc["objects"][1:]),
                                      ())])


def cluttered_scene():
    """Nine transformed primitives on a floor, lit by a point light: many
    primitives in the acceleration structure, transformed bounds, shadow
    rays crossing cells."""
    mats = {"f": FLOORM, "a": MATTE,
            "b": mat(ambient=(0.1, 0.1, 0.2), diffuse=(0.2, 0.4, 0.9), specular=(0.5, 0.5, 0.5), kshine=0.4)}
    kinds = ["sphere", "box", "torus", "cone", "cylinder", "sphere", "torus", "box", "cone"]
    objs = floor("f", -1.0)
    for k, name in enumerate(kinds):
        x, z = (k % 3 - 1) * 1.6, (k // 3 - 1) * 1.6 - 1.0
        p = dict(PRIMS[name], material="ab"[k % 2])
        if name in ("cylinder", "cone"):
            p["closed"] = True
        objs.append({"type": "group", "transform": [("translate", x, -0.45, z), ("rotate", 25 * k, 0.3, 1, 0.2),
                                                    ("scale", 0.7, 0.5, 0.6)], "children": [p]})
    L = [{"type": "point", "color": (1.6, 1.6, 1.6), "pos": (1.5, 3, 2), "atten": (1, 0, 0.02)}]
    cam = {"eye": (0, 3.2, 2.4), "dir": (0, -1, -0.9), "up": (0, 1, 0), "half_angle": 30}
    return scene(objs, L, mats, camera=cam)


@pytest.mark.parametrize("options", [("--accel", "bbox"), ("--accel", "octree"),
                                     ("--accel", "octree", "--octree-leaf", 1, "--octree-depth", 6)],
                         ids=["bbox", "octree", "octree-leaf1"])
def test_cluttered_scene_accelerators(check, options):
    res = check(cluttered_scene(), W=48, H=48, options=options, max_edge=0.40, min_interior=0.5, min_colors=10)
    seen = set(res.ref.hit[res.interior].ravel())
    assert len(seen) >= 9, seen  # the floor and most of the nine objects have compared pixels


@pytest.mark.parametrize("case", ["corridor", "glass_and_tir"])
def test_double_precision(check, case):
    """With --precision double the float32 noise is gone: a much tighter float check."""
    if case == "corridor":
        check(corridor(), W=80, H=64, depth=2, max_edge=0.32, min_interior=0.45, precision="double")
    else:
        check(glass_scene(), W=32, H=32, depth=3, max_edge=0.39, min_interior=0.5, precision="double")
        check(tir_scene(), W=32, H=32, depth=3, max_edge=0.25, min_interior=0.3, precision="double")

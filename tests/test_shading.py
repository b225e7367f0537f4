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
  are counted and bounded per case (max_edge), and rt may differ there by
  more than 1 level on at most EDGE_FLIPS of them (a flip needs the pixel
  centre within float32 noise of an edge, which is rare).
* float radiance on interior pixels: |E_rt - E_ref| <= rtol |E_ref| + ATOL,
  rtol = RTOL_BASE + RTOL_PER_EXP * (largest exponent in the scene), see the
  constants below for why.

Every case asserts it can fail: the compared region is non-empty (min_interior)
and the reference shows several distinct 8-bit colours there; most cases also
render a "mutant" reference (the scene with one deliberate bug, e.g. no
attenuation) and assert rt differs from it by more than the tolerance on
enough interior pixels.

Scenes are grouped so that cases with the same primitive types, light types
and depth share one kernel build (same -D defines).
"""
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
# with a margin of ~10 over the measured worst case (~1e-5 at depth 3).
RTOL_BASE = 1e-4
# pow(x, e) turns a relative error dx/x into e * dx/x: with dx/x ~ 1e-6
# (R.V, axis.L), exponent 128 gives ~1.3e-4. Allow 4e-6 per unit of exponent
# (128 -> 5e-4), a margin of ~4 over that estimate.
RTOL_PER_EXP = 4e-6
# Absolute floor for values near 0 (the terminator, N.L -> 0, where the
# relative error is unbounded): N.L has an absolute error ~1e-6 per unit of
# light; 2e-5 is 1/200 of an 8-bit level, so it cannot hide a real error.
ATOL = 2e-5
# Edge pixels (excluded from the comparison) where rt may still differ by more
# than one level: at most this many per image.
EDGE_FLIPS = 3

# -- common scene pieces -----------------------------------------------------
CAM = {"eye": (0, 0, 6), "dir": (0, 0, -1), "up": (0, 1, 0), "half_angle": 14}
CAM_FLOOR = {"eye": (0, 1.8, 6), "dir": (0, -0.35, -1), "up": (0, 1, 0), "half_angle": 20}
BG = (0.05, 0.07, 0.1)


def mat(ambient=(0, 0, 0), diffuse=(0, 0, 0), specular=(0, 0, 0), emissive=(0, 0, 0), kshine=0.0, ktrans=0.0,
        refind=1.0):
    return dict(ambient=ambient, diffuse=diffuse, specular=specular, emissive=emissive, kshine=kshine,
                ktrans=ktrans, refind=refind)


def quad(m, a, b, c, d):
    """Two triangles a b c, a c d (counter-clockwise seen from the front)."""
    return [{"type": "triangle", "material": m, "v": (a, b, c)}, {"type": "triangle", "material": m, "v": (a, c, d)}]


def floor(m, y=-1.0, x=4.0, z0=-6.0, z1=4.0):
    return quad(m, (-x, y, z1), (x, y, z1), (x, y, z0), (-x, y, z0))


def sphere(m, c=(0, 0, 0), r=1.0):
    return {"type": "sphere", "material": m, "center": c, "radius": r}


MATTE = mat(ambient=(0.2, 0.2, 0.2), diffuse=(0.7, 0.5, 0.3), specular=(0.3, 0.3, 0.3), kshine=0.25)
FLOORM = mat(ambient=(0.1, 0.1, 0.1), diffuse=(0.4, 0.6, 0.5))


def scene(objects, lights, materials, camera=CAM, ambient=(0.1, 0.1, 0.1), background=BG, version="FALL2005"):
    return {"version": version, "camera": camera, "background": background, "ambient": ambient,
            "lights": lights, "materials": materials, "objects": objects}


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

    def run(sc, W=32, H=32, depth=0, contribution=0.0, max_edge=0.35, min_interior=0.5, min_colors=3,
            mutants=(), min_mutant=8):
        """Renders sc with rt and the reference and compares them (see the module doc).

        mutants: (label, scene or None, mutations) whose reference rt must NOT
        match: at least min_mutant interior pixels beyond TOL_8BIT."""
        counter[0] += 1
        path = tmp_path / f"scene{counter[0]}.ray"
        path.write_text(ref.write_ray(sc))
        R = ref.render(sc, W, H, depth, contribution)
        with rtcl.Session(path, "-z", W, H, "-r", depth, "-c", contribution) as s:
            assert not s.warnings, s.warnings
            img, _ = render(s, cl_context, cl_queue)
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
        rtol = RTOL_BASE + RTOL_PER_EXP * max_exponent(sc)
        err = np.abs(img - R.E) - (rtol * np.abs(R.E) + ATOL)
        fbad = inter & (err.max(axis=2) > 0)
        if fbad.any():
            y, x = np.argwhere(fbad)[0]
            raise AssertionError(f"{fbad.sum()} interior pixels beyond rtol {rtol:.1e} / atol {ATOL}: first "
                                 f"(x={x}, y={y}) rt {img[y, x]} ref {R.E[y, x]}")
        flips = edges & (d8 > TOL_8BIT)
        assert flips.sum() <= EDGE_FLIPS, f"{flips.sum()} edge pixels differ by > {TOL_8BIT}: {np.argwhere(flips)}"
        for label, msc, muts in mutants:
            M = ref.render(msc if msc is not None else sc, W, H, depth, contribution, mutations=muts)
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
    res = check(sc, max_edge=0.4, min_interior=0.4)
    R = res.ref
    a = res.interior & (R.hit == 0)
    e = res.interior & (R.hit == 1)
    assert a.sum() > 50 and e.sum() > 50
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


SPOT = {"type": "spot", "color": (1.5, 1.5, 1.5), "pos": (0, 3, 1), "dir": (0, -1, -0.4), "atten": (1, 0, 0),
        "cutoff": 30, "dropoff": 0.05}


def test_spot_light_sphere(check):
    """A spot whose cone holds the whole sphere: spot factor max(0, axis.-L)^(128*dropoff)."""
    L = dict(SPOT, cutoff=60, dropoff=0.1)
    sc = scene([sphere("m", (0, -0.2, 0), 0.8)] + floor("f"), [L], {"m": MATTE, "f": FLOORM}, camera=CAM_FLOOR)
    check(sc, mutants=[("spot exponent dropoff, not 128*dropoff", None, ("spot_exponent_unscaled",))])


def test_spot_cone_edge(check):
    """The cutoff edge crosses the floor: lit inside, nothing outside (EA only)."""
    sc = scene([sphere("m", (0.8, -0.5, -1), 0.5)] + floor("f"), [SPOT], {"m": MATTE, "f": FLOORM}, camera=CAM_FLOOR)
    res = check(sc, mutants=[("spot exponent dropoff, not 128*dropoff", None, ("spot_exponent_unscaled",)),
                             ("cutoff 35", scene(sc["objects"], [dict(SPOT, cutoff=35)], sc["materials"],
                                                 camera=CAM_FLOOR), ())], min_mutant=4)
    R = res.ref
    on_floor = res.interior & (R.hit >= 1)
    assert (on_floor & R.spot_in).sum() > 40 and (on_floor & R.spot_out).sum() > 40


def test_point_light_attenuation(check):
    L = {"type": "point", "color": (3, 3, 3), "pos": (0.5, 1.5, 1), "atten": (0.5, 0.3, 0.2)}
    sc = scene([sphere("m", (0, 0, -1), 0.7)] + floor("f"), [L], {"m": MATTE, "f": FLOORM}, camera=CAM_FLOOR)
    check(sc, mutants=[("no attenuation", None, ("no_attenuation",)),
                       ("attenuation 0.5 0.3 0", scene(sc["objects"], [dict(L, atten=(0.5, 0.3, 0))],
                                                       sc["materials"], camera=CAM_FLOOR), ())])


def test_sphere_shadow_on_triangle_floor(check):
    L = {"type": "dir", "color": (1, 1, 1), "dir": (0.5, -1, -0.3)}
    sc = scene([sphere("m", (0, -0.2, -0.5), 0.6)] + floor("f"), [L], {"m": MATTE, "f": FLOORM}, camera=CAM_FLOOR)
    res = check(sc)
    R = res.ref
    shadow = res.interior & (R.hit >= 1) & R.shadowed
    assert shadow.sum() > 20, shadow.sum()
    # in the shadow the floor has EA only
    np.testing.assert_allclose(res.img[shadow], np.broadcast_to([0.01, 0.01, 0.01], (shadow.sum(), 3)), rtol=1e-5)


def test_point_light_between_sphere_and_wall(check):
    """sphere - light - wall on one line: the shadow ray from the wall stops
    at the light, so the sphere behind the light casts no shadow there."""
    cam = {"eye": (0, 0, 10), "dir": (0, 0, -1), "up": (0, 1, 0), "half_angle": 22}
    wall = quad("w", (-5, -5, -4), (5, -5, -4), (5, 5, -4), (-5, 5, -4))
    L = {"type": "point", "color": (2, 2, 2), "pos": (0, 0, -2), "atten": (1, 0, 0)}
    sc = scene([sphere("m", (2.2, 0, 0.2), 1.4)] + wall, [L], {"m": MATTE, "w": FLOORM}, camera=cam)
    res = check(sc, mutants=[("shadow rays past the light", None, ("shadow_past_light",))], min_mutant=20)
    assert not (res.interior & (res.ref.hit >= 1) & res.ref.shadowed).any()


def test_light_behind_transparent_surface(check):
    """ED = CD (1-kt) [front + kt * sum_behind I |N.L|]; depth 0 (no ET)."""
    mats = {"t": mat(ambient=(0.1, 0.1, 0.1), diffuse=(0.8, 0.7, 0.6), specular=(0.5, 0.5, 0.5), kshine=0.3,
                     ktrans=0.6), "o": MATTE}
    pane = quad("t", (-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0))
    lights = [{"type": "point", "color": (2, 2, 2), "pos": (0.7, 0.5, -1.2), "atten": (1, 0, 0)},
              {"type": "dir", "color": (0.3, 0.3, 0.3), "dir": (0.2, 0.1, -1)}]
    sc = scene(pane + [sphere("o", (-1.5, -1.5, -2), 0.6)], lights, mats, camera=CAM)
    res = check(sc, mutants=[("no behind term", None, ("no_behind_term",))], min_mutant=50)
    assert (res.interior & res.ref.behind).sum() > 100


# -- reflection: two facing mirrors and a sphere (depth 0, 1, 2, 3) ------------


def corridor(cs=0.8):
    cam = {"eye": (0, 0.3, 8), "dir": (0, -0.05, -1), "up": (0, 1, 0), "half_angle": 22}
    mats = {"ma": mat(ambient=(0.1, 0.1, 0.2), diffuse=(0.1, 0.1, 0.3), specular=(cs, cs, cs), kshine=1.0),
            "mb": mat(ambient=(0.1, 0.2, 0.1), diffuse=(0.1, 0.3, 0.1), specular=(cs, cs, cs), kshine=1.0),
            "s": mat(ambient=(0.2, 0.1, 0.1), diffuse=(0.9, 0.2, 0.1), specular=(0.2, 0.2, 0.2), kshine=0.2)}
    left = quad("ma", (-2, -3, 3), (-2, -3, -6), (-2, 3, -6), (-2, 3, 3))
    right = quad("mb", (2, -3, -6), (2, -3, 3), (2, 3, 3), (2, 3, -6))
    objs = left + right + [sphere("s", (0.6, -0.3, -2.5), 0.8)]
    lights = [{"type": "dir", "color": (1, 1, 1), "dir": (0.3, -1, -0.5)}]
    return scene(objs, lights, mats, camera=cam, background=(0.3, 0.3, 0.35))


@pytest.mark.parametrize("depth", [0, 1, 2])
def test_mirror_depth(check, depth):
    sc = corridor()
    res = check(sc, W=40, H=32, depth=depth, max_edge=0.4, min_interior=0.4)
    # rt at depth d must differ visibly from the reference at the other depths
    others = [ref.render(sc, 40, 32, d) for d in (0, 1, 2) if d != depth]
    for o in others:
        diff = (np.abs(ref.to_8bit(o.E) - res.t8).max(axis=2) > TOL_8BIT) & res.interior & o.interior()
        assert diff.sum() >= 20, diff.sum()
    assert res.ref.maxdepth.max() == depth


@pytest.mark.parametrize("limit, levels", [(0.5, 1), (0.7, 0)])
def test_contribution_limit(check, limit, levels):
    """Specular 0.6 mirrors, -r 3: -c 0.5 keeps the first reflection (weight
    0.6) and cuts the second (0.36); -c 0.7 cuts every reflection."""
    sc = corridor(cs=0.6)
    res = check(sc, W=40, H=32, depth=3, contribution=limit, max_edge=0.4, min_interior=0.4)
    assert res.ref.maxdepth.max() == levels
    for d, c in ((3, 0.0), (levels + 1, 0.0)):
        o = ref.render(sc, 40, 32, d, c)
        diff = (np.abs(ref.to_8bit(o.E) - res.t8).max(axis=2) > TOL_8BIT) & res.interior & o.interior()
        assert diff.sum() >= 20, (d, c, diff.sum())


# -- refraction -----------------------------------------------------------------


def stripes(z=-3.0):
    cols = [(0.9, 0.2, 0.2), (0.2, 0.9, 0.2), (0.2, 0.2, 0.9), (0.9, 0.9, 0.2)]
    objs, mats = [], {}
    for k, c in enumerate(cols):
        x0 = -3 + 1.5 * k
        mats[f"s{k}"] = mat(ambient=c, diffuse=c)
        objs += quad(f"s{k}", (x0, -3, z), (x0 + 1.5, -3, z), (x0 + 1.5, 3, z), (x0, 3, z))
    return objs, mats


def test_glass_sphere_refraction(check):
    objs, mats = stripes()
    mats["g"] = mat(ambient=(0.02, 0.02, 0.02), diffuse=(0.95, 0.95, 1.0), specular=(0.15, 0.15, 0.15),
                    kshine=0.6, ktrans=0.9, refind=1.5)
    lights = [{"type": "dir", "color": (0.7, 0.7, 0.7), "dir": (0.3, -0.4, -1)}]
    sc = scene(objs + [sphere("g", (0, 0, 0), 1.0)], lights, mats, camera=CAM, ambient=(0.3, 0.3, 0.3))
    res = check(sc, W=32, H=32, depth=3, max_edge=0.45, min_interior=0.35, min_colors=6,
                mutants=[("refind 1", scene(sc["objects"], lights, dict(mats, g=dict(mats["g"], refind=1.0)),
                                            camera=CAM, ambient=(0.3, 0.3, 0.3)), ())])
    assert res.ref.maxdepth.max() >= 2


def test_total_internal_reflection(check):
    """A thick slab (box, refind 2, critical angle 30 deg) seen through its top
    face at 45 deg: inside, the rays meet the side face at ~69 deg: TIR, ET = 0."""
    cam = {"eye": (-4, 7, 0.3), "dir": (1, -1, -0.05), "up": (0, 1, 0), "half_angle": 16}
    mats = {"g": mat(ambient=(0.05, 0.05, 0.05), diffuse=(0.8, 0.9, 1.0), specular=(0.3, 0.3, 0.3),
                     kshine=0.5, ktrans=0.9, refind=2.0)}
    box = {"type": "box", "material": "g", "center": (0, 0, 0), "size": (1.0, 6, 2)}
    lights = [{"type": "dir", "color": (0.8, 0.8, 0.8), "dir": (0.2, -1, -0.3)}]
    sc = scene([box], lights, mats, camera=cam, background=(0.2, 0.5, 0.8))
    res = check(sc, W=32, H=32, depth=3, max_edge=0.4, min_interior=0.3,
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
PRIM_CAM = {"eye": (0, 0, 8), "dir": (0, 0, -1), "up": (0, 1, 0), "half_angle": 15}
PRIM_LIGHT = [{"type": "dir", "color": (1, 1, 1), "dir": (-0.4, -0.7, -1)}]


def _mat2002():
    """A FALL2002 matrix: translate . rotate(50 about (1,2,0.5)) . shear . scale(1.3, 0.6, 0.9)."""
    sh = np.eye(4)
    sh[0, 1] = 0.3
    m = ref.translate(0.1, -0.1, 0) @ ref.rotate(50, 1, 2, 0.5) @ sh @ ref.scale(1.3, 0.6, 0.9)
    return [float(x) for x in m.ravel()]


def prim_scene(name, version):
    p = dict(PRIMS[name], material="p")
    if version == "FALL2005":
        g = {"type": "group", "transform": [("translate", 0.1, 0, 0), ("rotate", 35, 1, 0.3, 0.2),
                                            ("scale", 1.4, 0.7, 1.1)], "children": [p]}
    else:
        if name in ("cylinder", "cone"):
            p["closed"] = True
        g = {"type": "group", "matrix": _mat2002(), "children": [p]}
    return scene([g], PRIM_LIGHT, PRIM_MAT, camera=PRIM_CAM, ambient=(0.2, 0.2, 0.2), background=(0, 0, 0),
                 version=version)


@pytest.mark.parametrize("version", ["FALL2005", "FALL2002"])
@pytest.mark.parametrize("name", list(PRIMS))
def test_primitive_silhouette_transformed(check, name, version):
    sc = prim_scene(name, version)
    res = check(sc, W=32, H=32, max_edge=0.35, min_interior=0.5, min_colors=4,
                mutants=[("no transform", scene([dict(PRIMS[name], material="p",
                                                      closed=version == "FALL2002")], PRIM_LIGHT, PRIM_MAT,
                                                 camera=PRIM_CAM, ambient=(0.2, 0.2, 0.2), background=(0, 0, 0)),
                          ())])
    # the hit mask: every hit pixel is at least the emissive 0.12, the background 0
    R = res.ref
    mask_ref = R.hit >= 0
    mask_rt = res.img.max(axis=2) > 0.06
    assert mask_ref.sum() > 60 and (~mask_ref).sum() > 60
    wrong = mask_rt != mask_ref
    assert not (wrong & res.interior).any()
    assert wrong.sum() <= EDGE_FLIPS, np.argwhere(wrong)

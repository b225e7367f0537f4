"""The fast cases of the stability suite (bench/stability/cases.py; the full tables are
bench/stability/REPORT.md): scene scales, offsets, watertight meshes, tori, total internal
reflection. Small images (48x36 .. 64x48) so the whole file runs in about 15 s.

Tolerances: a failing pixel is one 0.01 of linear radiance (2.55 8-bit levels) from the
trusted image off its edges (cases.TOL; edges, at most cases.MAX_EDGE_SHARE of the image,
are not compared): a pixel thrown wholly into or out of shadow, or off the object, is far
beyond that. Correct renders at another scale or offset differ by at most 3.3e-4 there
(measured), so the tolerance is far from both, and a correct render has 0 failing pixels:
the tests ask for exactly 0.
"""
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "bench" / "stability"))
import cases as C  # noqa: E402

SIZE = (48, 36)


@pytest.mark.parametrize("prim", C.PRIMS)
def test_scale_invariant_in_float(prim):
    # the extremes of 1e-4 .. 1e6: a fixed epsilon fails at one end or the other
    rows = C.scale_case(prim, (1e-4, 1e6), SIZE, ("float",))
    for r in rows:
        assert C.bad(r) == 0, r
        assert r["rmse"] < 1e-4, r  # ulps of rounding only (measured: <= 1e-5)


def test_naive_spawn_rules_fail():
    # the demonstration of the report: no offset -> acne at every scale; a fixed 1e-4 ->
    # acne at 1e6 and a leak at the contact shadow at 1e-4; rt's relative rule -> none
    rows = {(r["rule"], r["scale"]): r for r in C.naive_scale_table((1e-4, 1.0, 1e6), *SIZE)}
    assert rows[("none", 1.0)]["acne"] > 20
    assert rows[("abs", 1e6)]["acne"] > 20
    assert all(rows[("rel", s)]["acne"] + rows[("rel", s)]["leak"] == 0 for s in (1e-4, 1.0, 1e6))


@pytest.mark.parametrize("prim", ("sphere", "mesh"))
def test_offsets(prim):
    # float32 holds a size-2 object at 1e2 from the origin; double at 1e5 (scene buffers are
    # float32: the trusted image has the same stored coordinates, moved back exactly)
    rows = C.offset_case(prim, (1e2,), SIZE, ("float",)) + C.offset_case(prim, (1e5,), SIZE, ("double",))
    for r in rows:
        assert C.bad(r) == 0, r


def test_watertight_meshes():
    rows = C.watertight_case(*SIZE, offsets=(0.0,), precisions=("float",))
    for r in rows:
        assert r["background_pixels"] == 0, r  # no ray slips through a shared edge or vertex
        assert r.get("extra_pixels", 0) == 0, r


def test_naive_triangle_test_leaks():
    # the same vertex-aligned rays through float32 Moeller-Trumbore do fall between triangles
    assert C.naive_vertex_floor(*SIZE) > 0


@pytest.mark.parametrize("ratio", (1e-3, 1.0, 1e3))
def test_torus_ratios(ratio):
    rows = C.torus_case((ratio,), 40, 30, ("float",), naive=False)
    for r in rows:  # along the axis and tangent to the tube
        assert r["hole_float"] == 0 and r["extra_float"] == 0 and r["speck_float"] == 0, r


def test_total_internal_reflection_at_max_depth():
    rows = C.tir_case("rod", 1.5, (8, 64), *SIZE)
    for r in rows:
        assert r["nonfinite"] == 0 and r["overflow"] == 0, r
    deep = rows[-1]
    assert deep["speck"] == 0
    # the trapped rays' weights fall geometrically: depth 8 -> 64 changes little
    assert deep["change"] < 0.01
    # refraction needs no double: float32 within 1e-4 RMS of double at depth 64 (measured 4e-7)
    assert deep["float_vs_double_rmse"] < 1e-4


def test_csg_coincident_faces():
    # union / intersection / difference with exactly coincident faces: no film, no holes
    rows = C.csg_case((1.0,), *SIZE, ("float",))
    assert len(rows) == 4
    for r in rows:
        assert C.bad(r) == 0 and r["loop_limits"] == 0, r


def _offset_scene(X):
    """A sphere on a slab with a triangle and a soft light, everything (camera too) moved by
    (X, X, X); coordinates are binary fractions, exact in double at 1e5."""
    def p(*v):
        return " ".join(f"{a + X:.6f}" for a in v)
    return f"""#version HMCCS155FALL2005
#camera {p(0, -6, 1.5)}  0 1 -0.25  0 0 1  30
#background 0.1 0.1 0.15
#ambient 0.2 0.2 0.2
#light_point -r 0.25 -- 1 1 1  {p(2, -3, 4)}  1 0 0
#material -n m -- 0.2 0.1 0.1  0.8 0.3 0.2  0.5 0.5 0.5  0 0 0  0.5 0 1
#material -n f -- 0.2 0.2 0.2  0.6 0.6 0.6  0 0 0  0 0 0  0 0 1
#sphere -m m -- {p(0, 0, 1)} 1
#box -m f -- {p(0, 0, -0.25)}  6 6 0.5
#triangle -m m -- {p(1.5, -1, 0)}  {p(2.5, -1, 0)}  {p(2, -1, 1.25)}
"""


def test_precision_auto_rebases_far_scenes(tmp_path):
    """--precision auto (the default): the scene at the origin stays float; moved to 1e5
    (objects of size 1-6: distance / size ~5e4) it is packed camera-relative and renders
    like the scene at the origin, where plain float breaks edges and shadows. Tolerance:
    rebasing subtracts the eye in double, so the packed coordinates are those of the origin
    scene less the eye: the same geometry up to float rounding of the camera-relative
    coordinates (2e-6 of the radiance here, far below one 8-bit level)."""
    import re

    from rtutil import read_pfm, run_rt

    imgs = {}
    for X in (0, 100000):
        scene = tmp_path / f"off{X}.ray"
        scene.write_text(_offset_scene(X))
        for prec in ("auto", "float"):
            out = tmp_path / f"{X}-{prec}.pfm"
            r = run_rt("-I", "-Q", "-s", scene, "-d", out, "-z", 64, 48, "-h", 4, "-j", 4, "--precision", prec,
                       "--stats")
            assert r.returncode == 0, r.stderr
            m = re.search(r"stats: precision auto chose ([a-z -]+):", r.stderr)
            if prec == "auto":
                assert m and m.group(1) == ("float" if X == 0 else "camera-relative float"), r.stderr
            else:
                assert not m  # by name: no choice printed
            imgs[X, prec] = read_pfm(out)
    assert np.abs(imgs[100000, "auto"] - imgs[0, "auto"]).max() < 1e-5
    assert np.array_equal(imgs[0, "auto"], imgs[0, "float"])  # float chosen: the very same render
    bad = (np.abs(imgs[100000, "float"] - imgs[0, "float"]).max(axis=-1) > 1 / 255).sum()
    assert bad > 20  # what rebasing cures: plain float at 1e5 moves edges and shadows

"""The rt binary and rtcl (pyopencl) run the same kernels with the same
build options over the same librt buffers: their images are bit-identical
on one device. Also the same for librt's own render and for any tiling."""
import numpy as np
import pytest

import rtcl
from rtcl.renderer import render
from rtutil import EXTERNAL, ROOT, read_pfm, run_rt

CASES = [
    (EXTERNAL / "hmc-rayFiles-2015" / "9.refract.ray", ["-r", "3"]),
    (EXTERNAL / "hmc-rayFiles-2015" / "12.spot.ray", []),
    (EXTERNAL / "hmc-rayFiles-2015" / "test_torus.ray", []),
    (EXTERNAL / "hmc-Tests2-2016" / "06.test_transform_refraction.ray", ["-r", "2"]),
    (EXTERNAL / "ryanluo-rt2015" / "test8.ray", []),
    (ROOT / "scenes" / "showcase.ray", ["-r", "2", "-j", "2", "-h", "2", "-k"]),
]


@pytest.mark.parametrize("scene, opts", CASES, ids=lambda c: getattr(c, "stem", None))
def test_binary_and_rtcl_bit_identical(tmp_path, cl_context, cl_queue, scene, opts):
    size = ["-z", "40", "30"]
    out = tmp_path / "o.pfm"
    r = run_rt("-I", "-Q", "-s", scene, "-d", out, *size, *opts)
    assert r.returncode == 0, r.stderr
    native = read_pfm(out)
    with rtcl.Session(scene, *size, *opts) as s:
        img, _ = render(s, cl_context, cl_queue)
    assert img.shape == native.shape == (30, 40, 3)
    assert np.isfinite(img).all()
    assert img.std() > 0  # not a blank picture
    assert np.array_equal(img.view(np.uint32), native.view(np.uint32))


def test_tiling_does_not_change_pixels(cl_context, cl_queue):
    scene = ROOT / "scenes" / "showcase.ray"
    with rtcl.Session(scene, "-z", "37", "23", "-j", "3", "-h", "3", "-r", "2") as s:
        a, _ = render(s, cl_context, cl_queue, tile=64)
        b, _ = render(s, cl_context, cl_queue, tile=4096)
        c, _ = s.render_native(tile=128)
    assert np.array_equal(a, b) and np.array_equal(a, c)


def test_session_exposes_scene_arrays():
    with rtcl.Session(EXTERNAL / "hmc-rayFiles-2015" / "12.spot.ray") as s:
        prims = np.frombuffer(s.buffer("prims"), np.int32).reshape(-1, 24)
        assert sorted(prims[:, 0].tolist()) == [0, 1]  # a sphere and a triangle
        assert "-DRT_HAS_SPOT_LIGHT" in s.defines
        assert "-DRT_HAS_TORUS" not in s.defines  # the scene has none: no torus code is compiled
        with pytest.raises(KeyError):
            s.buffer("nope")


def test_scene_error_raises_with_location(tmp_path):
    bad = tmp_path / "bad.ray"
    bad.write_text("#version HMCCS155FALL2002\n#camera 0 0 1 0 0 -1 0 1 0 30\n#sphere -m nothing -- 0 0 0 1\n")
    with pytest.raises(rtcl.SceneError) as e:
        rtcl.Session(bad)
    assert "bad.ray:3:" in str(e.value)


def test_sample_passes_and_tiles_sum_to_the_full_render(cl_context, cl_queue):
    """Fixed-point sums of disjoint sample ranges and pixel ranges add up to exactly the one-launch
    image, and their counters to its counters."""
    from rtcl.renderer import fix_mean, render_sums

    scene = ROOT / "scenes" / "showcase.ray"
    with rtcl.Session(scene, "-z", "24", "16", "-j", "5", "-h", "2", "-r", "2") as s:
        assert s.samples == 5
        full, full_stats = render(s, cl_context, cl_queue)
        n = s.width * s.height
        total = np.zeros((n, 3), np.int64)
        rays = 0
        for first, count in ((0, 2), (2, 1), (3, 2)):
            for p0, pn in ((0, 100), (100, n - 100)):  # 100: not a multiple of the packet
                sums, st = render_sums(s, cl_context, cl_queue, p0, pn, first, count)
                total[p0:p0 + pn] += sums
                rays += int(st[:, 0].astype(np.int64).sum())
        assembled = fix_mean(total, s.samples).reshape(full.shape)
    assert np.array_equal(assembled, full)
    assert rays == int(full_stats[:, 0].astype(np.int64).sum())  # every ray counted once, in some row

"""How librt splits a render into kernel launches (host/api/session.c,
kernels/render.cl): the launch order, sample passes, and the fixed-point
sums they add up. Every split must give the very same image; no test here
measures a time (bench/launch_bench.py reports launch durations)."""
import numpy as np
import pytest

from rtcl import Session
from rtcl._lib import lib
from rtcl.renderer import fix_bits, fix_limit, launch_pixels
from rtutil import EXTERNAL, RT_RUN, read_pfm, run_rt

SPHERE = EXTERNAL / "hmc-rayFiles-2015" / "1.sphere.ray"


def rt(*args, **env):
    return run_rt(*args, extra_env=env)


@pytest.mark.parametrize("w,h", [(1, 1), (2, 1), (7, 9), (128, 4), (129, 5), (640, 480), (1000, 3), (3, 1000)])
def test_launch_order_is_a_permutation_of_strips_of_tiles(w, h):
    """Every pixel exactly once; a run is one strip of 128 x 4 pixels (what
    of it lies inside the image), and each aligned block of 16 launch indices
    (a camera-ray packet) is one 4 x 4 tile of it, row by row."""
    stride = lib.rt_launch_stride(w, h)
    nq = lib.rt_launch_count(w, h, stride)
    sw, sh = (w + 127) // 128, (h + 3) // 4
    assert nq == sw * sh * RT_RUN
    order = launch_pixels(w, h, 0, nq, stride)
    inside = order[order >= 0]
    assert np.array_equal(np.sort(inside), np.arange(w * h)), "every pixel exactly once"
    for r, run in enumerate(order.reshape(-1, RT_RUN)):
        q = r * RT_RUN + np.arange(RT_RUN)
        strip = r * stride % (sw * sh)
        x = strip % sw * 128 + q % RT_RUN // 16 * 4 + q % 4
        y = strip // sw * 4 + q % 16 // 4
        expect = np.where((x < w) & (y < h), y * w + x, -1)
        assert np.array_equal(run, expect), f"run {r}"


def test_launch_order_spreads_any_launch_over_the_image():
    """The first 2% of the launch indices of a 640 x 480 image touch every
    tenth of its rows: that is what makes a launch cost the image's average."""
    w, h = 640, 480
    n = w * h
    order = launch_pixels(w, h, 0, n // 50 // RT_RUN * RT_RUN, lib.rt_launch_stride(w, h))
    rows = order[order >= 0] // w
    assert len(np.unique(rows * 10 // h)) == 10
    # and row-major is order 0
    assert np.array_equal(launch_pixels(w, h, 100, 200, 0), np.arange(100, 300))
    assert lib.rt_launch_count(w, h, 0) == n


def test_costly_tiles_split_into_sample_passes_with_the_same_image(tmp_path):
    """With a launch capped at 192 pixel-samples (the RT_TEST_LAUNCH_SAMPLES
    hook) a tile is as wide as one sample a pixel allows, 192 launch indices
    (a multiple of the 16 of a packet), and its 16 samples go in 16 passes of
    one; the last tile, what is left of the whole runs, goes in passes of up
    to 192 pixel-samples. The sums add up exactly, and no launch traces more
    than 192 pixel-samples."""
    args = ["-I", "-s", SPHERE, "-z", 40, 30, "-j", 16, "--stats"]
    ref = rt(*args, "-d", tmp_path / "ref.pfm")
    assert ref.returncode == 0, ref.stderr
    r = rt(*args, "-d", tmp_path / "split.pfm", RT_TEST_LAUNCH_SAMPLES="192")
    assert r.returncode == 0, r.stderr
    nq = lib.rt_launch_count(40, 30, lib.rt_launch_stride(40, 30))  # launch indices: whole runs
    tiles = (nq + 191) // 192
    last = nq - 192 * (tiles - 1)
    kmax = max(1, 192 // last)
    passes = (16 + kmax - 1) // kmax
    assert f"{16 * (tiles - 1) + passes} launches, {tiles} tiles" in r.stderr
    assert "(192 pixel-samples)" in r.stderr  # a full tile's pass; the last tile's passes trace less
    assert np.array_equal(read_pfm(tmp_path / "ref.pfm"), read_pfm(tmp_path / "split.pfm"))


def test_row_order_and_launch_order_give_the_same_image():
    with Session(SPHERE, "-z", "50", "37", "-j", "4") as s:
        spread, st1 = s.render_native()
        rows, st2 = s.render_native(row_order=True)
    assert np.array_equal(spread, rows)
    assert st1.rays == st2.rays and st1.tiles >= 1


@pytest.mark.parametrize("jitter,bits", [(16, 32), (1024, 32), (1025, 31), (4096, 30)])
def test_fixed_point_never_overflows_and_clamps_at_2_to_the_20_or_more(tmp_path, jitter, bits):
    """A background of 1e30 clamps every sample. Before the clamp depended on
    the sample count, 16 samples at the clamp (2^30 each, in units of 2^-32)
    summed past 2^63 and wrapped to a negative pixel. Now a sample is clamped
    to 2^(62 - bits) / S, so the mean is exactly that and S samples stay
    below 2^62; bits = 32 up to 1024 samples, fewer beyond (-j 4096 at most)."""
    scene = tmp_path / "bright.ray"
    scene.write_text("#version HMCCS155FALL2005\n#background 1e30 1e30 1e30\n"
                     "#camera 0 0 10  0 0 -1  0 1 0  30\n")
    r = rt("-I", "-Q", "-s", scene, "-d", tmp_path / "o.pfm", "-z", 2, 2, "-j", jitter)
    assert r.returncode == 0, r.stderr
    s = jitter  # samples a pixel: -j without a lens
    assert fix_bits(s) == bits
    img = read_pfm(tmp_path / "o.pfm")
    limit = fix_limit(s)
    assert limit >= 2.0 ** 20
    assert np.all(np.abs(img - limit) <= limit * 2e-7), (img.ravel()[:3], limit)

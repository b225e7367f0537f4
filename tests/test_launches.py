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


@pytest.mark.parametrize("npixels", [1, 2, 63, 64, 65, 129, 640 * 480, 16384 * 3 + 5])
def test_launch_order_is_a_permutation_of_whole_runs(npixels):
    stride = lib.rt_launch_stride(npixels)
    nq = (npixels + RT_RUN - 1) // RT_RUN * RT_RUN
    order = launch_pixels(npixels, 0, nq, stride)
    inside = order[order >= 0]
    assert np.array_equal(np.sort(inside), np.arange(npixels)), "every pixel exactly once"
    assert np.count_nonzero(order < 0) == nq - npixels, "only the last run's tail lies past the image"
    runs = order.reshape(-1, RT_RUN)
    for r in runs:  # a run is RT_RUN consecutive pixels (what the tail leaves of it)
        r = r[r >= 0]
        assert np.array_equal(r, np.arange(r[0], r[0] + len(r)))


def test_launch_order_spreads_any_launch_over_the_image():
    """The first 2% of the launch indices of a 640 x 480 image touch every
    tenth of its rows: that is what makes a launch cost the image's average."""
    w, h = 640, 480
    n = w * h
    order = launch_pixels(n, 0, n // 50 // RT_RUN * RT_RUN, lib.rt_launch_stride(n))
    rows = order[order >= 0] // w
    assert len(np.unique(rows * 10 // h)) == 10
    # and row-major is stride 1
    assert np.array_equal(launch_pixels(n, 100, 200, 1), np.arange(100, 300))


def test_costly_tiles_split_into_sample_passes_with_the_same_image(tmp_path):
    """With a launch capped at 200 pixel-samples (the RT_TEST_LAUNCH_SAMPLES
    hook) a tile is as wide as one sample a pixel allows, 200 launch indices,
    and its 16 samples go in 16 passes of one; the last tile, what is left of
    the whole runs, goes in passes of up to 200 pixel-samples. The sums add
    up exactly, and no launch traces more than 200 pixel-samples."""
    args = ["-I", "-s", SPHERE, "-z", 40, 30, "-j", 16, "--stats"]
    ref = rt(*args, "-d", tmp_path / "ref.pfm")
    assert ref.returncode == 0, ref.stderr
    r = rt(*args, "-d", tmp_path / "split.pfm", RT_TEST_LAUNCH_SAMPLES="200")
    assert r.returncode == 0, r.stderr
    nq = (40 * 30 + RT_RUN - 1) // RT_RUN * RT_RUN  # launch indices: whole runs
    tiles = (nq + 199) // 200
    last = nq - 200 * (tiles - 1)
    kmax = max(1, 200 // last)
    passes = (16 + kmax - 1) // kmax
    assert f"{16 * (tiles - 1) + passes} launches, {tiles} tiles" in r.stderr
    assert "(200 pixel-samples)" in r.stderr  # a full tile's pass; the last tile's passes trace less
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

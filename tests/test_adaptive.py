"""Adaptive sampling (--target-error): where pixels stop, the error estimate against an
analytic case and against the spread of independent renders, and the same image whatever
the launches, tiles, renderer (librt or rtcl's pyopencl loop) or farm split."""
import numpy as np
import pytest

import rtcl
from rtcl import renderer
from rtutil import read_pfm, run_rt

MIN_SAMPLES = 4  # two rounds of 2 (host/api/options.h RT_ADAPTIVE_*)
GATE_SAMPLES = 8  # the half-covered pixel's gate at target 0.05 (host/cl/launch.c neighbourhood_pool)

# The right half of the view (x > 0) is an emissive quad of 0.75 on a background of 0.25,
# no lights: every pixel is flat but the middle column of an odd-width image, whose
# centre lies on the edge (x = 0 is the image's centre line), so half its area is covered.
HALF = """#version HMCCS155FALL2005
#camera 0 0 5  0 0 -1  0 1 0  30
#background 0.25 0.25 0.25
#ambient 0 0 0
#material -n glow -- 0 0 0  0 0 0  0 0 0  0.75 0.75 0.75  0 0 1
#triangle -m glow -- 0 -100 0  100 -100 0  0 100 0
#triangle -m glow -- 100 -100 0  100 100 0  0 100 0
"""

# A floor seen from above, lit by a large round light past a ball: lit floor (smooth),
# penumbra and umbra, the ball's silhouette (edges: the HALF scene tests them exactly).
PENUMBRA = """#version HMCCS155FALL2005
#camera 0 3 0  0 -1 0  0 0 -1  30
#background 0 0 0
#ambient 0.1 0.1 0.1
#light_point -r 2 -- 1 1 1  -8 8 0  1 0 0
#material -n floor -- 0.3 0.3 0.3  0.6 0.6 0.6  0 0 0  0 0 0  0 0 1
#triangle -m floor -- -50 0 -50  50 0 -50  -50 0 50
#triangle -m floor -- 50 0 -50  50 0 50  -50 0 50
#sphere -m floor -- -1 1 0 0.5
"""


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    d = tmp_path_factory.mktemp("adaptive")
    (d / "half.ray").write_text(HALF)
    (d / "pen.ray").write_text(PENUMBRA)
    return d


def render_rt(scene, out, *opts):
    r = run_rt("-I", "-Q", "-s", scene, "-d", out / "img.pfm", "--error-image", out / "err.pfm",
               "--sample-image", out / "spp.pfm", "--stats", *opts)
    assert r.returncode == 0, r.stderr
    return (read_pfm(out / "img.pfm"), read_pfm(out / "err.pfm")[..., 0], read_pfm(out / "spp.pfm")[..., 0],
            r.stderr)


def test_half_covered_pixel_error_is_analytic(scenes, tmp_path):
    img, err, spp, stderr = render_rt(scenes / "half.ray", tmp_path, "-z", "21", "5", "--target-error", "0.05")
    # Stratified (the default sampler): a round is an aligned block of 2 or 4 points of a
    # scrambled (0,2)-sequence, one in each half (each quadrant) of the pixel, so exactly half
    # of every round's samples see 0.75 and half 0.25 in the edge pixel. Every round mean is the
    # same: the estimate (from the spread of round means) is exactly 0, and so is the true error
    # of the mean (0.5, exact). Its neighbours' floor pools those zero spreads. The edge column's
    # mean differs from its neighbours' by 0.25, over the minimum's 4 samples 0.0625, above the
    # target: the gate (0.25 / n at most 0.05) sends columns 9-11 to 8 samples (the edge could
    # have been a sliver the first 4 missed); every other pixel stops at the minimum, and every
    # estimate is exactly 0.
    gated = np.zeros(21, bool)
    gated[9:12] = True
    assert np.all(spp[:, gated] == GATE_SAMPLES) and np.all(spp[:, ~gated] == MIN_SAMPLES)
    assert np.all(err == 0)
    assert np.all(img[:, :10] == 0.25) and np.all(img[:, 11:] == 0.75) and np.all(img[:, 10] == 0.5)
    assert "stats: estimated error" in stderr and "8 max" in stderr


def test_half_covered_pixel_error_random_sampler(scenes, tmp_path):
    # Independent samples (--sampler random): each sample is 0.75 or 0.25 with probability 1/2,
    # a per-sample variance of 0.25^2, which the estimate (the spread of round means weighted by
    # their sizes, over R - 1 rounds) is unbiased for. A target no pixel can reach sends the edge
    # column to the cap (64 samples: R = 14 rounds of 2, 2, 4 x 7, 8 x 4), where the estimated
    # error e gives the estimated per-sample variance 64 e^2; 4 times it is a round of 4's
    # variance, 0.25. Flat pixels stop at the minimum: their estimate is exactly 0 (but for the
    # edge's neighbours, whose floor pools the edge's spread and whose gate sees its contrast).
    # Over 41 rows each estimate has about 13 degrees of freedom (relative standard deviation
    # about sqrt(2/13) = 0.39), their mean 0.06: 25% is over 4 of those.
    img, err, spp, _ = render_rt(scenes / "half.ray", tmp_path, "-z", "21", "41", "--sampler", "random",
                                 "--target-error", "1e-6", "-j", "64")
    # No lucky start: the column's mean differs from its neighbours' by about 0.25, and the gate
    # holds it until 0.25 / n is at most the target (the cap).
    capped = spp[:, 10] == 64
    assert np.all(capped)
    s2 = 4 * 64 * err[:, 10].astype(np.float64) ** 2
    assert abs(s2.mean() / 0.25 - 1) < 0.25, s2.mean()
    far = np.ones(21, bool)
    far[9:12] = False
    assert np.all(spp[:, far] == MIN_SAMPLES) and np.all(err[:, far] == 0)
    # unbiased: the capped pixels' mean over their 64 samples each is 0.5 within 4 standard errors
    assert abs(img[capped, 10, 0].mean() - 0.5) < 4 * 0.25 / np.sqrt(capped.sum() * 64)


def test_flat_stops_at_minimum_penumbra_gets_more(scenes, tmp_path, cl_context, cl_queue):
    scene = scenes / "pen.ray"
    with rtcl.Session(scene, "-z", "32", "32") as s:
        prim, _ = renderer.cast(s, cl_context, cl_queue)
    ball = prim == 2  # the sphere (the floor's two triangles are 0 and 1)
    near_ball = ball.copy()  # its pixels and their neighbours: the silhouette's pixels
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            near_ball |= np.roll(np.roll(ball, dy, 0), dx, 1)
    img, err, spp, _ = render_rt(scene, tmp_path, "-z", "32", "32", "-h", "4", "--target-error", "0.01")
    ref = tmp_path / "ref.pfm"
    r = run_rt("-I", "-Q", "-s", scene, "-d", ref, "-z", "32", "32", "-h", "4", "-j", "64")
    assert r.returncode == 0, r.stderr
    conv = read_pfm(ref)[..., 0]
    # Rows 0-7 and 24-31 see only lit floor (no shadow, no silhouette): samples differ by a
    # smooth shading gradient across the pixel (far below 0.01), so they stop at the minimum
    # but for rows 7 and 24, whose neighbourhoods reach into the penumbra (the floor).
    assert np.all(spp[:7] == MIN_SAMPLES) and np.all(spp[25:] == MIN_SAMPLES)
    # The penumbra (partly lit: between the umbra's 0.03 and the lit floor's 0.41+, with a
    # margin) has shadow rays that differ per sample: it samples beyond the minimum.
    band = (conv > 0.08) & (conv < 0.3) & ~near_ball
    assert band.sum() > 30
    # A penumbra pixel may stop at the minimum on a lucky start (eight samples that happen to
    # agree: the risk the two-round minimum bounds); here 1 of about 100 does.
    assert np.mean(spp[band] > MIN_SAMPLES) > 0.95
    assert spp[band].mean() > 2 * MIN_SAMPLES
    # The ball's silhouette: pixels 15-85% covered by it (primitive ids cast at 4 x 4 points a
    # pixel). A curved edge, not aligned with the strata, so round sums differ: nearly all of
    # them sample beyond the minimum.
    with rtcl.Session(scene, "-z", "128", "128") as s:
        fine, _ = renderer.cast(s, cl_context, cl_queue)
    cover = (fine == 2).reshape(32, 4, 32, 4).mean(axis=(1, 3))
    edge = (cover > 0.15) & (cover < 0.85)
    assert edge.sum() > 10
    assert np.mean(spp[edge] > MIN_SAMPLES) > 0.9, spp[edge]
    # Every pixel stopped by the target or at the cap (-j 64 by default).
    assert np.all((err <= 0.01) | (spp == 64))
    # Unbiased: the adaptive image agrees with the converged one within its own error
    # estimate (|diff| <= 5 estimated errors + the reference's 64-sample noise, 0.02) but
    # for the few lucky starts, and on average over the penumbra (a bias would show: the
    # mean of 150 pixels' errors of about 0.01 each is about 0.001).
    diff = img[..., 0] - conv
    assert np.mean(np.abs(diff) > 5 * err + 0.02) < 0.01
    assert abs(diff[band].mean()) < 0.005


@pytest.mark.parametrize("hook", ["37", "500"])
def test_same_image_whatever_the_launches(scenes, tmp_path, hook):
    opts = ("-z", "32", "32", "-h", "4", "--target-error", "0.01", "--seed", "3")
    a = tmp_path / "a"
    b = tmp_path / "b"
    a.mkdir(), b.mkdir()
    ia, ea, sa, _ = render_rt(scenes / "pen.ray", a, *opts)
    r = run_rt("-I", "-Q", "-s", scenes / "pen.ray", "-d", b / "img.pfm", "--error-image", b / "err.pfm",
               "--sample-image", b / "spp.pfm", "--stats", *opts, extra_env={"RT_TEST_LAUNCH_SAMPLES": hook})
    assert r.returncode == 0, r.stderr
    launches = int(r.stderr.split(" launches")[0].rsplit(" ", 1)[1])
    assert launches > 4  # split into many launches (sample passes within a round)
    assert np.array_equal(ia, read_pfm(b / "img.pfm"))
    assert np.array_equal(ea, read_pfm(b / "err.pfm")[..., 0])
    assert np.array_equal(sa, read_pfm(b / "spp.pfm")[..., 0])


def test_same_image_from_rtcl_and_tiles(scenes, cl_context, cl_queue):
    opts = ("-z", "32", "32", "-h", "4", "--target-error", "0.01", "--seed", "3")
    with rtcl.Session(scenes / "pen.ray", *opts) as s:
        native = s.render_native_ex()
        tiled = s.render_native_ex(tile=48)  # fixed tiles of 48 launch indices
        # rtcl's loop: row-major order, launches of 100 pixels
        img, err, spp, _ = renderer.render_full(s, cl_context, cl_queue, tile=100)
    for a, b in [(native, tiled), (native, (img, err, spp))]:
        for x, y in zip(a[:3], b[:3]):
            assert np.array_equal(x, y)
    assert native[3].samples_max == 64 and native[3].samples_mean < 40


def test_farm_matches_local(scenes, cl_context, cl_queue):
    pytest.importorskip("distributed")
    from distributed import Client, LocalCluster

    from rtcl import farm

    opts = ("-z", "24", "20", "-h", "4", "--target-error", "0.02", "--seed", "1")
    with rtcl.Session(scenes / "pen.ray", *opts) as s:
        local, _ = renderer.render(s, cl_context, cl_queue)
    cluster = LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0",
                           silence_logs=40)
    try:
        with Client(cluster) as c:
            c.wait_for_workers(2, timeout=60)
            img, info = farm.render(scenes / "pen.ray", *opts, client=c, tile_pixels=70, passes=3,
                                    return_info=True)
    finally:
        cluster.close()
    assert info["passes"] == 1  # adaptive: a task renders its pixels' every round
    assert np.array_equal(img.view(np.uint32), local.view(np.uint32))


def test_error_image_matches_spread_of_seeds(scenes, cl_context, cl_queue):
    """A uniform render's error image (-j 16, random sampler: independent samples, which the
    estimate assumes) against the standard deviation of the pixel over K renders that differ
    only in the seed."""
    K = 16
    imgs, errs = [], []
    for seed in range(K):
        with rtcl.Session(scenes / "pen.ray", "-z", "24", "24", "-h", "2", "-j", "16", "--sampler", "random",
                          "--seed", str(seed), "--error-image", "unused.pfm") as s:
            img, err, _, _ = renderer.render_full(s, cl_context, cl_queue)
        imgs.append(img[..., 0])
        errs.append(err)
    imgs, errs = np.array(imgs), np.array(errs)
    noisy = errs.mean(axis=0) > 1e-3  # pixels with noise: the penumbra and the silhouette
    assert noisy.sum() > 40
    # Grey scene, values in [0, 1]: the largest channel's error is the red channel's, and
    # clamping changes nothing. Compared as mean variances over the noisy pixels P: each
    # pixel's spread over K renders has relative variance 2/(K-1), the mean over P
    # independent pixels sqrt(2/((K-1)P)) (about 2.5% here for P = 200), the estimate's mean
    # over K renders less; 15% is more than 5 of those standard errors.
    measured = imgs[:, noisy].var(axis=0, ddof=1).mean()
    estimated = (errs[:, noisy] ** 2).mean()
    assert 0.85 < estimated / measured < 1.15, (estimated, measured)


def test_adaptive_error_image_matches_spread_of_seeds(scenes):
    """An adaptive render's error image (the default, stratified sampler) against the standard
    deviation of the pixel over K renders that differ only in the seed. A target no noisy pixel
    reaches sends every one to the cap (-j 16), so each pixel's sample count is the same in
    every render; flat pixels stop at the minimum with no noise."""
    K = 16
    imgs, errs, spps = [], [], []
    for seed in range(K):
        with rtcl.Session(scenes / "pen.ray", "-z", "24", "24", "-h", "2", "-j", "16", "--target-error", "1e-6",
                          "--seed", str(seed)) as s:
            img, err, spp, _ = s.render_native_ex()
        imgs.append(img[..., 0])
        errs.append(err)
        spps.append(spp)
    imgs, errs, spps = np.array(imgs), np.array(errs), np.array(spps)
    noisy = (spps == 16).all(axis=0) & (errs.mean(axis=0) > 1e-3)  # the penumbra and the silhouette
    assert noisy.sum() > 100
    # Mean variances over the noisy pixels P, as in test_error_image_matches_spread_of_seeds
    # (the measured one within about 2.5% for K = 16, P = 200). The spread of the rounds of one
    # sequence overstates a stratified mean's error (uncalibrated, 1.7x-2.5x on the showcase);
    # the calibration brings the image to the largest-scale estimate, exact for independent
    # noise and for an edge 2^1.5 - 1 = 1.83 times the variance (the two parts of the samples
    # are stratified against each other too). Measured: 1.40.
    measured = imgs[:, noisy].var(axis=0, ddof=1).mean()
    estimated = (errs[:, noisy] ** 2).mean()
    assert 0.85 < estimated / measured < 1.83 * 1.15, (estimated, measured)


def test_tradeoff_sweeps_target_error(scenes):
    from rtcl import tradeoff

    sweep = tradeoff.parse_sweep(["te=0.05,0.02", "j=16"])
    points = tradeoff.grid(sweep)
    assert [tradeoff.options_of(p) for p in points] == [["--target-error", "0.05", "-j", "16"],
                                                        ["--target-error", "0.02", "-j", "16"]]
    assert tradeoff.label_of(points[1]) == "te0.02 j16"
    # the reference is uniform: the target error is not passed on to it
    ref = tradeoff.reference_options(["-z", "8", "8", "--target-error", "0.05"], sweep, points, 256)
    assert "--target-error" not in ref
    r = tradeoff.LocalRenderer(scenes / "half.ray")
    try:
        img, info = r.render(["-z", "21", "5", "--target-error", "0.05"])
    finally:
        r.close()
    # every pixel at the minimum but the gated edge columns (test_half_covered_pixel_error_is_analytic)
    assert info["camera_rays"] == 18 * 5 * MIN_SAMPLES + 3 * 5 * GATE_SAMPLES


ROOT_SCENES = pytest.importorskip("pathlib").Path(__file__).resolve().parents[1] / "scenes"


@pytest.mark.parametrize("name, opts", [
    ("sampling.ray", ("-f", "2", "-h", "2", "-k")),   # depth of field (#focal_blur), soft and coloured shadows
    ("primitives.ray", ("-e", "150",)),               # fisheye: the image circle and its background corners
    ("maps.ray", ("-k", "-b")),                       # image, procedural, bump, transparency and cutout maps
    ("csg.ray", ()),                                  # CSG with refraction
])
def test_every_feature_adaptive(name, opts, tmp_path):
    """Adaptive sampling with each feature: every pixel stops by the target or at the cap,
    the image agrees with a converged uniform one within its own error estimate, and the
    launch split changes no bit."""
    scene = ROOT_SCENES / name
    base = ("-z", "24", "18", "-r", "3", "--seed", "5", *opts)
    img, err, spp, _ = render_rt(scene, tmp_path, *base, "--target-error", "0.02", "-j", "32")
    cap = 32 * (2 if "-f" in opts else 1)  # the cap is -j x -f with a lens (rt --help)
    assert np.all((err <= 0.02) | (spp == cap))
    assert spp.min() >= MIN_SAMPLES and spp.max() > MIN_SAMPLES  # some pixels needed more than the minimum
    ref = tmp_path / "ref.pfm"
    r = run_rt("-I", "-Q", "-s", scene, "-d", ref, *base, "-j", "128", "--seed", "9")
    assert r.returncode == 0, r.stderr
    conv = np.clip(read_pfm(ref), 0, 1)
    # |diff| within 5 estimated errors plus a term for the reference's own noise: the
    # reference takes 128 samples (x -f), 4 to 16 times an adaptive pixel's, so its error is
    # at most half a capped pixel's (inside the 5 errors) and about 0.02 x sqrt(8/128) = 0.005
    # where a pixel met the target at the minimum (0.02 is 4x that). Measured: 0 of the 432
    # pixels outside it in each case; 1% (4 pixels) is left for a lucky start, a pixel whose
    # two rounds and neighbourhood all missed a feature (the estimate is low there).
    diff = np.abs(np.clip(img, 0, 1) - conv).max(axis=-1)
    assert np.mean(diff > 5 * err + 0.02) <= 0.01, np.mean(diff > 5 * err + 0.02)
    split = tmp_path / "split"
    split.mkdir()
    r = run_rt("-I", "-Q", "-s", scene, "-d", split / "img.pfm", "--error-image", split / "err.pfm", *base,
               "--target-error", "0.02", "-j", "32", extra_env={"RT_TEST_LAUNCH_SAMPLES": "37"})
    assert r.returncode == 0, r.stderr
    assert np.array_equal(img, read_pfm(split / "img.pfm"))
    assert np.array_equal(err, read_pfm(split / "err.pfm")[..., 0])


SEQ_KERNEL = r"""
#include "real.h"
#include "layout.h"
#include "rng.cl"

__kernel void seq_k(uint seed, uint pixel, uint stream, __global const uint *k, __global float2 *out)
{
    int i = get_global_id(0);
    rng_t r = rng_make(seed, pixel, 0);
    out[i] = rng_sequence(&r, stream, k[i]);
}
"""

M32 = 0xFFFFFFFF


def _mix(x):
    x ^= x >> 16
    x = x * 0x7FEB352D & M32
    x ^= x >> 15
    x = x * 0x846CA68B & M32
    return x ^ x >> 16


def _reverse(x):
    return int(f"{x:032b}"[::-1], 2)


def _owen(x, seed):
    x = (_reverse(x) + seed) & M32
    for m in (0x6C50B47C, 0xB82F1E52, 0xC7AFE638, 0x8D22F6E6):
        x ^= x * m & M32
    return _reverse(x)


def _sequence_ref(seed, pixel, stream, k):
    """kernels/rng.cl rng_sequence by its definition: the index Owen-scrambled, the first
    coordinate its radical inverse, the second the Sobol' direction numbers' sum (v_0 = 2^31,
    v_{j+1} = v_j ^ v_j >> 1, one for each set bit of the index), each coordinate scrambled."""
    px = _mix(_mix(seed ^ 0x9E3779B9) ^ pixel)
    s = _mix(px ^ _mix((stream + 0x2545F491) & M32))
    i = _owen(k, s)
    y, v, j = 0, 1 << 31, i
    while j:
        if j & 1:
            y ^= v
        j >>= 1
        v ^= v >> 1
    x = _owen(_reverse(i), _mix(s ^ 0x68E31DA4))
    y = _owen(y, _mix(s ^ 0xB5297A4D))
    return (x >> 8) * 2.0 ** -24, (y >> 8) * 2.0 ** -24


def test_sequence_points_are_the_scrambled_sobol_points(cl_context, cl_queue):
    """The device's (0,2)-sequence (its second coordinate computed by a transform of the
    index's bits, not a loop over them) gives exactly the points of the definition, and
    every aligned block of 2^m points has one point in each cell of every 2^a x 2^b grid
    (a + b = m): what keeps adaptive rounds stratified together. Exact: both are integer
    operations, and a 24-bit integer times 2^-24 is exact in float."""
    import pyopencl as cl

    from rtutil import ROOT

    prg = cl.Program(cl_context, SEQ_KERNEL).build(options=["-cl-std=CL1.2", "-I", str(ROOT / "kernels")])
    rng = np.random.default_rng(5)
    ks = np.concatenate([np.arange(256), rng.integers(0, 2 ** 32, 768, dtype=np.uint64)]).astype(np.uint32)
    for seed, pixel, stream in ((1, 0, 0), (7, 4321, 1), (123456789, 99, 17)):
        kbuf = cl.Buffer(cl_context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=ks)
        out = np.empty((len(ks), 2), np.float32)
        obuf = cl.Buffer(cl_context, cl.mem_flags.WRITE_ONLY, out.nbytes)
        prg.seq_k(cl_queue, (len(ks),), None, np.uint32(seed), np.uint32(pixel), np.uint32(stream), kbuf, obuf)
        cl.enqueue_copy(cl_queue, out, obuf)
        ref = np.array([_sequence_ref(seed, pixel, stream, int(k)) for k in ks], np.float64)
        assert np.array_equal(out.astype(np.float64), ref), (seed, pixel, stream)
        pts = out[:256].astype(np.float64)  # indices 0..255: aligned blocks of every size up to 256
        for m in range(1, 9):
            for blk in pts.reshape(-1, 2 ** m, 2):
                for a in range(m + 1):
                    cells = (np.floor(blk[:, 0] * 2 ** a) * 2 ** (m - a) + np.floor(blk[:, 1] * 2 ** (m - a)))
                    assert len(np.unique(cells)) == 2 ** m, (m, a)

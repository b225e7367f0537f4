"""The pyopencl renderer: builds kernels/render.cl with exactly the build
options librt computed for the scene and runs it over the same buffers, so
an image from here is bit-identical to one from the rt binary on the same
device (tests/test_roundtrip.py checks it).

The kernel returns fixed-point sample sums (int64, 2^-32 units) for a range
of samples; sums of disjoint ranges add up exactly, so tiles and sample
passes can be rendered anywhere (rtcl.farm) and assembled bit-identically."""
import numpy as np
import pyopencl as cl

from ._lib import lib
from .session import Session

LOCAL_SIZE = 16  # pixels a work-group in the rt binary (host/cl/launch.c RT_LOCAL_SIZE)
STATS_PER_ROW = 8  # counters a row (kernels/layout.h RT_STAT_*)

_programs = {}


def build(ctx, build_options):
    key = (ctx.int_ptr, build_options)
    if key not in _programs:
        _programs[key] = cl.Program(ctx, '#include "render.cl"\n').build(options=build_options)
    return _programs[key]


def fix_bits(nsamples):
    """Fixed-point bits of a render of nsamples samples a pixel (kernels/render.cl fix_bits)."""
    return lib.rt_fix_bits(int(nsamples))


def fix_limit(nsamples):
    """The kernels clamp each camera sample's radiance to this (>= 2^20)."""
    return 2.0 ** (62 - fix_bits(nsamples)) / nsamples


def fix_mean(sums, nsamples):
    """Pixel values from fixed-point sums, exactly as librt's rt_fix_mean."""
    return ((sums.astype(np.float64) / 2.0 ** fix_bits(nsamples)) / float(nsamples)).astype(np.float32)


MOMENTS = 9  # int64 a pixel with moments (kernels/layout.h RT_OUT_MOMENTS)
MOMENT_UNIT = 2.0 ** 16  # RT_MOMENT_BITS


def pixel_error(moments, n):
    """Each pixel's estimated standard error (float64) from its moments (N, 9) int64 over n (N,)
    samples, with librt's rt_pixel_error's very operations (the same stop decisions): the
    largest channel's sqrt((n S2 - S1^2) / (n^2 (n - 1))) / 2^16; +inf below two samples."""
    n = np.asarray(n)
    v = np.maximum(n.astype(np.int64)[:, None] * moments[:, 6:9] - moments[:, 3:6] * moments[:, 3:6], 0)
    nf = n.astype(np.float64)
    nn = nf * nf * (nf - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.sqrt(v.astype(np.float64) / nn[:, None]) / MOMENT_UNIT
    e = np.max(e, axis=1)
    e[n < 2] = np.inf
    return e


ADAPTIVE_K = 1 << 12  # a multiple of every round's size (host/cl/launch.h RT_ADAPTIVE_K)


def round_size(n):
    """The size of the adaptive round that starts at count n (launch.c round_size)."""
    if n < 4:
        return 2
    h = 1
    while 2 * h <= n:
        h *= 2
    return max(h // 4, 4)


def adaptive_count(r):
    """Samples a pixel has after adaptive rounds 0 .. r (librt's rt_adaptive_count: 2, 4, 8, 12,
    ..., 32, 40, ...)."""
    return int(lib.rt_adaptive_count(int(r)))


def adaptive_rounds(n):
    """Whole rounds in n samples (N,) int64 (librt's rt_adaptive_rounds)."""
    n = np.asarray(n, np.int64)
    r = np.zeros(n.shape, np.int64)
    c = round_size(0)
    while c <= n.max(initial=0):
        r += n >= c
        c += round_size(c)
    return r


def _round_spread(s, rq, n):
    """V = (rq / (K / k)) (n / k) - S^2 per channel (N, 3) int64, k the size of the round that
    ended at n, clamped at 0 (launch.c round_spread)."""
    n = np.asarray(n, np.int64)
    u, inv = np.unique(n, return_inverse=True)
    k = np.array([round_size(int(x) - 1) for x in u], np.int64)[inv.reshape(-1)].reshape(-1, 1)
    return np.maximum(rq // (ADAPTIVE_K // k) * (n.reshape(-1, 1) // k) - s * s, 0)


def neighbourhood_pool(moments, rq, r0, width, height, first, target):
    """Adaptive sampling's floor and gate after the minimum r0 rounds (librt's launch.c
    neighbourhood_pool, the same operations) for the pixels [first, first + len(moments))
    (row-major): the per-sample variance pooled over each pixel's 3 x 3 neighbourhood clipped at
    the image's border, the largest channel's, in moment units squared (float64 (N,)), and the
    gate: the rounds each pixel takes at least, those that make C / n at most the target, C the
    largest difference of a neighbour's mean from the pixel's (int64 (N,), r0 at least).
    Valid for pixels whose neighbours all lie in the range (a halo of width + 1 pixels on each
    side)."""
    count = len(moments)
    n0 = adaptive_count(r0 - 1)
    v = _round_spread(moments[:, 3:6], rq, np.full(count, n0))
    pad = np.zeros((count + 2 * (width + 1), 3), np.int64)  # the range, with zeros around it
    pad[width + 1:width + 1 + count] = v
    spad = np.zeros((count + 2 * (width + 1), 3), np.int64)
    spad[width + 1:width + 1 + count] = moments[:, 3:6]
    idx = np.arange(first, first + count)
    x, y = idx % width, idx // width
    total = np.zeros((count, 3), np.int64)
    contrast = np.zeros(count, np.int64)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            inside = (x + dx >= 0) & (x + dx < width) & (y + dy >= 0) & (y + dy < height)
            o = width + 1 + dy * width + dx
            total += np.where(inside[:, None], pad[o:o + count], 0)
            d = np.abs(spad[o:o + count] - moments[:, 3:6]).max(axis=1)
            contrast = np.maximum(contrast, np.where(inside, d, 0))
    k = ((x > 0).astype(np.int64) + 1 + (x < width - 1)) * ((y > 0).astype(np.int64) + 1 + (y < height - 1))
    rr = float(n0) * float(r0 - 1)
    pool = np.max(total.astype(np.float64) / (k.astype(np.float64) * rr)[:, None], axis=1)
    gate = target * float(n0) * float(MOMENT_UNIT)
    c = contrast.astype(np.float64)
    rounds = np.full(count, r0, np.int64)
    r, n = r0, n0
    while r < 250:
        more = c > gate * float(n)
        if not more.any():
            break
        rounds[more] += 1
        r, n = r + 1, n + round_size(n)
    return pool, rounds


def adaptive_error(moments, rq, n, pool):
    """An adaptive render's error estimate after n (N,) samples (librt's rt_adaptive_error, the
    same operations): the standard error of each pixel's mean from the spread of its round means,
    or, if larger, that of n samples at its neighbourhood's pooled per-sample variance; +inf below
    two rounds."""
    n = np.asarray(n, np.int64)
    rounds = adaptive_rounds(n)
    nf = n.astype(np.float64)
    d = (rounds.astype(np.float64) - 1) * nf * nf
    unit = float(MOMENT_UNIT)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.sqrt(pool / nf) / unit
        own = np.sqrt(_round_spread(moments[:, 3:6], rq, np.maximum(n, 1)).astype(np.float64) / d[:, None]) / unit
    e = np.maximum(e, np.max(own, axis=1))
    e[rounds < 2] = np.inf
    return e


def adaptive_calibration(moments, rq, half, n):
    """The factor (<= 1) an adaptive render's error image scales its pixels' own estimates by
    (librt's rt_adaptive_calibration, the same operations in the same order): over the pixels of
    two rounds or more, the square root of the ratio of the largest-scale estimate of the mean's
    variance (the samples split at the largest power of two a below n: D^2 / (a b n^2)) to the
    round estimate's, all channels; half: each pixel's sums at a (N, 3) int64."""
    n = np.asarray(n, np.int64)
    rounds = adaptive_rounds(n)
    ok = rounds >= 2
    if not ok.any():
        return 1.0
    n, rounds, s, rq, half = n[ok], rounds[ok], moments[ok, 3:6], rq[ok], half[ok]
    a = np.ones(len(n), np.int64)
    while (2 * a < n).any():
        a = np.where(2 * a < n, 2 * a, a)
    b = n - a
    nf = n.astype(np.float64)
    nn = (rounds.astype(np.float64) - 1) * nf * nf
    d = (half * b[:, None] - (s - half) * a[:, None]).astype(np.float64)
    by_rounds = _round_spread(s, rq, n).astype(np.float64) / nn[:, None]
    by_parts = d * d / (a.astype(np.float64) * b.astype(np.float64) * nf * nf)[:, None]
    tr = np.add.accumulate(by_rounds.reshape(-1))[-1]  # sequential sums, as librt adds them
    tp = np.add.accumulate(by_parts.reshape(-1))[-1]
    return float(np.sqrt(tp / tr)) if tr > 0 and tp < tr else 1.0


def adaptive_mean(sums, n, nsamples):
    """Pixel values of an adaptive render: fixed-point sums (N, 3) (the unit of nsamples, the
    cap) over each pixel's n samples, as librt computes them."""
    n = np.asarray(n).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        img = (sums.astype(np.float64) / 2.0 ** fix_bits(nsamples)) / n[:, None]
    img[n == 0] = 0
    return img.astype(np.float32)


def launch_pixels(width, height, first, count, stride):
    """Pixel indices (y * width + x) of launch indices [first, first + count) in the launch
    order of the given run stride (kernels/render.cl; -1 outside the image); stride 0 is
    row-major."""
    return np.array([lib.rt_launch_pixel(q, width, height, stride) for q in range(first, first + count)], np.int64)


def scene_buffers(session: Session, ctx):
    """The scene's device buffers, in the kernels' argument order."""
    mf = cl.mem_flags
    return [cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.frombuffer(session.buffer(n), np.uint8))
            for n in session.kernel_buffers()]


def render_sums(session: Session, ctx, queue, first_pixel=0, npixels=None, sample_first=0, sample_count=None,
                tile=65536, local_size=None, active=None):
    """Fixed-point sums (npixels, 3) int64 ((npixels, 9) with moments: see Session.adaptive)
    and the counters (rows, 8) uint32 (a row a
    block of RT_PACKET pixels; their sums and maxima are the render's) for pixels
    [first_pixel, first_pixel + npixels) (row-major: launch order 0) and samples
    [sample_first, sample_first + sample_count). A work-item renders a block (kernels/render.cl);
    local_size is work-items a work-group, by default the binary's (LOCAL_SIZE pixels).
    active: None, or a device buffer of a byte a pixel (0: skipped, zeros)."""
    total = session.width * session.height
    if npixels is None:
        npixels = total - first_pixel
    if sample_count is None:
        sample_count = session.samples - sample_first
    prg = build(ctx, session.build_options)
    mf = cl.mem_flags
    bufs = scene_buffers(session, ctx)
    cap = min(npixels, tile)
    packet = session.packet
    if local_size is None:
        local_size = max(1, LOCAL_SIZE // packet)
    ch = MOMENTS if session.adaptive[3] else 3
    out = cl.Buffer(ctx, mf.WRITE_ONLY, 8 * ch * cap)
    st = cl.Buffer(ctx, mf.WRITE_ONLY, 4 * STATS_PER_ROW * (cap // packet + 2))  # rows of cap indices from any first
    sums = np.empty((npixels, ch), np.int64)
    rows = []
    knl = cl.Kernel(prg, "rt_render")
    done = 0
    while done < npixels:
        n = min(cap, npixels - done)
        items = lib.rt_stats_rows(first_pixel + done, n, packet)
        glob = (items + local_size - 1) // local_size * local_size
        knl(queue, (glob,), (local_size,), *bufs, np.int32(first_pixel + done), np.int32(n),
            np.int32(sample_first), np.int32(sample_count), np.int32(0), out, st, active,
            None)  # order 0: row-major; no grain list (that is librt's schedule of its launches)
        cl.enqueue_copy(queue, sums[done:done + n], out)
        r = np.empty((items, STATS_PER_ROW), np.uint32)
        cl.enqueue_copy(queue, r, st)
        rows.append(r)
        done += n
    queue.finish()
    return sums, np.concatenate(rows)


def render_adaptive_sums(session: Session, ctx, queue, first_pixel=0, npixels=None, tile=65536, local_size=None):
    """Adaptive sampling (--target-error) of pixels [first_pixel, first_pixel + npixels)
    (row-major), as librt runs it: rounds of the schedule (adaptive_count); after the minimum rounds each
    pixel's neighbourhood floor (neighbourhood_pool: pixels of a halo one row and one pixel
    beyond the range render those rounds too), then a pixel stops once adaptive_error <= the
    target, or at the cap. Any split of the image into ranges gives the same pixels. Returns
    (moments (npixels, 9) int64, samples (npixels,) int, counters (the halo's included),
    estimated errors (npixels,) float64: each pixel's own, adaptive_error without the floor, times
    adaptive_calibration over the range, as librt reports them for the whole image)."""
    target, _, min_rounds, _ = session.adaptive
    w, h = session.width, session.height
    total = w * h
    if npixels is None:
        npixels = total - first_pixel
    h0, h1 = max(0, first_pixel - w - 1), min(total, first_pixel + npixels + w + 1)
    own = np.zeros(h1 - h0, bool)
    own[first_pixel - h0:first_pixel - h0 + npixels] = True
    cap = session.samples
    mask = np.zeros(total, np.uint8)
    mask[h0:h1] = 1
    act = cl.Buffer(ctx, cl.mem_flags.READ_ONLY, max(1, total))
    acc = np.zeros((h1 - h0, MOMENTS), np.int64)
    rq = np.zeros((h1 - h0, 3), np.int64)  # each pixel's sum of squared round sums, weighted K / k
    half = np.zeros((h1 - h0, 3), np.int64)  # its sums at the largest power of two below its count
    n = np.zeros(h1 - h0, np.int64)
    pool = None
    rows = []
    r, lo = 0, 0
    while lo < cap:
        hi = min(adaptive_count(r), cap)
        live = mask[h0:h1].astype(bool)
        if not live.any():
            break
        cl.enqueue_copy(queue, act, mask)
        k = hi - lo
        sums, st = render_sums(session, ctx, queue, h0, h1 - h0, lo, k, tile, local_size, act)
        if not lo & (lo - 1):  # lo a power of two (or 0)
            half[live] = acc[live, 3:6]
        acc[live] += sums[live]
        rq[live] += sums[live, 3:6] * sums[live, 3:6] * (ADAPTIVE_K // round_size(lo))
        n[live] += k
        rows.append(st)
        if r + 1 == min_rounds:
            pool, least = neighbourhood_pool(acc, rq, r + 1, w, h, h0, target)
            mask[h0:h1][live] = (1 + least[live]).astype(np.uint8)
            live &= own  # the halo has served
            mask[h0:h1][~own] = 0
        err = adaptive_error(acc, rq, n, pool) if pool is not None else np.inf
        may = r + 2 >= mask[h0:h1].astype(np.int64)
        stop = live & ((n >= cap) | ((r + 1 >= min_rounds) & may & (err <= target)))
        mask[h0:h1][stop] = 0
        r, lo = r + 1, hi
    # the pixels' own estimates, calibrated over the range (the whole image: as librt reports them)
    f = adaptive_calibration(acc[own], rq[own], half[own], n[own])
    err = adaptive_error(acc[own], rq[own], n[own], np.zeros(int(own.sum()))) * f
    return acc[own], n[own], np.concatenate(rows), err


def render_full(session: Session, ctx=None, queue=None, tile=65536, local_size=None):
    """(image (H, W, 3) float32, estimated standard error (H, W) float32 or None, samples a pixel
    (H, W) float32 or None, counters): the error and samples need moments (Session.adaptive:
    --target-error, --error-image or --sample-image), as the rt binary writes them. Without ctx,
    the session's own pyopencl context (made once)."""
    if ctx is None:
        ctx, own_queue = session._cl()  # one context a session, not one a render
        queue = queue or own_queue
    elif queue is None:
        queue = cl.CommandQueue(ctx)
    h, w = session.height, session.width
    target, _, _, moments = session.adaptive
    if target > 0:
        m, n, stats, err = render_adaptive_sums(session, ctx, queue, tile=tile, local_size=local_size)
    else:
        err = None
        m, stats = render_sums(session, ctx, queue, tile=tile, local_size=local_size)
        n = np.full(w * h, session.samples, np.int64)
    if not moments:
        return fix_mean(m, session.samples).reshape(h, w, 3), None, None, stats
    img = adaptive_mean(m[:, :3], n, session.samples)
    err = (pixel_error(m, n) if err is None else err).astype(np.float32)
    return img.reshape(h, w, 3), err.reshape(h, w), n.astype(np.float32).reshape(h, w), stats


def render(session: Session, ctx=None, queue=None, tile=65536, local_size=None):
    """Returns (image (H, W, 3) float32 linear radiance, the counters (rows, 8) uint32:
    see render_sums). With --target-error, adaptive sampling (render_adaptive_sums)."""
    img, _, _, stats = render_full(session, ctx, queue, tile, local_size)
    return img, stats


def cast(session: Session, ctx, queue, bufs=None, tile=None, local_size=None, normals=False):
    """Camera rays only (kernels/render.cl rt_cast): each pixel's first camera ray, traced
    as rt_render traces it in the rt binary's launch order (the same traversal and
    camera-ray packets, 4 x 4 tiles of 16), no shading. Returns (prim, t): (H, W) int32
    primitive ids (-1: no hit) and (H, W) float32 distances (inf: no hit); with normals,
    (prim, t, n) and n the (H, W, 3) float32 unit geometric normals (0: no hit). bufs:
    scene_buffers(session, ctx), to reuse them. Launches of up to tile launch indices, by
    default one launch for the image (it keeps every core busy to its end)."""
    w, h = session.width, session.height
    mf = cl.mem_flags
    prim_buf, t_buf = cl.Buffer(ctx, mf.WRITE_ONLY, 4 * w * h), cl.Buffer(ctx, mf.WRITE_ONLY, 4 * w * h)
    n_buf = cl.Buffer(ctx, mf.WRITE_ONLY, 12 * w * h) if normals else None
    _launch(session, ctx, queue, "rt_cast", bufs, tile, local_size, prim_buf, t_buf, n_buf)
    prim, t = np.empty(w * h, np.int32), np.empty(w * h, np.float32)
    cl.enqueue_copy(queue, prim, prim_buf)  # every pixel written once: the order is a permutation
    cl.enqueue_copy(queue, t, t_buf)
    if not normals:
        return prim.reshape(h, w), t.reshape(h, w)
    n = np.empty(3 * w * h, np.float32)
    cl.enqueue_copy(queue, n, n_buf)
    return prim.reshape(h, w), t.reshape(h, w), n.reshape(h, w, 3)


def _launch(session, ctx, queue, name, bufs, tile, local_size, *args):
    """Kernel `name` over the image in the rt binary's launch order, scene buffers first."""
    w, h = session.width, session.height
    prg = build(ctx, session.build_options)
    packet = session.packet
    if local_size is None:
        local_size = max(1, LOCAL_SIZE // packet)
    if bufs is None:
        bufs = scene_buffers(session, ctx)
    stride = lib.rt_launch_stride(w, h)
    nq = lib.rt_launch_count(w, h, stride)
    tile = tile or nq
    knl = cl.Kernel(prg, name)
    for done in range(0, nq, tile):
        n = min(tile, nq - done)
        items = lib.rt_stats_rows(done, n, packet)
        glob = (items + local_size - 1) // local_size * local_size
        knl(queue, (glob,), (local_size,), *bufs, np.int32(done), np.int32(n), np.int32(stride), *args)


class ShadowCast:
    """Shadow rays only, set up once for repeated timing (bench/embree_bench.py): from each
    pixel's camera hit (cast with normals), the shadow ray toward light number `light` that
    shading traces (none where the light adds nothing there), made once here
    (kernels/render.cl rt_shadow_rays) and kept on the device. run() traces them as
    rt_render traces its camera hits' shadow rays (kernel rt_shadow: a block's rays as a
    packet with any-hit traversal, or one by one) and returns (H, W) int32: -1 no ray, 0
    the light seen, 1 blocked; rays() returns the rays, (H, W, 8) float32: origin, tmax,
    direction, 1 (0: no ray)."""

    def __init__(self, session, ctx, queue, light=0, bufs=None, local_size=None):
        self.s, self.ctx, self.queue, self.local_size = session, ctx, queue, local_size
        self.bufs = bufs if bufs is not None else scene_buffers(session, ctx)
        w, h = session.width, session.height
        prim, t, n = cast(session, ctx, queue, self.bufs, normals=True)
        mf = cl.mem_flags
        cam = [cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a)) for a in (prim, t, n)]
        self.ray_buf = cl.Buffer(ctx, mf.READ_WRITE, 32 * w * h)
        _launch(session, ctx, queue, "rt_shadow_rays", self.bufs, None, local_size, np.int32(light), *cam, self.ray_buf)
        self.occ = cl.Buffer(ctx, mf.WRITE_ONLY, 4 * w * h)

    def run(self):
        _launch(self.s, self.ctx, self.queue, "rt_shadow", self.bufs, None, self.local_size, self.ray_buf, self.occ)
        occ = np.empty(self.s.width * self.s.height, np.int32)
        cl.enqueue_copy(self.queue, occ, self.occ)
        return occ.reshape(self.s.height, self.s.width)

    def rays(self):
        r = np.empty(8 * self.s.width * self.s.height, np.float32)
        cl.enqueue_copy(self.queue, r, self.ray_buf)
        return r.reshape(self.s.height, self.s.width, 8)


def render_scene(scene, *options, ctx=None, queue=None):
    """rtcl.render_scene("a.ray", "-z", 64, 64) -> (H, W, 3) float32."""
    with Session(scene, *options) as s:
        img, _ = render(s, ctx, queue)
    return img

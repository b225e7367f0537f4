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

LOCAL_SIZE = 8  # the rt binary's fixed local size (host/api/session.c)
STATS_PER_PIXEL = 8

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


def launch_pixels(npixels, first, count, stride):
    """Pixel indices of launch indices [first, first + count) in the launch order of the
    given run stride (kernels/render.cl; -1 past the image); stride 1 is row-major."""
    return np.array([lib.rt_launch_pixel(q, npixels, stride) for q in range(first, first + count)], np.int64)


def render_sums(session: Session, ctx, queue, first_pixel=0, npixels=None, sample_first=0, sample_count=None,
                tile=65536, local_size=LOCAL_SIZE):
    """Fixed-point sums (npixels, 3) int64 and per-pixel stats (npixels, 8) uint32 for
    pixels [first_pixel, first_pixel + npixels) (row-major: launch order stride 1) and
    samples [sample_first, sample_first + sample_count)."""
    total = session.width * session.height
    if npixels is None:
        npixels = total - first_pixel
    if sample_count is None:
        sample_count = session.samples - sample_first
    prg = build(ctx, session.build_options)
    mf = cl.mem_flags
    bufs = [cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.frombuffer(session.buffer(n), np.uint8))
            for n in session.kernel_buffers()]
    cap = min(npixels, tile)
    cap = (cap + local_size - 1) // local_size * local_size
    out = cl.Buffer(ctx, mf.WRITE_ONLY, 32 * cap)
    st = cl.Buffer(ctx, mf.WRITE_ONLY, 4 * STATS_PER_PIXEL * cap)
    sums = np.empty((npixels, 4), np.int64)
    stats = np.empty((npixels, STATS_PER_PIXEL), np.uint32)
    knl = cl.Kernel(prg, "rt_render")
    done = 0
    while done < npixels:
        n = min(cap, npixels - done)
        glob = (n + local_size - 1) // local_size * local_size
        knl(queue, (glob,), (local_size,), *bufs, np.int32(first_pixel + done), np.int32(n),
            np.int32(sample_first), np.int32(sample_count), np.int32(1), out, st)
        cl.enqueue_copy(queue, sums[done:done + n], out)
        cl.enqueue_copy(queue, stats[done:done + n], st)
        done += n
    queue.finish()
    return sums[:, :3].copy(), stats


def render(session: Session, ctx=None, queue=None, tile=65536, local_size=LOCAL_SIZE):
    """Returns (image (H, W, 3) float32 linear radiance, stats array (H*W, 8) uint32)."""
    if ctx is None:
        ctx = cl.create_some_context(interactive=False)
    if queue is None:
        queue = cl.CommandQueue(ctx)
    sums, stats = render_sums(session, ctx, queue, tile=tile, local_size=local_size)
    img = fix_mean(sums, session.samples)
    return img.reshape(session.height, session.width, 3), stats


def render_scene(scene, *options, ctx=None, queue=None):
    """rtcl.render_scene("a.ray", "-z", 64, 64) -> (H, W, 3) float32."""
    with Session(scene, *options) as s:
        img, _ = render(s, ctx, queue)
    return img

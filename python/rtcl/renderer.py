"""The pyopencl renderer: builds kernels/render.cl with exactly the build
options librt computed for the scene and runs it over the same buffers, so
an image from here is bit-identical to one from the rt binary on the same
device (tests/test_roundtrip.py checks it)."""
import numpy as np
import pyopencl as cl

from .session import Session

LOCAL_SIZE = 64  # the rt binary's fixed local size (host/api/session.c)
STATS_PER_PIXEL = 8

_programs = {}


def build(ctx, build_options):
    key = (ctx.int_ptr, build_options)
    if key not in _programs:
        prg = cl.Program(ctx, '#include "render.cl"\n').build(options=build_options)
        _programs[key] = prg
    return _programs[key]


def render(session: Session, ctx=None, queue=None, tile=65536):
    """Returns (image (H, W, 3) float32 linear radiance, stats array (H*W, 8) uint32)."""
    if ctx is None:
        ctx = cl.create_some_context(interactive=False)
    if queue is None:
        queue = cl.CommandQueue(ctx)
    prg = build(ctx, session.build_options)
    mf = cl.mem_flags
    bufs = [cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.frombuffer(session.buffer(n), np.uint8))
            for n in session.kernel_buffers()]
    total = session.width * session.height
    cap = min(total, tile)
    cap = (cap + LOCAL_SIZE - 1) // LOCAL_SIZE * LOCAL_SIZE
    out = cl.Buffer(ctx, mf.WRITE_ONLY, 16 * cap)
    st = cl.Buffer(ctx, mf.WRITE_ONLY, 4 * STATS_PER_PIXEL * cap)
    img = np.empty((total, 4), np.float32)
    stats = np.empty((total, STATS_PER_PIXEL), np.uint32)
    knl = cl.Kernel(prg, "rt_render")
    done = 0
    while done < total:
        n = min(cap, total - done)
        glob = (n + LOCAL_SIZE - 1) // LOCAL_SIZE * LOCAL_SIZE
        knl(queue, (glob,), (LOCAL_SIZE,), *bufs, np.int32(done), np.int32(n), out, st)
        cl.enqueue_copy(queue, img[done:done + n], out)
        cl.enqueue_copy(queue, stats[done:done + n], st)
        done += n
    queue.finish()
    return img[:, :3].reshape(session.height, session.width, 3).copy(), stats


def render_scene(scene, *options, ctx=None, queue=None):
    """rtcl.render_scene("a.ray", "-z", 64, 64) -> (H, W, 3) float32."""
    with Session(scene, *options) as s:
        img, _ = render(s, ctx, queue)
    return img

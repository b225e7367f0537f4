"""rtcl: rt from Python. librt (C) loads and packs scenes; the same OpenCL
kernels run through pyopencl.

    import rtcl
    img = rtcl.render_scene("scenes/showcase.ray", "-z", 320, 240, "-r", 3)
"""
import os as _os

# as librt does (host/cl/device.c): PoCL makes one kernel for any work-group size at
# build time rather than one per size at each first launch (seconds each); before PoCL starts
_os.environ.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")

from .session import RenderError, SceneError, Session  # noqa: E402, F401


def render_scene(scene, *options, ctx=None, queue=None):
    from .renderer import render_scene as _r

    return _r(scene, *options, ctx=ctx, queue=queue)


def to_8bit(img):
    """round(clamp(E, 0, 1) * 255), as every 8-bit writer of rt (extensions.md 8.6)."""
    import numpy as np

    return np.floor(np.clip(np.nan_to_num(img, nan=0.0), 0, 1) * 255 + 0.5).astype(np.uint8)

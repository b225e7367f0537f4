"""rtcl: rt from Python. librt (C) loads and packs scenes and renders them
on OpenCL; the same kernels also run through pyopencl (rtcl.renderer).

    import rtcl
    with rtcl.load("scenes/showcase.ray", size=(320, 240), depth=3) as s:
        r = s.render()                 # r.image: (H, W, 3) float32, r.stats
        s.set_camera((0, 1, 6), (0, 0, -1), (0, 1, 0))
        rtcl.save("out.png", s.render().image)   # byte for byte what rt writes
"""
from __future__ import annotations

import os

# as librt does (host/cl/device.c): PoCL makes one kernel for any work-group size at
# build time rather than one per size at each first launch (seconds each); before PoCL starts
os.environ.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")

from typing import Any, Optional, Union  # noqa: E402

from .image import Render, save, srgb, to_8bit  # noqa: E402
from .scene import Csg, Group, Scene, compose, identity, rotate, scale, translate  # noqa: E402
from .session import (OPTION_NAMES, Camera, ClosedSessionError, OptionsError, RenderError,  # noqa: E402
                      RenderStats, SceneError, SceneFileNotFoundError, Session)

__version__ = "0.1.0"

__all__ = [
    "load", "render_scene", "Session", "Scene", "Group", "Csg", "Render", "RenderStats", "Camera",
    "SceneError", "SceneFileNotFoundError", "OptionsError", "RenderError", "ClosedSessionError",
    "to_8bit", "srgb", "save", "translate", "rotate", "scale", "compose", "identity", "OPTION_NAMES",
    "__version__",
]


def _is_text(source: str) -> bool:
    return "\n" in source or source.lstrip().startswith("#")


def load(source: Union[str, "os.PathLike[str]", Scene], *, base_dir: Optional[Union[str, "os.PathLike[str]"]] = None,
         **options: Any) -> Session:
    """A :class:`Session` of a scene: a .ray file (a path), RAY text (a string that
    holds a newline or starts with #; relative includes and maps resolve in base_dir,
    by default the current directory) or an :class:`rtcl.Scene`.

    Options are keywords (:data:`OPTION_NAMES`): ``size=(w, h)`` or width/height, depth,
    contribution, jitter, shadow_rays, blur_rays, fisheye, light_radius, seed, sampler,
    accel, octree_depth, octree_leaf, kernel, precision, device, bump, color_shadows;
    ``files={path: bytes}`` reads every file from memory and ``keep_files=True`` keeps the
    bytes read, as for :class:`Session`.

    Raises ``FileNotFoundError`` (:class:`SceneFileNotFoundError`) for a missing scene
    or included file, ``ValueError`` (:class:`OptionsError`) for a bad option and
    :class:`SceneError` (``filename``, ``line``, ``column``) for a scene error."""
    if isinstance(source, Scene):
        return Session(text=source.ray(), base_dir=base_dir if base_dir is not None else source.base_dir, **options)
    if isinstance(source, str) and _is_text(source):
        return Session(text=source, base_dir=base_dir, **options)
    if base_dir is not None:
        raise TypeError("base_dir is for scene text; a file's paths resolve in its own directory")
    return Session(source, **options)


def render_scene(scene: Union[str, "os.PathLike[str]"], *options: Any, ctx: Any = None, queue: Any = None) -> Any:
    """Renders a .ray file with rt's options through pyopencl (rtcl.renderer);
    returns (H, W, 3) float32."""
    from .renderer import render_scene as _r

    return _r(scene, *options, ctx=ctx, queue=queue)

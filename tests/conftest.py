"""Shared fixtures: one OpenCL context for the whole session (PoCL on CPU in CI).

`ctx_factory` follows pyopencl's idiom: a callable returning the context.
RT_CL_DEVICE (P:D or a name substring) picks a device, as `rt --device`.
"""
import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
KERNELS = ROOT / "kernels"
SHARED = ROOT.parent / "shared"
EXTERNAL = SHARED / "external-scenes"


def _pick_device():
    import pyopencl as cl

    want = os.environ.get("RT_CL_DEVICE", "")
    devices = [(pi, di, d) for pi, p in enumerate(cl.get_platforms()) for di, d in enumerate(p.get_devices())]
    if not devices:
        pytest.skip("no OpenCL device")
    for pi, di, d in devices:
        if want and (want == f"{pi}:{di}" or want.lower() in d.name.lower()):
            return d
    return devices[0][2]


@pytest.fixture(scope="session")
def cl_context():
    import pyopencl as cl

    return cl.Context([_pick_device()])


@pytest.fixture(scope="session")
def ctx_factory(cl_context):
    return lambda: cl_context


@pytest.fixture(scope="session")
def cl_queue(cl_context):
    import pyopencl as cl

    return cl.CommandQueue(cl_context)

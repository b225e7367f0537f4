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


def _full_tier():
    return os.environ.get("RT_FULL_TESTS", "0") == "1" or os.environ.get("CI", "") == "true"


def pytest_collection_modifyitems(config, items):
    """The fast tier skips tests marked slow; RT_FULL_TESTS=1 or CI=true runs them."""
    if _full_tier():
        return
    skip = pytest.mark.skip(reason="slow: set RT_FULL_TESTS=1 (or CI=true) to run")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)

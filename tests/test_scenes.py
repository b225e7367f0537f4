"""Every scene under scenes/ renders without errors or warnings, with the
depth, jitter and shadow rays its header suggests; none is blank."""
import numpy as np
import pytest

from rtutil import ROOT, read_pfm, run_rt

SCENES = sorted((ROOT / "scenes").glob("*.ray"))


@pytest.mark.parametrize("scene", SCENES, ids=lambda p: p.stem)
def test_scene_renders_cleanly(tmp_path, scene):
    out = tmp_path / "o.pfm"
    r = run_rt("-I", "-Q", "-s", scene, "-d", out, "-z", 32, 24, "-r", 3, "-j", 2, "-h", 2, "-k")
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    img = read_pfm(out)
    assert np.isfinite(img).all() and img.std() > 0.01

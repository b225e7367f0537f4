"""Every scene of ../shared/external-scenes loads and renders through the rt
binary to an image of the requested size, printing exactly the warnings of
the checked-in tables (parser warnings, then packing and feature warnings)."""
import collections

import numpy as np
import pytest

from rtutil import EXTERNAL, ROOT, read_pfm, run_rt, warnings_of

SCENES = sorted(p.relative_to(EXTERNAL).as_posix() for p in EXTERNAL.rglob("*.ray"))


def _table(name):
    rows = collections.defaultdict(list)
    for ln in (ROOT / "tests" / "data" / name).read_text().splitlines():
        if ln.startswith("#") or not ln.strip():
            continue
        path, line, text = ln.split("\t")
        rows[path].append((int(line), text))
    return rows


PARSER = _table("external_warnings.tsv")
RENDER = _table("external_render_warnings.tsv")


def test_all_thirty_scenes_are_here():
    assert len(SCENES) == 30
    assert set(PARSER) <= set(SCENES) and set(RENDER) <= set(SCENES)


def _matches(got, want):
    line, text = want
    if got[0] != line:
        return False
    return got[1].startswith(text[:-1]) if text.endswith("*") else got[1] == text


# The fast tier renders these three (textures, transforms with refraction, bump
# maps); the full tier every scene.
FAST = {"hmc-rayFiles-2015/9.texture.ray", "hmc-Tests2-2016/06.test_transform_refraction.ray",
        "oseifert-labs/BumpingLab/test_bump.ray"}


@pytest.mark.parametrize("scene", [s if s in FAST else pytest.param(s, marks=pytest.mark.slow) for s in SCENES])
def test_external_scene_renders_with_expected_warnings(tmp_path, scene):
    out = tmp_path / "o.pfm"
    # depth 2 so mirrors and glass take their recursive path; bump maps on as in the original (-b)
    r = run_rt("-I", "-Q", "-s", EXTERNAL / scene, "-d", out, "-z", 24, 18, "-r", 2, "-b")
    assert r.returncode == 0, r.stderr
    img = read_pfm(out)
    assert img.shape == (18, 24, 3)
    assert np.isfinite(img).all()
    got = [(line, text) for _, line, text in warnings_of(r.stderr)]
    want = PARSER.get(scene, []) + RENDER.get(scene, [])
    assert len(got) == len(want) and all(_matches(g, w) for g, w in zip(got, want)), (got, want)
    assert "error" not in r.stderr

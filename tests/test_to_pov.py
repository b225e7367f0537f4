"""rtcl.to_pov: CSG objects converted to POV-Ray CSG (the benchmarks' POV-Ray side).

The text test needs only librt: the converted tree must have each operator's POV-Ray
form over the right members. The image test renders one scene with rt and with POV-Ray
(skipped where povray is not installed) and compares which member each pixel shows:
members have distinct flat colours (ambient only, no lights, nothing reflects), so a
pixel's colour names the member hit or the background in both renderers.

Tolerance: the two renderers cast the same pixel-centre rays (to_pov's camera mapping),
so they disagree only where a pixel centre lies within rounding of a silhouette or a
CSG seam; MAX_DIFFER = 2 % of the pixels is far above that (measured: 0 of 12,800) and far
below what a dropped or wrong operator costs (each object covers 3-8 % of the image).
"""
import re
import shutil
import subprocess

import numpy as np
import pytest

from rtutil import run_rt

rtcl = pytest.importorskip("rtcl")
from rtcl.to_pov import convert  # noqa: E402

MAX_DIFFER = 0.02
W, H = 160, 80

# member colours: ambient = diffuse (POV-Ray: ambient CA / CD times the pigment CD)
PALETTE = {"r": (1, 0, 0), "g": (0, 1, 0), "b": (0, 0, 1), "y": (1, 1, 0), "m": (1, 0, 1), "c": (0, 1, 1)}
BACKGROUND = (0.2, 0.2, 0.2)

SCENE = """#version HMCCS155FALL2005
#camera 0 -14 2.5   0 14 -2.5   0 0 1   14
#background 0.2 0.2 0.2
#ambient 1 1 1
{materials}
// union of two spheres (one solid: POV-Ray's merge)
#csg_begin -o union --
  #sphere -m r -- -6 0 0  0.9
  #sphere -m g -- -5.2 0 0.5  0.7
#csg_end
// a lens: intersection of two spheres
#csg_begin -o intersection --
  #sphere -m r -- -3 0 -0.5  1.2
  #sphere -m b -- -3 0 0.5  1.2
#csg_end
// a die: (box n sphere) - sphere, turned
#group_begin -- #rotate 25 0 0 1
  #csg_begin -o difference --
    #csg_begin -o intersection --
      #box -m y -- 0 0 0   1.6 1.6 1.6
      #sphere -m y -- 0 0 0   1.05
    #csg_end
    #sphere -m m -- 0.3 -0.5 0.4  0.5
  #csg_end
#group_end
// xor of two spheres, cut open by a box: the common part is hollow
#csg_begin -o difference --
  #csg_begin -o xor --
    #sphere -m c -- 3 0 0  1
    #sphere -m g -- 3.6 0 0  0.8
  #csg_end
  #box -m r -- 3 -1.5 0.6   4 2 1
#csg_end
// box n inv(sphere) = box - sphere
#csg_begin -o intersection --
  #box -m b -- 6 0 0   1.6 1.6 1.6
  #csg_begin -o inv -- #sphere -m y -- 6 -0.8 0.8  0.7 #csg_end
#csg_end
"""


def _scene(tmp_path):
    mats = "\n".join(f"#material -n {n} -- {r} {g} {b}  {r} {g} {b}  0 0 0  0 0 0  0 0 1"
                     for n, (r, g, b) in PALETTE.items())
    p = tmp_path / "csg.ray"
    p.write_text(SCENE.format(materials=mats))
    return p


def _shapes(text):
    """The POV-Ray objects in order: CSG words and primitive keywords."""
    return re.findall(r"\b(merge|intersection|difference|inverse|sphere|box)\b", text)


def test_csg_objects_become_pov_ray_csg(tmp_path):
    text, notes = convert(_scene(tmp_path), "-z", W, H)
    objs = [ln for ln in text.splitlines() if re.match(r"(merge|intersection|difference|object) ", ln)]
    assert len(objs) == 5, text
    assert _shapes(objs[0]) == ["merge", "sphere", "sphere"]
    assert _shapes(objs[1]) == ["intersection", "sphere", "sphere"]
    assert _shapes(objs[2]) == ["difference", "intersection", "box", "sphere", "sphere"]
    # xor: (A - B) u (B - A), then the box taken away
    assert _shapes(objs[3]) == ["difference", "merge", "difference", "sphere", "sphere", "difference", "sphere",
                                "sphere", "box"]
    assert _shapes(objs[4]) == ["intersection", "box", "sphere", "inverse"]
    # every member keeps its own material and the die's members their matrix
    assert objs[2].count("matrix") == 3
    assert objs[1].count("pigment { rgb <1, 0, 0> }") == 1 and objs[1].count("pigment { rgb <0, 0, 1> }") == 1
    assert not any("CSG" in n or "not converted" in n for n in notes), notes


def _labels(img):
    """Each pixel's nearest palette colour (0..5) or the background (6)."""
    cols = np.array(list(PALETTE.values()) + [BACKGROUND], np.float64)
    x = img[..., :3].astype(np.float64) / 255.0
    return np.argmin(((x[:, :, None, :] - cols[None, None]) ** 2).sum(-1), axis=-1)


def _png(path):
    PIL = pytest.importorskip("PIL.Image")
    return np.asarray(PIL.open(path).convert("RGB"))


@pytest.mark.skipif(shutil.which("povray") is None, reason="povray not installed")
def test_pov_ray_renders_the_same_csg_members_as_rt(tmp_path):
    scene = _scene(tmp_path)
    text, _ = convert(scene, "-z", W, H)
    pov = tmp_path / "csg.pov"
    pov.write_text(text)
    home = tmp_path / "home"
    (home / ".povray" / "3.7").mkdir(parents=True)
    p = subprocess.run(["povray", f"+I{pov}", f"+O{tmp_path / 'pov.png'}", f"+W{W}", f"+H{H}", "-D", "-V", "+FN8",
                        "-A", "File_Gamma=1.0", "Display_Gamma=1.0"], capture_output=True, text=True, timeout=300,
                       cwd=tmp_path, env={"HOME": str(home), "PATH": "/usr/bin:/bin"})
    assert p.returncode == 0, p.stderr[-2000:]
    r = run_rt("-I", "-Q", "-s", scene, "-d", tmp_path / "rt.png", "-z", W, H)
    assert r.returncode == 0, r.stderr
    a, b = _labels(_png(tmp_path / "rt.png")), _labels(_png(tmp_path / "pov.png"))
    # every member colour is seen (no operator dropped), in both
    for k in range(len(PALETTE)):
        assert (a == k).mean() > 0.003 and (b == k).mean() > 0.003, (k, (a == k).mean(), (b == k).mean())
    assert (a != b).mean() <= MAX_DIFFER, (a != b).mean()

"""Interactive mode: the GLFW window under Xvfb, driven by the test
hook RT_VIEW_SCRIPT (docs/interactive.md) and, once, by real X events
(xdotool). Each test starts its own `xvfb-run -a`; without xvfb-run the
module is skipped."""
import math
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

import rtcl
from rtutil import EXTERNAL, ROOT, RT, read_pfm, run_rt

pytestmark = pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run is not installed")

SHOWCASE = ROOT / "scenes" / "showcase.ray"
SCENES = sorted(EXTERNAL.rglob("*.ray"))
XVFB = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24"]


def _env(**extra):
    env = dict(os.environ, **extra)
    env.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")
    return env


def run_view(tmp_path, lines, *args, stdin="", timeout=180):
    """Runs the window with a script; returns the CompletedProcess."""
    script = tmp_path / "script.txt"
    script.write_text("\n".join(lines) + "\n")
    r = subprocess.run([*XVFB, str(RT), *map(str, args)], input=stdin, capture_output=True, text=True,
                       timeout=timeout, env=_env(RT_VIEW_SCRIPT=str(script)))
    assert r.returncode == 0, r.stderr
    return r


def read_camera(path):
    cam = {}
    for ln in path.read_text().splitlines():
        k, *v = ln.split()
        cam[k] = np.array([float(x) for x in v]) if k not in ("mode",) else v[0]
    return cam


def rodrigues(v, k, a):
    k = k / np.linalg.norm(k)
    return v * math.cos(a) + np.cross(k, v) * math.sin(a) + k * np.dot(k, v) * (1 - math.cos(a))


# ---- one window run over every external scene: masks and saved rayfiles ----

@pytest.fixture(scope="module")
def external_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("external")
    lines = []
    for i, p in enumerate(SCENES + [SHOWCASE]):
        lines += [f"open {p}", f"save-mask {d}/{i}.mask.pfm", f"save-ray {d}/{i}.ray"]
    run_view(d, lines + ["quit"], "-Q", "-z", 200, 200)
    return d


BG = (0.125, 0.5, 0.75)  # a background no shaded pixel of these scenes comes out as exactly


@pytest.mark.parametrize("i", range(len(SCENES) + 1), ids=[p.stem for p in SCENES] + ["showcase"])
def test_preview_silhouette_matches_raytraced(external_run, i):
    d = external_run
    # the saved rayfile (same flattened scene, absolute map paths) with a marker background
    text = re.sub(r"#background [^\n]*", "#background %r %r %r" % BG, (d / f"{i}.ray").read_text())
    (d / f"{i}.bg.ray").write_text(text)
    # the generic kernel: one program build for all these scenes, the same geometry as the specialised ones
    r = run_rt("-I", "-Q", "-s", d / f"{i}.bg.ray", "-d", d / f"{i}.rt.pfm", "-z", 200, 200, "--kernel", "generic")
    assert r.returncode == 0, r.stderr
    traced = ~np.all(read_pfm(d / f"{i}.rt.pfm") == np.float32(BG), axis=2)
    preview = read_pfm(d / f"{i}.mask.pfm")[:, :, 0] > 0.5
    iou = (traced & preview).sum() / max((traced | preview).sum(), 1)
    # 0.97: the tessellation (32 slices) is inscribed in the true surface, so the preview loses
    # up to about a pixel along curved outlines; measured 0.986 .. 1.0 on these scenes
    assert iou >= 0.97, iou


@pytest.mark.parametrize("i", range(len(SCENES) + 1), ids=[p.stem for p in SCENES] + ["showcase"])
def test_save_rayfile_round_trip(external_run, i):
    src = (SCENES + [SHOWCASE])[i]
    saved = external_run / f"{i}.ray"
    text = saved.read_text()
    assert text.startswith("#version HMCCS155FALL2002")
    assert not re.search(r"#(translate|rotate|scale)\b", text)  # FALL2005 transforms became matrices
    if src == SHOWCASE:
        assert re.search(r"#rayfile_include -n column -f /\S*scenes/parts/column.ray --", text)
        assert "#macro_begin -n tiles" in text and "#macro_instance tilerow" in text
    a, b = rtcl.Session(src), rtcl.Session(saved)
    for name in rtcl.Session.kernel_buffers() + ["bounds"]:
        assert a.buffer(name) == b.buffer(name), name  # identical bytes: doubles are written exactly


FEATURES = """#version HMCCS155FALL2005
#background 0.1 0.2 0.3
#ambient 0.2 0.2 0.2
#camera 0 -12 4  0 1 -0.3  0 0 1  28
#focal_blur 11.5 0.25
#light_dir -n sun -- 1 1 1  0.3 0.4 -1
#light_point -n lamp -r 0.25 -- 0.8 0.7 0.6  -3 -4 6  1 0.1 0.01
#light_spot -- 1 1 1  2 -2 6  -0.2 0.2 -1  1 0 0  20 0.3
#grad_begin -n heat -- 1 1 0 0   0 0 0 0   0.5 0 0 1 #grad_end
#material -n tex -t {tex} -u {tex} -a {tex} -x {tex} -- 0.1 0.1 0.1  0.7 0.7 0.7  0.2 0.2 0.2  0 0 0  0.3 0 1
#material -n noise -p -po 5 -pp 0.6 -pg heat -pf abs(x) -ps 2.5 -pa 0.75 -- 0 0 0  1 1 1  0 0 0  0 0 0  0.5 0.4 1.3
#material -n plain -- 0.2 0 0  0.8 0.1 0.1  0.5 0.5 0.5  0.1 0 0  0.9 0 1
#macro_begin -n ball -- #sphere -n b -m plain -- 0 0 0 0.5 #macro_end
#rayfile_include -n column -f {column} --
#group_begin -n g --
  #translate 1 2 0.5  #rotate 30 0 0 1  #scale 1 2 0.5
  #macro_instance ball
  #cylinder -c -m tex -t -u 0.5 -a -x -- 0 0 0  0.4 1.5
  #group_begin -- #rotate 90 1 0 0  #cone -c -n c -m noise -- 0 0 0  0.5 1 #group_end
#group_end
#csg_begin -n carved -o difference --
  #box -m plain -- 0 0 1  2 2 2
  #csg_begin -o inv -- #sphere -m noise -- 0 0 1 1.2 #csg_end
#csg_end
#csg_begin -o xor -- #torus -m tex -t -- 3 0 1  1 0.3  #macro_instance ball #csg_end
#triangle -n tri -m tex -t -- -4 0 0 0 0   -2 0 0 1 0   -3 0 2 0.5 1
#triangle -m plain -- -4 1 0  -2 1 0  -3 1 2
#group_begin -- #translate -5 3 0  #rayfile_instance column #group_end
"""


def test_save_rayfile_keeps_every_feature(tmp_path):
    scene = tmp_path / "features.ray"
    scene.write_text(FEATURES.format(tex=EXTERNAL / "hmc-rayFiles-2015" / "stripes.bmp",
                                     column=ROOT / "scenes" / "parts" / "column.ray"))
    saved = tmp_path / "saved.ray"
    run_view(tmp_path, [f"save-ray {saved}", "key q"], "-Q", "-s", scene, "-z", 64, 48)
    text = saved.read_text()
    for piece in ["#focal_blur 11.5 0.25", "#grad_begin -n heat --", "-p -po 5 -pp 0.6 -pg heat -pf abs(x) -ps 2.5 -pa 0.75",
                  "#light_point -n lamp -r 0.25 --", "#light_spot --", "#macro_begin -n ball --",
                  "#rayfile_include -n column -f", "#csg_begin -n carved -o difference --", "#csg_begin -o inv --",
                  "#csg_begin -o xor --", "#cylinder -m tex -t -u 0.5 -a -x -c --", "#cone -n c -m noise -c --",
                  "#triangle -n tri -m tex -t --", "#rayfile_instance column", "#macro_instance ball"]:
        assert piece in text, piece
    assert text.count("#group_begin") == 3 and not re.search(r"#(translate|rotate|scale)\b", text)
    # gradient keys come out sorted, as the parser stores them
    assert re.search(r"#grad_begin -n heat --\n 0 0 0 0\n 0.5 0 0 1\n 1 1 0 0\n#grad_end", text)
    a, b = rtcl.Session(scene), rtcl.Session(saved)
    for name in rtcl.Session.kernel_buffers() + ["bounds"]:
        assert a.buffer(name) == b.buffer(name), name
    assert a.defines == b.defines


# ---- controls ----

def test_drags_move_the_camera_at_the_documented_rates(tmp_path):
    cams = [tmp_path / f"c{i}.txt" for i in range(7)]
    run_view(tmp_path, [
        f"dump-camera {cams[0]}",
        "drag 100 100 130 100", f"dump-camera {cams[1]}",          # 30 px right: yaw 0.3 rad
        "drag 100 100 100 80", f"dump-camera {cams[2]}",           # 20 px up: pitch -0.2 rad
        "drag 100 100 140 100 shift", f"dump-camera {cams[3]}",    # shift, 40 px right: roll
        "drag 100 100 120 90 middle", f"dump-camera {cams[4]}",    # pan
        "drag 100 100 100 60 shift middle", f"dump-camera {cams[5]}",  # 40 px up: forward 2 units
        "drag 50 50 75 35", f"dump-camera {cams[6]}",              # both axes at once
        "quit"], "-Q", "-s", SHOWCASE, "-z", 320, 240)
    c = [read_camera(p) for p in cams]
    tol = dict(atol=1e-12)
    for k in c:
        assert k["mode"] == "preview"
        assert np.allclose(np.dot(k["fdir"], k["fup"]), 0, **tol)
        assert np.allclose(np.cross(k["fdir"], k["fup"]), k["fright"], **tol)
    # left-drag right: yaw about the camera's up vector, 0.01 rad per pixel; the camera turns left
    assert np.allclose(c[1]["fdir"], rodrigues(c[0]["fdir"], c[0]["fup"], 0.3), **tol)
    assert np.allclose(c[1]["fup"], c[0]["fup"], **tol)
    assert np.dot(c[1]["fdir"], c[0]["fright"]) < 0
    # left-drag up: pitch about the right vector; dragging up pitches the camera down
    assert np.allclose(c[2]["fdir"], rodrigues(c[1]["fdir"], c[1]["fright"], -0.2), **tol)
    assert np.allclose(c[2]["fright"], c[1]["fright"], **tol)
    assert np.dot(c[2]["fdir"], c[1]["fup"]) < 0
    # shift + left-drag right: roll; the camera's head tilts left, so the scene turns clockwise
    assert np.allclose(c[3]["fup"], rodrigues(c[2]["fup"], c[2]["fdir"], -0.4), **tol)
    assert np.allclose(c[3]["fdir"], c[2]["fdir"], **tol)
    assert np.dot(c[3]["fup"], c[2]["fright"]) < 0
    # middle-drag (20 right, 10 up): the camera moves against the mouse, 0.05 units per pixel
    want = c[3]["eye"] - 0.05 * 20 * c[3]["fright"] + 0.05 * -10 * c[3]["fup"]
    assert np.allclose(c[4]["eye"], want, **tol) and np.allclose(c[4]["fdir"], c[3]["fdir"], **tol)
    # shift + middle-drag up: forward along the viewing direction
    assert np.allclose(c[5]["eye"], c[4]["eye"] + 2.0 * c[4]["fdir"], **tol)
    # a diagonal drag: Rup(0.01 dx) Rright(0.01 dy) applied to the pose at the press
    d = rodrigues(rodrigues(c[5]["fdir"], c[5]["fright"], -0.15), c[5]["fup"], 0.25)
    assert np.allclose(c[6]["fdir"], d, **tol)


@pytest.mark.skipif(shutil.which("xdotool") is None, reason="xdotool is not installed")
def test_real_x_events_drag_save_and_quit(tmp_path):
    """No test hook: a real pointer drag and real key presses (w, then q), the file name typed on stdin."""
    saved = tmp_path / "moved.ray"
    # (an asynchronous command reads /dev/null unless its stdin is given explicitly)
    # Events, not delays: the keys go to the window once it is visible and has the focus, and
    # q only after rt has said "done!" for the save (its stderr, in a file, echoed at the end).
    log = tmp_path / "stderr.txt"
    sh = (f'exec 3<&0\n"{RT}" -Q -s "{SHOWCASE}" -z 320 240 <&3 2>"{log}" & pid=$!\n'
          'wid=$(xdotool search --sync --onlyvisible --name "hmc cs155 ray tracer" | head -1)\n'
          'xdotool mousemove --window "$wid" 100 100 windowfocus --sync "$wid"\n'
          'xdotool mousedown 1 mousemove --window "$wid" 120 100 mouseup 1\n'
          'xdotool key w\n'
          f'until grep -q "done!" "{log}" || ! kill -0 $pid 2>/dev/null; do sleep 0.1; done\n'
          f'xdotool key q\nwait $pid\nrc=$?\ncat "{log}" >&2\nexit $rc\n')
    r = subprocess.run([*XVFB, "bash", "-c", sh], input=f"{saved}\n", capture_output=True, text=True, timeout=120,
                       env=_env())
    assert r.returncode == 0, r.stderr
    assert "Save RayFile (string) : " in r.stderr and "done!" in r.stderr
    nums = re.search(r"#camera\n(.*?)// eye\n(.*?)// viewing", saved.read_text(), re.S)
    eye, d = (np.array([float(x) for x in g.split()]) for g in nums.groups())
    assert np.allclose(eye, [0, -10, 3.2])
    d0 = np.array([0, 10, -2.6]) / np.linalg.norm([0, 10, -2.6])
    up0 = np.cross(np.cross(d0, [0, 0, 1]), d0)
    assert np.allclose(d, rodrigues(d0, up0 / np.linalg.norm(up0), 0.2), atol=1e-12)


# ---- raytrace into the window ----

def test_raytrace_from_key_and_menu_matches_batch_render(tmp_path):
    opts = ["-r", 2, "-h", 2]
    run_view(tmp_path, [
        "drag 80 60 95 52",                # move the camera away from the file's
        "key r", "expect-mode rendering",  # the window stays live while the worker renders
        "wait-render", "expect-mode image",
        f"save-image {tmp_path}/key.pfm", f"save-image {tmp_path}/key.ppm", f"save-ray {tmp_path}/cam.ray",
        f"save-window {tmp_path}/window.pfm",
        "drag 10 10 11 10", "expect-mode preview",   # any camera change returns to the preview
        "input 3", "key j",                          # jittering: the value typed at the prompt
        "menu Render/Raytrace", "wait-render", "expect-mode image",
        f"save-image {tmp_path}/menu.pfm", f"save-ray {tmp_path}/cam2.ray",
        "input 100 80", "menu Render/Image Size", f"dump-camera {tmp_path}/size.txt",
        f"save-window {tmp_path}/small.pfm",
        "quit"], "-Q", "-s", SHOWCASE, "-z", 160, 120, *opts)
    for gui, ray, extra in [("key.pfm", "cam.ray", []), ("menu.pfm", "cam2.ray", ["-j", 3])]:
        r = run_rt("-I", "-Q", "-s", tmp_path / ray, "-d", tmp_path / f"cli-{gui}", "-z", 160, 120, *opts, *extra)
        assert r.returncode == 0, r.stderr
        a, b = read_pfm(tmp_path / gui), read_pfm(tmp_path / f"cli-{gui}")
        assert a.shape == (120, 160, 3) and a.std() > 0
        assert np.array_equal(a.view(np.uint32), b.view(np.uint32)), gui  # same kernels, same options
    # the window showed that image, in the 8 bits the image writers use (the .ppm saved from the window)
    shown = np.round(read_pfm(tmp_path / "window.pfm") * 255).astype(int)
    tok = (tmp_path / "key.ppm").read_text().split()
    assert tok[:4] == ["P3", "160", "120", "255"]
    assert np.array_equal(shown, np.array(tok[4:], int).reshape(120, 160, 3))
    assert read_camera(tmp_path / "size.txt")["size"].tolist() == [100, 80]
    assert read_pfm(tmp_path / "small.pfm").shape == (80, 100, 3)


def test_preview_is_drawn_lit_and_toggles(tmp_path):
    run_view(tmp_path, [f"save-window {tmp_path}/lit.pfm", "key 1", f"save-window {tmp_path}/unlit.pfm",
                        "key 6", f"save-mask {tmp_path}/culled.pfm", "key 6", f"save-mask {tmp_path}/mask.pfm",
                        "key 2", f"save-mask {tmp_path}/noxform.pfm", "quit"],
             "-Q", "-s", SHOWCASE, "-z", 160, 120)
    lit, unlit = read_pfm(tmp_path / "lit.pfm"), read_pfm(tmp_path / "unlit.pfm")
    bg = np.float32([0.55, 0.7, 0.9])
    assert (np.abs(lit - bg).max(axis=2) > 0.02).mean() > 0.3  # objects and the floor are drawn
    assert unlit.mean() < lit.mean()  # lighting off: ambient * scene ambient + emissive only
    # backface culling removes no visible surface: every face is counter-clockwise from outside
    assert np.array_equal(read_pfm(tmp_path / "culled.pfm"), read_pfm(tmp_path / "mask.pfm"))
    assert not np.array_equal(read_pfm(tmp_path / "noxform.pfm"), read_pfm(tmp_path / "mask.pfm"))


def test_progressive_display_shows_finished_rows_over_the_preview(tmp_path):
    opts = ["-z", 160, 120, "-j", 9, "-h", 3]  # slow enough that the render is mid-way after its first tile
    run_view(tmp_path, [
        f"save-window {tmp_path}/preview.pfm",
        "key r", "wait-progress 1", f"save-window {tmp_path}/partial.pfm", f"dump-camera {tmp_path}/cam.txt",
        "key escape", "expect-mode preview",  # Esc stops the raytrace
        f"save-ray {tmp_path}/cam.ray", "quit"], "-Q", "-s", SHOWCASE, *opts)
    assert read_camera(tmp_path / "cam.txt")["mode"] == "rendering"
    r = run_rt("-I", "-Q", "-s", tmp_path / "cam.ray", "-d", tmp_path / "full.ppm", *opts)
    assert r.returncode == 0, r.stderr
    tok = (tmp_path / "full.ppm").read_text().split()
    full = np.array(tok[4:], int).reshape(120, 160, 3)
    partial = np.round(read_pfm(tmp_path / "partial.pfm") * 255).astype(int)
    preview = np.round(read_pfm(tmp_path / "preview.pfm") * 255).astype(int)
    same_as_traced = np.all(partial == full, axis=(1, 2))
    same_as_preview = np.all(partial == preview, axis=(1, 2))
    rows = int(np.argmin(same_as_traced))  # the first row not yet ray traced
    assert 0 < rows < 120 and same_as_traced[:rows].all()
    assert same_as_preview[rows + 1:].all()  # below the finished tiles the preview still shows


# ---- the specialised program built in the background takes over ----

def _read_stats(path):
    return dict(ln.split(" ", 1) for ln in path.read_text().splitlines())


def test_background_build_takes_over_and_the_image_stays(tmp_path):
    """--kernel auto in the window: the generic program renders at once; the model (its hooks
    set so that specialising pays, and the launch boundary made to wait for the build, so the
    swap happens mid-render however long the build takes) builds the specialised program on a
    thread, and it takes over for the rest of the raytrace. The next raytrace starts with it,
    kept on the device (no build, no load). All three images, and rt's with the generic
    program alone, are bit-identical (the programs run the same code on the same values)."""
    from test_first_image import _scene, _tmp_cache_with_generic

    cache, _ = _tmp_cache_with_generic(tmp_path)  # the generic program only: the specialised one is built
    scene = _scene(tmp_path, "x*x")
    opts = ["-z", 64, 48, "-j", 9, "-r", 2]  # 27648 pixel-samples: launches of 4096, 8192, ... so > 2 launches
    script = tmp_path / "script.txt"
    script.write_text("\n".join([
        "key r", "wait-render", f"save-image {tmp_path}/first.pfm", f"dump-stats {tmp_path}/first.txt",
        f"save-ray {tmp_path}/cam.ray",
        "key r", "wait-render", f"save-image {tmp_path}/second.pfm", f"dump-stats {tmp_path}/second.txt",
        "quit"]) + "\n")
    env = _env(RT_VIEW_SCRIPT=str(script), RT_CACHE_DIR=str(cache), RT_TEST_GAIN="100", RT_TEST_BUILD_SECONDS="0",
               RT_TEST_WAIT_BUILD="1")
    r = subprocess.run([*XVFB, str(RT), "-s", scene, *map(str, opts)], capture_output=True, text=True, timeout=900,
                       env=env, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stderr
    first, second = _read_stats(tmp_path / "first.txt"), _read_stats(tmp_path / "second.txt")
    assert re.match(r"generic, then specialised \(auto: .*\); specialised from launch \d+$", first["program"]), first
    assert first["program_generic"] == "0" and int(first["launches"]) > 2  # it ended on the specialised program
    # the log says the same, line by line: which program rendered each raytrace
    logged = re.findall(r"elapsed time \S+, program (.*)", r.stderr)
    assert logged == [first["program"], second["program"]], r.stderr
    assert second["program"] == "specialised (auto: kept from an earlier render)", second
    assert second["program_kept"] == "1" and second["program_generic"] == "0"
    assert second["program_builds"] == first["program_builds"] == "1"  # the background build, once
    assert second["scene_loads"] == "1"
    a, b = read_pfm(tmp_path / "first.pfm"), read_pfm(tmp_path / "second.pfm")
    g = run_rt("-I", "-Q", "-s", tmp_path / "cam.ray", "-d", tmp_path / "generic.pfm", *opts, "--kernel", "generic",
               extra_env={"RT_CACHE_DIR": str(cache)})
    assert g.returncode == 0, g.stderr
    ref = read_pfm(tmp_path / "generic.pfm")
    assert ref.std() > 0.01
    for img in (a, b):
        assert np.array_equal(img.view(np.uint32), ref.view(np.uint32))

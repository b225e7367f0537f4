"""rtcl's user-facing API: load from a path, text or a Scene built in Python;
camera and options changed on one session (no re-parse, no program rebuild);
named stats, progress and cancellation; exact 8-bit values and files;
exceptions; closed sessions. Every scene here renders with the generic
kernel (every feature compiled in), so they share one program build."""
import os
import pathlib
import re
import signal
import subprocess

import numpy as np
import pytest

import rtcl
from rtcl import tradeoff

from rtutil import ROOT, RT
GENERIC = dict(kernel="generic")


def build_scene():
    """A scene with every primitive, a group with transforms, CSG and a spot light."""
    s = rtcl.Scene(background=(0.1, 0.1, 0.2), ambient=(0.2, 0.2, 0.2))
    s.camera((0, 1, 9), (0, -0.1, -1), (0, 1, 0), 28)
    s.light_point((1, 1, 1), (4, 6, 6))
    s.light_dir((0.3, 0.3, 0.3), (-1, -1, -1))
    s.light_spot((0.5, 0.5, 0.5), (0, 5, 2), (0, -1, 0), cutoff=40, dropoff=2)
    s.material("red", ambient=(0.2, 0, 0), diffuse=(0.9, 0.1, 0.1), specular=(0.5, 0.5, 0.5), kshine=0.4)
    s.material("grey", ambient=(0.1, 0.1, 0.1), diffuse=(0.6, 0.6, 0.6))
    s.material("green", diffuse=(0.1, 0.8, 0.2))
    s.sphere((-2.5, 1, 0), 0.8, "red", name="ball")
    s.box((0, -0.75, 0), (8, 0.5, 4), "grey")
    s.triangle((-3, -0.5, -1.5), (3, -0.5, -1.5), (0, 3, -2), "green")
    s.cylinder((2.5, -0.5, 0), 0.4, 1.5, "red", closed=True)
    s.cone((1, -0.5, 1), 0.5, 1.2, "green", closed=True)
    with s.group(rtcl.translate(-0.5, 1.4, 0.5), rtcl.rotate(60, 1, 0, 0), rtcl.scale(1, 1, 1)) as g:
        g.torus((0, 0, 0), 0.6, 0.2, "grey")
    with s.csg("difference") as c:
        c.box((0.8, 2.6, 0), (1, 1, 1), "red")
        c.sphere((0.8, 2.6, 0.5), 0.6, "red")
    return s


def render(session, **kw):
    return session.render(**kw)


def test_builder_text_and_file_render_the_same_image(tmp_path):
    """The builder's RAY text, loaded from a string and from a file written with it,
    renders bit-identical images; and what it shows is the scene (the red sphere)."""
    scene = build_scene()
    path = tmp_path / "built.ray"
    scene.write(path)
    assert path.read_text() == scene.ray()
    with scene.load(size=(48, 36), **GENERIC) as a, rtcl.load(path, size=(48, 36), **GENERIC) as b:
        ia, ib = a.render().image, b.render().image
        assert a.files() == [] and b.files() == [str(path)]
    assert np.array_equal(ia, ib)
    # the sphere at x = -2.5 fills pixels left of centre: red dominates there
    y, x = np.unravel_index(np.argmax(ia[..., 0] - ia[..., 1]), ia.shape[:2])
    assert ia[y, x, 0] > 0.3 and ia[y, x, 0] > 2 * ia[y, x, 1] and x < 24


def test_ten_camera_positions_one_parse_one_build():
    """One session, ten cameras: no re-parse and no program rebuild (stats count over the
    session), a different image each time, and the set camera renders as a scene with that
    #camera would (the same orthonormal frame as the parser)."""
    with build_scene().load(size=(24, 18), **GENERIC) as s:
        images = []
        for k in range(10):
            s.set_camera((k - 4.5, 1, 9), (-(k - 4.5) / 9, -0.1, -1), (0, 1, 0), 28)
            r = s.render()
            # the program is looked up each render: built at the first (none where the
            # binary cache holds it already), a cache load after, which is no build
            if k == 0:
                builds = r.stats.program_builds
                assert builds == (0 if r.stats.build_cached else 1)
            assert r.stats.scene_loads == 1 and r.stats.program_builds == builds
            assert k == 0 or r.stats.build_cached
            images.append(r.image)
        assert s.camera.eye == (4.5, 1.0, 9.0)
        last = images[-1]
    assert all(not np.array_equal(images[i], images[i + 1]) for i in range(9))
    scene = build_scene()
    scene.camera((4.5, 1, 9), (-0.5, -0.1, -1), (0, 1, 0), 28)
    with scene.load(size=(24, 18), **GENERIC) as fresh:
        assert np.array_equal(fresh.render().image, last)


def test_programs_are_kept_on_the_device_without_the_disk_cache(monkeypatch):
    """With RT_NO_CACHE=1 (no binary cache to load from) a session builds its program once
    and keeps it: ten renders, one build; a change of kernel builds the other program once,
    and changing back finds the first one still kept. The images do not change with it (the
    programs are bit-identical)."""
    monkeypatch.setenv("RT_NO_CACHE", "1")
    with build_scene().load(size=(16, 12), **GENERIC) as s:
        images = []
        for k in range(10):
            r = s.render()
            assert r.stats.program_builds == 1 and r.stats.program_kept == (k > 0), k
            assert r.stats.program_generic and r.stats.program_key == ""  # no cache: no key
            images.append(r.image)
        s.set_options(kernel="specialised")
        for k in range(2):
            r = s.render()
            assert not r.stats.program_generic
            assert r.stats.program_builds == 2 and r.stats.program_kept == (k > 0), k
            images.append(r.image)
        s.set_options(kernel="generic")
        r = s.render()
        assert r.stats.program_generic and r.stats.program_kept and r.stats.program_builds == 2
        images.append(r.image)
    assert all(np.array_equal(images[0].view(np.uint32), im.view(np.uint32)) for im in images)


def test_options_change_without_reparse():
    """set_options keeps the scene: size and jitter change the image's shape and samples;
    a bad value raises ValueError and leaves the session as it was."""
    with build_scene().load(size=(16, 12), **GENERIC) as s:
        s.render()
        s.set_options(size=(20, 10), jitter=4)
        assert (s.width, s.height, s.samples) == (20, 10, 4)
        r = s.render()
        assert r.image.shape == (10, 20, 3) and r.stats.scene_loads == 1
        with pytest.raises(ValueError):
            s.set_options(depth=1000)
        with pytest.raises(ValueError):
            s.set_options(no_such_option=1)
        assert (s.width, s.height, s.samples) == (20, 10, 4)


def test_progress_callback_and_cancel(monkeypatch):
    """progress(done, total) sees pixels finish; returning False stops within the
    launches in flight: fewer tiles, stats.interrupted, black pixels left."""
    monkeypatch.setenv("RT_TEST_LAUNCH_SAMPLES", "64")  # many small launches
    with build_scene().load(size=(32, 24), **GENERIC) as s:
        seen = []
        full = s.render(progress=lambda d, t: seen.append((d, t)))
        assert seen[-1] == (32 * 24, 32 * 24) and not full.stats.interrupted
        assert [d for d, _ in seen] == sorted(d for d, _ in seen)
        part = s.render(progress=lambda d, t: False)
        assert part.stats.interrupted and part.stats.tiles < full.stats.tiles
        assert part.stats.launches <= 3  # the one that called back and at most two in flight
        assert (part.image == 0).all(axis=2).sum() > 0


def test_ctrl_c_stops_the_render_and_raises():
    """SIGINT during a render stops it after the launches in flight and raises
    KeyboardInterrupt; the session renders again afterwards."""
    os.environ["RT_TEST_LAUNCH_SAMPLES"] = "64"
    try:
        with build_scene().load(size=(32, 24), **GENERIC) as s:
            calls = []

            def progress(done, total):
                calls.append(done)
                if len(calls) == 1:
                    os.kill(os.getpid(), signal.SIGINT)

            with pytest.raises(KeyboardInterrupt):
                s.render(progress=progress)
            assert len(calls) <= 3
            assert not s.render().stats.interrupted
    finally:
        del os.environ["RT_TEST_LAUNCH_SAMPLES"]


def test_closed_session_raises_for_every_method():
    """After close() every method and property raises ClosedSessionError (a ValueError),
    never a crash; close() again does nothing."""
    s = build_scene().load(size=(8, 8), **GENERIC)
    s.close()
    s.close()
    assert s.closed and "closed" in repr(s)
    calls = {
        "render": lambda: s.render(), "render_native": lambda: s.render_native(),
        "set_camera": lambda: s.set_camera((0, 0, 1), (0, 0, -1), (0, 1, 0), 30),
        "set_options": lambda: s.set_options(jitter=2), "camera": lambda: s.camera,
        "width": lambda: s.width, "height": lambda: s.height, "samples": lambda: s.samples,
        "defines": lambda: s.defines, "build_options": lambda: s.build_options, "files": lambda: s.files(),
        "file_contents": lambda: s.file_contents(),
        "buffer": lambda: s.buffer("prims"), "buffers": lambda: s.buffers(), "warnings": lambda: s.warnings,
        "argv": lambda: s.argv, "_cl": lambda: s._cl(), "__enter__": lambda: s.__enter__(),
        "adaptive": lambda: s.adaptive, "render_native_ex": lambda: s.render_native_ex(), "packet": lambda: s.packet,
    }
    public = {n for n in dir(rtcl.Session) if not n.startswith("_")}
    exempt = {"close", "closed", "options", "kernel_dir", "kernel_buffers"}  # need no scene
    assert public - exempt <= set(calls), public - exempt - set(calls)
    for name, call in calls.items():
        with pytest.raises(rtcl.ClosedSessionError):
            call()
    from rtcl import renderer

    with pytest.raises(rtcl.ClosedSessionError):
        renderer.render(s)


def test_exceptions(tmp_path):
    """A missing scene or include: FileNotFoundError; a bad option: ValueError; a syntax
    error: SceneError with filename, line and column."""
    with pytest.raises(FileNotFoundError):
        rtcl.load(tmp_path / "nope.ray")
    inc = tmp_path / "inc.ray"
    inc.write_text("#version HMCCS155FALL2002\n#camera 0 0 1 0 0 -1 0 1 0 30\n"
                   "#rayfile_include -n a -f missing.ray --\n#rayfile_end\n")
    with pytest.raises(FileNotFoundError) as e:
        rtcl.load(inc)
    assert isinstance(e.value, rtcl.SceneError) and (e.value.filename, e.value.line) == (str(inc), 3)
    with pytest.raises(ValueError):
        rtcl.load(inc, depth=-3)
    with pytest.raises(ValueError):
        rtcl.load(inc, size=(0, 10))
    with pytest.raises(ValueError):
        rtcl.load(inc, colour=1)
    bad = tmp_path / "bad.ray"
    bad.write_text("#version HMCCS155FALL2002\n#camera 0 0 1 0 0 -1 0 1 0 30\n#sphere -m nothing -- 0 0 0 1\n")
    with pytest.raises(rtcl.SceneError) as e:
        rtcl.load(bad)
    assert (e.value.filename, e.value.line, e.value.column) == (str(bad), 3, 1)
    assert "nothing" in e.value.text and not isinstance(e.value, (ValueError, FileNotFoundError))
    text = "#version HMCCS155FALL2002\n#camera 0 0 1 0 0 -1 0 1 0 30\n#sphere -m x --\n"
    with pytest.raises(rtcl.SceneError) as e:
        rtcl.load(text, base_dir=tmp_path)
    assert e.value.filename == f"{tmp_path}/<string>" and e.value.line == 3
    with pytest.raises(ValueError):
        tradeoff.parse_sweep(["nokey"])  # library code raises, never SystemExit


def test_text_resolves_includes_in_base_dir(tmp_path):
    """Scene text loaded with a base directory finds its relative include there, and
    files() names it."""
    sub = tmp_path / "parts"
    sub.mkdir()
    (sub / "ball.ray").write_text("#version HMCCS155FALL2002\n#material -n m -- 0 0 0 1 1 1 0 0 0 0 0 0 0 0 1\n"
                                  "#sphere -m m -- 0 0 0 1\n#rayfile_end\n")
    text = ("#version HMCCS155FALL2002\n#camera 0 0 5 0 0 -1 0 1 0 30\n#light_dir -- 1 1 1 0 0 -1\n"
            "#rayfile_include -n ball -f parts/ball.ray --\n#rayfile_instance ball\n#rayfile_end\n")
    with rtcl.load(text, base_dir=tmp_path, size=(16, 16), **GENERIC) as s:
        assert s.files() == [f"{tmp_path}/parts/ball.ray"]
        img = s.render().image
    assert img[8, 8].min() > 0.5 and img[0, 0].max() == 0  # the sphere in the middle, background black


def test_files_lists_scene_includes_and_maps():
    with rtcl.load(ROOT / "scenes" / "maps.ray") as s:
        files = s.files()
    assert files[0] == str(ROOT / "scenes" / "maps.ray")
    assert any(f.endswith("textures/glass_color.ppm") for f in files)
    assert all(os.path.exists(f) for f in files)


def test_files_kept_and_opened_from_memory(tmp_path):
    """keep_files keeps the bytes librt read, by the paths it opened; files= opens the scene
    from them alone (the originals deleted): the same buffers, the same warnings. A path not
    in the table is missing, as on disk; without keep_files there are no contents to give."""
    with rtcl.load(ROOT / "scenes" / "maps.ray", keep_files=True, **GENERIC) as s:
        contents, buffers, warnings = s.file_contents(), s.buffers(), s.warnings
        assert list(contents) == s.files() and len(contents) > 2
        for path, data in contents.items():
            assert open(path, "rb").read() == data
    with rtcl.Session(ROOT / "scenes" / "maps.ray", files=contents) as m:
        assert m.buffers() == buffers and m.warnings == warnings and m.files() == list(contents)
        with pytest.raises(ValueError):
            m.file_contents()
    main = str(ROOT / "scenes" / "maps.ray")
    with pytest.raises(FileNotFoundError):
        rtcl.Session(main, files={})
    with rtcl.Session(main, files={main: contents[main]}) as bare:  # the maps missing: warnings, as rt gives
        missing = {m for w in bare.warnings for m in re.findall(r"cannot open '([^']+)': No such file", w)}
        assert missing == set(contents) - {main}


def _ppm_values(path):
    tok = path.read_text().split()
    assert tok[0] == "P3"
    w, h = int(tok[1]), int(tok[2])
    return np.array(tok[4:], np.int64).reshape(h, w, 3)


def test_to_8bit_and_save_match_the_binary(tmp_path):
    """rt writes every format; rtcl renders the same scene and saves it: the files are
    byte-identical, and to_8bit is the PPM's values."""
    scene = build_scene()
    path = tmp_path / "s.ray"
    scene.write(path)
    with rtcl.load(path, size=(40, 30), **GENERIC) as s:
        r = s.render()
    for ext in rtcl.image.FORMATS:
        ref, mine = tmp_path / f"rt{ext}", tmp_path / f"py{ext}"
        subprocess.run([str(RT), "-I", "-Q", "-s", str(path), "-d", str(ref), "-z", "40", "30", "--kernel", "generic"],
                       check=True, env={**os.environ})
        r.save(mine)
        assert mine.read_bytes() == ref.read_bytes(), ext
    assert np.array_equal(r.to_8bit(), _ppm_values(tmp_path / "rt.ppm"))
    assert r._repr_png_() == (tmp_path / "rt.png").read_bytes()


def test_to_8bit_rounds_as_rt_at_every_boundary(tmp_path):
    """Values at and next to every rounding boundary (k + 0.5) / 255, where float32
    arithmetic rounds differently, plus 0, negatives, NaN, inf and 1: to_8bit equals what
    librt writes."""
    k = np.arange(255, dtype=np.float64)
    mid = ((k + 0.5) / 255).astype(np.float32)
    vals = np.concatenate([mid, np.nextafter(mid, 0), np.nextafter(mid, 1),
                           np.array([0, -0.5, np.nan, np.inf, 1, 0.999999], np.float32)])
    vals = np.resize(vals, 3 * 256).reshape(16, 16, 3).astype(np.float32)
    rtcl.save(tmp_path / "v.ppm", vals)
    assert np.array_equal(rtcl.to_8bit(vals), _ppm_values(tmp_path / "v.ppm"))
    assert rtcl.srgb(np.array([0.0, 0.0031308, 1.0, 2.0]))[[0, 2, 3]].tolist() == [0.0, 1.0, 1.0]
    with pytest.raises(ValueError):
        rtcl.save(tmp_path / "v.jpg", vals)


def test_version_and_docstrings():
    assert rtcl.__version__ == "0.1.0"
    assert (pathlib.Path(rtcl.__file__).parent / "py.typed").exists()
    for name in rtcl.__all__:
        obj = getattr(rtcl, name)
        if callable(obj):
            assert obj.__doc__, name
    for name in dir(rtcl.Session):
        if not name.startswith("_"):
            assert getattr(rtcl.Session, name).__doc__, name


@pytest.mark.slow
def test_wheel_in_a_fresh_venv_renders_from_another_directory(tmp_path):
    """pip install of the project into a new venv: rtcl imports from elsewhere, with
    librt and the kernels inside the installed package, and renders."""
    if os.environ.get("RTCL_LIB"):
        pytest.skip("a librt given by RTCL_LIB (the sanitizer run): the package is tested without it")
    venv = tmp_path / "venv"
    subprocess.run(["python3", "-m", "venv", str(venv)], check=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    pins = [ln.split("#")[0].strip() for ln in (ROOT / "requirements.txt").read_text().splitlines()]
    subprocess.run(pip + [p for p in pins if p.split("==")[0] in ("numpy", "pyopencl", "pytools", "platformdirs",
                                                                  "siphash24", "typing_extensions")], check=True)
    subprocess.run(pip + [str(ROOT)], check=True, env={**os.environ, "CMAKE_BUILD_PARALLEL_LEVEL": "2"})
    code = ("import pathlib, rtcl; p = pathlib.Path(rtcl.__file__).parent; "
            "assert (p / 'lib' / 'librt.so').exists() and (p / 'kernels' / 'render.cl').exists(); "
            f"s = rtcl.load({build_scene().ray()!r}, size=(12, 9), kernel='generic'); "
            "r = s.render(); assert r.image.shape == (9, 12, 3) and r.image.max() > 0.1; "
            "print(rtcl.Session.kernel_dir())")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "RTCL_LIB", "RT_KERNEL_DIR")}
    out = subprocess.run([str(venv / "bin" / "python"), "-c", code], cwd=tmp_path, env=env, check=True,
                         capture_output=True, text=True).stdout
    assert out.strip().startswith(str(venv))

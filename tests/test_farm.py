"""rtcl.farm on a LocalCluster of 2 worker processes: tiles, sample passes and
both give the local render's bits; the scene's files reach workers only through what the
tasks ship; a worker killed mid-render loses nothing; a scene error is raised once on the
client before any task is sent. One cluster for the module, tiny images."""
import os
import shutil
import socket
import subprocess
import sys

import numpy as np
import pytest

import rtcl
from rtcl.renderer import render
from rtutil import ROOT, read_pfm, run_rt

distributed = pytest.importorskip("distributed")
from rtcl import farm  # noqa: E402

OPTS = ("-z", "24", "18", "-j", "4", "-h", "4", "--seed", "5", "-r", "1")

SCENE = """#version HMCCS155FALL2005
#camera 0 1.2 5  0 -0.2 -1  0 1 0  40
#background 0.1 0.1 0.15
#ambient 0.2 0.2 0.2
#light_point -r 0.4 -- 1 1 1  2 4 3  1 0 0
#material -n floor -- 0.2 0.2 0.2  0.6 0.6 0.6  0.1 0.1 0.1  0 0 0  0.3 0 1
#material -n red -- 0.3 0.05 0.05  0.8 0.1 0.1  0.5 0.5 0.5  0 0 0  0.6 0 1
#triangle -m floor -- -4 -1 -4  4 -1 -4  -4 -1 4
#triangle -m floor -- 4 -1 -4  4 -1 4  -4 -1 4
#sphere -m red -- -0.5 0 0 1
#sphere -m red -- 1.2 -0.5 1 0.5
"""

TEX = "P3\n2 2\n255\n255 0 0  0 255 0\n0 0 255  255 255 255\n"


def same_bits(a, b):
    return a.shape == b.shape and np.array_equal(np.asarray(a, np.float32).view(np.uint32),
                                                 np.asarray(b, np.float32).view(np.uint32))


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0",
                           silence_logs=40)
    c = Client(cluster)
    c.wait_for_workers(2, timeout=60)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    p = tmp_path_factory.mktemp("farm") / "soft.ray"
    p.write_text(SCENE)
    return p


@pytest.fixture(scope="module")
def reference(scene, cl_context, cl_queue):
    with rtcl.Session(scene, *OPTS) as s:
        assert "-DRT_SOFT_SHADOWS" in s.defines and "-DRT_JITTER" in s.defines
        assert s.samples == 4
        img, _ = render(s, cl_context, cl_queue)
    assert img.std() > 0
    return img


@pytest.mark.parametrize("tile_pixels, passes", [(50, 1), (24 * 18, 3), (100, 2), (64, 4)],
                         ids=["tiles", "passes", "both", "one-sample-passes"])
def test_split_renders_are_bit_identical(client, scene, reference, tile_pixels, passes):
    img, info = farm.render(scene, *OPTS, client=client, tile_pixels=tile_pixels, passes=passes, return_info=True)
    assert (info["tiles"], info["passes"]) == (-(-24 * 18 // tile_pixels), passes)
    assert img.dtype == np.float32 and same_bits(img, reference)


def test_automatic_split_and_map_renders(client, scene, reference, cl_context, cl_queue):
    img, info = farm.render(scene, *OPTS, client=client, return_info=True)
    assert info["tasks"] >= 2 and same_bits(img, reference)
    other = ("-z", "16", "12", "-j", "2")
    with rtcl.Session(scene, *other) as s:
        ref2, _ = render(s, cl_context, cl_queue)
    a, b = farm.map_renders(client, [(scene, OPTS), (scene, other)])
    assert same_bits(a, reference) and same_bits(b, ref2)
    [(c, info)] = farm.map_renders(client, [(scene, OPTS)], return_info=True)
    assert same_bits(c, reference) and isinstance(info["build_cached"], bool) and info["render_seconds"] > 0


def test_another_default_client_in_the_process(client, scene, reference):
    """as_completed must run on the render's client's loop, not on the default client's."""
    from distributed import Client

    with Client(client.scheduler.address, set_as_default=True):
        img = farm.render(scene, *OPTS, client=client, tile_pixels=100, passes=2)
    assert same_bits(img, reference)


def _write_textured_scene(root):
    """src/main.ray includes src/parts/ball.ray; maps: src/maps/tex.ppm (from main), ../maps/tex.ppm
    (relative to the include) and an absolute path to elsewhere/abs.ppm."""
    (root / "src" / "parts").mkdir(parents=True)
    (root / "src" / "maps").mkdir()
    (root / "elsewhere").mkdir()
    (root / "src" / "maps" / "tex.ppm").write_text(TEX)
    (root / "elsewhere" / "abs.ppm").write_text(TEX.replace("255 0 0", "9 9 9"))
    (root / "src" / "parts" / "ball.ray").write_text(
        "#version HMCCS155FALL2005\n"
        "#material -n shiny -t ../maps/tex.ppm -- 0.1 0.1 0.1  0.2 0.6 0.9  0.6 0.6 0.6  0 0 0  0.7 0 1\n"
        f"#material -n far -t {root / 'elsewhere' / 'abs.ppm'} -- 0.1 0.1 0.1  0.9 0.9 0.2  0 0 0  0 0 0  0.2 0 1\n"
        "#sphere -m shiny -t -- 0 0 0 0.8\n#sphere -m far -t -- 1.3 -0.4 0.6 0.4\n")
    (root / "src" / "main.ray").write_text(
        SCENE.split("#triangle")[0]
        + "#material -n tex -t maps/tex.ppm -- 0.2 0.2 0.2  0.7 0.7 0.7  0 0 0  0 0 0  0.2 0 1\n"
        "// #rayfile_include -n nope -f commented/out.ray --\n"
        "#rayfile_include -n ball -f parts/ball.ray --\n"
        "#triangle -m tex -t -- -4 -1 -4 0 0  4 -1 -4 1 0  -4 -1 4 0 1\n#triangle -m floor -- 4 -1 -4  4 -1 4  -4 -1 4\n"
        "#rayfile_instance ball\n")
    return root / "src" / "main.ray"


def test_included_and_mapped_files_are_shipped(client, tmp_path, cl_context, cl_queue):
    main = _write_textured_scene(tmp_path)
    with rtcl.Session(main, *OPTS) as s:
        assert not [w for w in s.warnings if "cannot load" in w]  # every map loads here
        ref, _ = render(s, cl_context, cl_queue)
        opened = s.files()
    bundle = farm.pack_scene(main, *OPTS)
    # the paths librt opened, joined as it joins them (`..` and the absolute path as written)
    src = f"{tmp_path}/src"
    assert list(bundle.files) == opened == [f"{src}/main.ray", f"{src}/maps/tex.ppm", f"{src}/parts/ball.ray",
                                            f"{src}/parts/../maps/tex.ppm", f"{tmp_path}/elsewhere/abs.ppm"]
    for path, data in bundle.files.items():
        assert data == open(path, "rb").read(), path  # the bytes unchanged: nothing rewritten
    # The originals are gone: neither the client nor a worker can read anything but the bundle.
    shutil.rmtree(tmp_path / "src")
    shutil.rmtree(tmp_path / "elsewhere")
    img, info = farm.render(bundle, *OPTS, client=client, tile_pixels=100, passes=2, return_info=True)
    assert same_bits(img, ref)
    assert info["worker_processes"] == 2  # both workers opened the shipped scene
    assert not [w for w in info["worker_warnings"] if "cannot load" in w]  # and loaded every map


def test_pack_scene_holds_what_librt_read(tmp_path):
    """Only what the parser reads: not in comments, not before #version or after #rayfile_end,
    not a flag's value; paths relative to the naming file, ./ stripped; a missing map is left
    out and warns on the bundle as on the disk; a scene error (a cycle) raises."""
    for name in ("a.ppm", "b.ppm", "c.ppm", "d.ppm", "e.ppm", "f.ppm"):
        (tmp_path / name).write_text(TEX)
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "g.ppm").write_text(TEX)
    (tmp_path / "sub" / "inc.ray").write_text("#version HMCCS155FALL2005\n#material -n g -t ./g.ppm -u gone.ppm "
                                              "-- 0 0 0  1 1 1  0 0 0  0 0 0  0 0 1\n")
    top = tmp_path / "top.ray"
    top.write_text(
        "#material -n pre -t f.ppm -- before #version: skipped\n"
        "#version HMCCS155FALL2005\n#camera 0 0 5  0 0 -1  0 1 0  30\n"
        "/* #material -n c -t c.ppm -- */ #material -n -t -u ./a.ppm -- 0 0 0  1 1 1  0 0 0  0 0 0  0 0 1\n"
        "// #material -n d -t d.ppm --\n"
        "#material -n m2 -x b.ppm -po 3 -- 0 0 0  1 1 1  0 0 0  0 0 0  0 0 1\n"
        "#rayfile_include -n i -f sub/inc.ray --\n"
        "#rayfile_end\n#material -n late -t e.ppm --\n")
    b = farm.pack_scene(top)
    assert list(b.files) == [str(top), f"{tmp_path}/a.ppm", f"{tmp_path}/b.ppm", f"{tmp_path}/sub/inc.ray",
                             f"{tmp_path}/sub/g.ppm"]
    assert b.main == str(top) and b.files[str(top)] == top.read_bytes()
    with rtcl.Session(top) as disk, b.session() as mem:
        assert mem.warnings == disk.warnings and len(disk.warnings) == 1 and "gone.ppm" in disk.warnings[0]
        assert mem.buffers() == disk.buffers()
    (tmp_path / "sub" / "inc.ray").write_text("#version HMCCS155FALL2005\n#rayfile_include -n back -f ../top.ray --\n")
    with pytest.raises(rtcl.SceneError, match="include cycle"):
        farm.pack_scene(top)


# A scene with an absolute include, an include through `..`, every kind of map and, in
# references librt reads, what a tokenizer of its own would misread: `//` and `/*/` inside paths
# (no comments: rt's comment is a token that begins with // or /*), `#` inside a path; and,
# where librt reads nothing, references to a file that would change the image.
MAPS = """junk before #version: #rayfile_include -n ghost -f {root}/ghost.ray --
#version HMCCS155FALL2005
#camera 0 1.2 5  0 -0.2 -1  0 1 0  40
#background 0.1 0.1 0.15
#ambient 0.2 0.2 0.2
#light_point -- 1 1 1  2 4 3  1 0 0
/* #rayfile_include -n ghost -f {root}/ghost.ray -- */
#material -n floor -t maps//tex.ppm -u maps//bump.ppm -- 0.2 0.2 0.2  0.6 0.6 0.6  0.1 0.1 0.1  0 0 0  0.3 0 1
#material -n glass -a maps/#alpha.ppm -x maps/#alpha.ppm -- 0.1 0.1 0.1  0.3 0.5 0.8  0.5 0.5 0.5  0 0 0  0.6 0.5 1.2
#triangle -m floor -t -u 0.7 -- -4 -1 -4 0 0  4 -1 -4 1 0  -4 -1 4 0 1
#triangle -m floor -t -u 0.7 -- 4 -1 -4 1 0  4 -1 4 1 1  -4 -1 4 0 1
#rayfile_include -n up -f sub/../parts/*/ball.ray --
#rayfile_include -n far -f {root}/abs/far.ray --
#rayfile_instance up
#rayfile_instance far
#sphere -m glass -a -x -- 0.6 0.1 1.5 0.5
#rayfile_end
#rayfile_include -n ghost -f {root}/ghost.ray --
"""


def _write_maps_scene(root):
    (root / "scene" / "maps").mkdir(parents=True)
    (root / "scene" / "sub").mkdir()
    (root / "scene" / "parts" / "*").mkdir(parents=True)
    (root / "abs").mkdir()
    (root / "scene" / "maps" / "tex.ppm").write_text(TEX)
    (root / "scene" / "maps" / "bump.ppm").write_text("P3\n2 1\n255\n0 0 0  255 255 255\n")
    (root / "scene" / "maps" / "#alpha.ppm").write_text("P3\n1 2\n255\n40 40 40  220 220 220\n")
    ball = "#version HMCCS155FALL2005\n#material -n b -- 0.3 0 0  0.8 0.1 0.1  0.5 0.5 0.5  0 0 0  0.6 0 1\n"
    (root / "scene" / "parts" / "*" / "ball.ray").write_text(ball + "#sphere -m b -- -0.5 0 0 1\n")
    (root / "abs" / "far.ray").write_text(ball + "#sphere -m b -- 1.2 -0.5 0.6 0.5\n")
    (root / "ghost.ray").write_text(ball + "#sphere -m b -- 0 0 3 2\n")  # would cover the view
    main = root / "scene" / "main.ray"
    main.write_text(MAPS.format(root=root))
    return main


def test_absolute_dotdot_and_maps_render_as_rt_does(client, tmp_path):
    """The farm's image of that scene is rt's own render, bit for bit; the bundle holds exactly
    the files librt read (no ghost), and the workers read every map from it."""
    main = _write_maps_scene(tmp_path)
    opts = (*OPTS, "--bump")
    r = run_rt("-I", "-Q", "-s", main, "-d", tmp_path / "rt.pfm", *opts)
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr
    ref = read_pfm(tmp_path / "rt.pfm")
    img, info = farm.render(main, *opts, client=client, tile_pixels=100, passes=2, return_info=True)
    assert same_bits(img, ref)
    scene = str(tmp_path / "scene")
    assert info["scene_files"] == sorted([f"{scene}/main.ray", f"{scene}/maps//tex.ppm", f"{scene}/maps//bump.ppm",
                                          f"{scene}/maps/#alpha.ppm", f"{scene}/sub/../parts/*/ball.ray",
                                          f"{tmp_path}/abs/far.ray"])
    assert info["worker_processes"] == 2 and info["worker_warnings"] == []
    # the maps matter: without them the image differs
    plain = tmp_path / "scene" / "plain.ray"
    plain.write_text(main.read_text().replace(" -t maps//tex.ppm -u maps//bump.ppm", "")
                     .replace(" -a maps/#alpha.ppm -x maps/#alpha.ppm", ""))
    assert run_rt("-I", "-Q", "-s", plain, "-d", tmp_path / "plain.pfm", *opts).returncode == 0
    assert not same_bits(read_pfm(tmp_path / "plain.pfm"), ref)


def test_farm_reads_no_ray_text():
    """The farm module holds no RAY tokenizer: the files a scene needs come from librt."""
    import inspect

    src = inspect.getsource(farm)
    assert not any(hasattr(farm, n) for n in ("_tokens", "_references", "_c_join"))
    for word in ("#rayfile_include", "#material", "#version", "#rayfile_end"):
        assert word not in src.replace("(#rayfile_include -f)", "").replace("(#material -t -u -a -x)", ""), word


def test_worker_killed_mid_render_loses_nothing(client, scene, reference, tmp_path):
    marker = tmp_path / "killed"

    def kill_when_rendering(dask_worker, marker=str(marker)):
        """On one worker: SIGKILL this worker process while it executes its third render task."""
        import os
        import signal
        import threading
        import time

        def watch():
            seen = set()  # render tasks this worker has started: kill it in its third
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                try:
                    keys = [str(ts.key) for ts in list(dask_worker.state.executing)]
                except RuntimeError:  # the set changed while copied
                    continue
                keys = [k for k in keys if k.startswith("rtcl-render-")]
                seen.update(keys)
                if keys and len(seen) >= 3:
                    with open(marker, "w") as f:
                        f.write(f"{os.getpid()} {keys}")
                    os.kill(os.getpid(), signal.SIGKILL)
                time.sleep(0.001)

        threading.Thread(target=watch, daemon=True).start()
        return os.getpid()

    victim = sorted(client.scheduler_info()["workers"])[0]
    pid = client.run(kill_when_rendering, workers=[victim])[victim]
    img, info = farm.render(scene, *OPTS, client=client, tile_pixels=24, passes=2, retries=1, return_info=True)
    assert marker.exists(), "the worker was not killed"
    killed_pid, executing = marker.read_text().split(" ", 1)
    assert int(killed_pid) == pid and "rtcl-render-" in executing
    assert same_bits(img, reference)
    assert info["tasks"] == 36
    client.wait_for_workers(2, timeout=60)  # the nanny restarts it, for the tests below
    assert pid not in client.run(os.getpid).values()


BAD = "#version HMCCS155FALL2002\n#camera 0 0 1 0 0 -1 0 1 0 30\n#sphere -m nothing -- 0 0 0 1\n"


def test_scene_error_raised_once_before_any_task(client, tmp_path, monkeypatch):
    bad = tmp_path / "bad.ray"
    bad.write_text(BAD)
    sent = []
    for name in ("submit", "map", "scatter", "compute"):
        monkeypatch.setattr(client, name, lambda *a, _n=name, **k: sent.append(_n))
    with pytest.raises(rtcl.SceneError) as e:
        farm.render(bad, "-z", "8", "8", client=client)
    assert "bad.ray:3:" in str(e.value)
    with pytest.raises(rtcl.SceneError):
        farm.map_renders(client, [(bad, ())])
    assert sent == []


def _farm_cli(*args, timeout=120):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "python"), os.environ.get("PYTHONPATH", "")]))
    env.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")
    return subprocess.run([sys.executable, "-m", "rtcl.farm", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=timeout, stdin=subprocess.DEVNULL)


def test_cli_scene_error_reported_once_without_contacting_the_scheduler(tmp_path):
    """The scheduler address is a socket of this test's that listens and never
    accepts: a connection attempt would sit in its backlog, so an empty backlog
    after the CLI exits shows that none was made."""
    bad = tmp_path / "bad.ray"
    bad.write_text(BAD)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen(8)
        port = srv.getsockname()[1]
        r = _farm_cli(bad, "-d", tmp_path / "o.png", "--scheduler", f"tcp://127.0.0.1:{port}", "-z", "8", "8")
        srv.setblocking(False)
        with pytest.raises(BlockingIOError):
            srv.accept()[0].close()  # a connection: the CLI contacted the scheduler
    assert r.returncode == 2, r.stderr
    assert len([ln for ln in r.stderr.splitlines() if ": error: " in ln]) == 1, r.stderr
    assert "bad.ray:3:" in r.stderr
    assert not (tmp_path / "o.png").exists()
    r = _farm_cli(bad, "-d", tmp_path / "o.gif")
    assert r.returncode == 2 and "unsupported image type" in r.stderr


@pytest.mark.slow  # the fast tier keeps test_cli_local_cluster
def test_cli_on_the_cluster_writes_what_rt_writes(client, scene, reference, tmp_path):
    addr = client.scheduler.address
    r = _farm_cli(scene, "-d", tmp_path / "o.pfm", "--scheduler", addr, "--tile-pixels", "100", "--passes", "2", *OPTS)
    assert r.returncode == 0, r.stderr
    assert "100%" in r.stderr and "10/10 tasks" in r.stderr
    assert same_bits(read_pfm(tmp_path / "o.pfm"), reference)
    r = _farm_cli(scene, "-d", tmp_path / "o.png", "--scheduler", addr, "-Q", *OPTS)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    n = run_rt("-I", "-Q", "-s", scene, "-d", tmp_path / "rt.png", *OPTS)
    assert n.returncode == 0, n.stderr
    assert (tmp_path / "o.png").read_bytes() == (tmp_path / "rt.png").read_bytes()


def test_cli_local_cluster(scene, reference, tmp_path):
    r = _farm_cli(scene, "-d", tmp_path / "o.pfm", "--workers", "1", *OPTS)
    assert r.returncode == 0, r.stderr
    assert same_bits(read_pfm(tmp_path / "o.pfm"), reference)

"""Hardening (extensions.md 8.6): the exit codes, each limit with a
clear error, device faults (no platform, no device, a kernel that does not
build, CL_OUT_OF_RESOURCES at launch, a scene larger than the device's
memory), absurd numbers, interrupted renders (SIGINT/SIGTERM, --partial) and
the fuzz regression corpus replayed through rt."""
import concurrent.futures
import os
import re
import shutil
import signal
import struct
import subprocess
import threading
import time
import zlib

import numpy as np
import pytest

from rtcl._lib import lib
from rtcl.renderer import launch_pixels
from rtutil import EXTERNAL, RT, ROOT, RT_RUN, read_pfm, run_rt

FUZZ = ROOT / "tests" / "fuzz"
SPHERE = EXTERNAL / "hmc-rayFiles-2015" / "1.sphere.ray"

HEAD = """#version HMCCS155FALL2005
#background 0.2 0.3 0.4
#ambient 0.2 0.2 0.2
#camera 0 0 10  0 0 -1  0 1 0  30
#light_point -- 1 1 1  5 5 10  1 0 0
#material -n m -- 0.2 0.2 0.2  0.6 0.5 0.4  0.3 0.3 0.3  0 0 0  0.5 0 1
"""

# Every pixel hits the big mirror-like sphere, lit by two soft lights: a render
# whose cost is the same all over the image (a few seconds at the sizes below).
SLOW = HEAD + """#light_point -r 0.5 -- 0.5 0.5 0.5  -3 2 8  1 0 0
#sphere -m m -- 0 0 -30 34
#sphere -m m -- 1 0 2 0.5
#sphere -m m -- -1 0.5 2 0.5
"""
SLOW_ARGS = ["-z", 480, 360, "-j", 16, "-h", 8, "-r", 3]  # 3.5 s on 2 idle cores, 15 s on busy ones
W, H = 480, 360
# Interrupted renders are signalled on an event (a progress line), never after
# a sleep, and their outcome is asserted, not how long it took. They render 4x
# the samples (14 s on 2 idle cores): after the event that triggers the signal
# (at most 10% done) seconds of launches are left, so the signal lands
# mid-render however slow the machine; the process ends after the launch in
# flight, so the long render costs nothing.
INTERRUPT_ARGS = ["-z", W, H, "-j", 64, "-h", 8, "-r", 3]


def rt(*args, timeout=300, **env):
    """run_rt with extra environment variables."""
    return run_rt(*args, timeout=timeout, extra_env=env, errors="replace")


def write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def files_in(d):
    return sorted(p.name for p in d.iterdir())


# ---- exit codes (extensions.md 8.6: 0 done; 1 device, render or write error; 2 usage, scene or input) ----

@pytest.mark.parametrize("case, code, needle", [
    ("render", 0, None),
    ("help", 0, "usage"),
    ("usage", 2, "unrecognized option"),
    ("no-source", 2, "requires -s"),
    ("scene-error", 2, "no #camera"),
    ("missing-scene", 2, "cannot open scene file"),
    ("missing-include", 2, "cannot open included rayfile"),
    ("unwritable", 1, "does not exist"),
    ("no-device", 1, "no OpenCL device matches"),
])
def test_exit_codes(tmp_path, case, code, needle):
    out = tmp_path / "out" / "o.png"
    out.parent.mkdir()
    scene = write(tmp_path / "s.ray", HEAD + "#sphere -m m -- 0 0 0 1\n")
    args = {
        "render": ["-I", "-s", scene, "-d", out, "-z", 8, 6],
        "help": ["--help"],
        "usage": ["-I", "-s", scene, "-d", out, "--bogus"],
        "no-source": ["-I", "-d", out],
        "scene-error": ["-I", "-s", write(tmp_path / "e.ray", "#version HMCCS155FALL2005\n"), "-d", out],
        "missing-scene": ["-I", "-s", tmp_path / "nope.ray", "-d", out],
        "missing-include": ["-I", "-s", write(tmp_path / "i.ray", HEAD + "#rayfile_include -n x -f gone.ray --\n"),
                            "-d", out],
        "unwritable": ["-I", "-s", scene, "-d", tmp_path / "no" / "such" / "o.png", "-z", 8, 6],
        "no-device": ["-I", "-s", scene, "-d", out, "-z", 8, 6, "--device", "no-such-device-anywhere"],
    }[case]
    r = run_rt(*args)
    assert r.returncode == code, (r.returncode, r.stderr)
    if needle:
        assert needle in r.stdout + r.stderr
    if code == 0 and case == "render":
        assert out.exists()
    else:
        assert files_in(out.parent) == []


# ---- limits: a clear error naming the limit, and nothing written ----

@pytest.mark.parametrize("opt, needle", [
    (["-z", 100000, 100000], "[1, 16384]"),
    (["-z", 16385, 10], "[1, 16384]"),
    (["-z", 10, 16385], "[1, 16384]"),
    (["-r", 65], "[0, 64]"),
    (["-j", 4097], "[0, 4096]"),
    (["-h", 4097], "[0, 4096]"),
    (["-f", 4097], "[1, 4096]"),
    (["-j", 99999999999999999999], "not an integer"),
    (["-c", "nan"], "not a finite number"),
    (["-e", "inf"], "not a finite number"),
    (["--light-radius", "1e999"], "not a finite number"),
])
def test_option_limits(tmp_path, opt, needle):
    r = run_rt("-I", "-s", SPHERE, "-d", tmp_path / "o.png", *opt)
    assert r.returncode == 2, r.stderr
    assert needle in r.stderr
    assert files_in(tmp_path) == []


@pytest.mark.parametrize("opt", [pytest.param(["-r", 64], marks=pytest.mark.slow), ["-j", 4096], ["-h", 4096],
                                 ["-f", 4096], ["-z", 16384, 1]])
def test_limits_themselves_are_accepted(tmp_path, opt):
    scene = write(tmp_path / "s.ray", HEAD + "#focal_blur 10 0.1\n#sphere -m m -- 0 0 0 1\n")
    size = [] if opt[0] == "-z" else ["-z", 1, 1]
    r = run_rt("-I", "-Q", "-s", scene, "-d", tmp_path / "o.pfm", *size, *opt)
    assert r.returncode == 0, r.stderr
    assert np.isfinite(read_pfm(tmp_path / "o.pfm")).all()


def _chain(tmp_path, n):
    """main.ray includes c1.ray, which includes c2.ray, ... down to cn.ray: include depth n."""
    for i in range(1, n + 1):
        body = f"#rayfile_include -n c -f c{i + 1}.ray --\n#rayfile_instance c\n" if i < n else \
            "#material -n m -- 0 0 0  1 1 1  0 0 0  0 0 0  0 0 1\n#sphere -m m -- 0 0 0 1\n"
        write(tmp_path / f"c{i}.ray", "#version HMCCS155FALL2005\n" + body)
    return write(tmp_path / "main.ray", HEAD + "#rayfile_include -n c -f c1.ray --\n#rayfile_instance c\n")


def test_include_depth_32_is_allowed_33_is_an_error(tmp_path):
    ok = _chain(tmp_path / "ok", 32)
    r = run_rt("-I", "-Q", "-s", ok, "-d", tmp_path / "o.pfm", "-z", 4, 3)
    assert r.returncode == 0, r.stderr
    deep = _chain(tmp_path / "deep", 33)
    r = run_rt("-I", "-Q", "-s", deep, "-d", tmp_path / "p.pfm", "-z", 4, 3)
    assert r.returncode == 2
    assert "c32.ray:2:" in r.stderr and "include depth exceeds 32" in r.stderr
    assert not (tmp_path / "p.pfm").exists()


def test_include_cycles_are_errors(tmp_path):
    write(tmp_path / "a.ray", "#version HMCCS155FALL2005\n#rayfile_include -n b -f b.ray --\n")
    write(tmp_path / "b.ray", "#version HMCCS155FALL2005\n#rayfile_include -n a -f ./a.ray --\n")
    main = write(tmp_path / "main.ray", HEAD + "#rayfile_include -n a -f a.ray --\n")
    r = run_rt("-I", "-Q", "-s", main, "-d", tmp_path / "o.png")
    assert r.returncode == 2
    assert "include cycle: " in r.stderr and "a.ray -> " in r.stderr
    selfref = write(tmp_path / "self.ray", HEAD + "#rayfile_include -n me -f self.ray --\n")
    r = run_rt("-I", "-Q", "-s", selfref, "-d", tmp_path / "o.png")
    assert r.returncode == 2 and "include cycle" in r.stderr
    assert not (tmp_path / "o.png").exists()


def test_include_bomb_stops_at_the_file_limit(tmp_path):
    """Files that include the next file twice: 2^24 parses unchecked; stopped at 4096 files."""
    n = 24
    for i in range(n):
        write(tmp_path / f"f{i}.ray", "#version HMCCS155FALL2005\n"
              f"#rayfile_include -n a -f f{i + 1}.ray --\n#rayfile_include -n b -f f{i + 1}.ray --\n")
    write(tmp_path / f"f{n}.ray", "#version HMCCS155FALL2005\n")
    main = write(tmp_path / "main.ray", HEAD + "#rayfile_include -n top -f f0.ray --\n")
    r = run_rt("-I", "-Q", "-s", main, "-d", tmp_path / "o.png", timeout=300)  # a hang guard only
    assert r.returncode == 2
    assert "more than 4096 included files" in r.stderr


def test_endless_scene_file_is_an_error(tmp_path):
    """/dev/zero as the scene: refused before anything is read (not a regular file), a clear error."""
    r = run_rt("-I", "-Q", "-s", "/dev/zero", "-d", tmp_path / "o.png", timeout=300)  # a hang guard only
    assert r.returncode == 2
    assert "cannot open scene file '/dev/zero'" in r.stderr and "only regular files" in r.stderr, r.stderr
    assert not (tmp_path / "o.png").exists()


@pytest.mark.parametrize("empty", [False, True])
def test_macro_bomb_fails_fast(tmp_path, empty):
    """Macros that instance the previous one 6 times, 12 deep: 2 billion primitives (or,
    empty, 2 billion instances of nothing): an error before memory or time runs out."""
    text = HEAD + "#macro_begin -n l0 --\n" + ("" if empty else "#sphere -m m -- 0 0 0 1\n") + "#macro_end\n"
    for i in range(1, 13):
        text += f"#macro_begin -n l{i} --\n" + f"#macro_instance l{i - 1}\n" * 6 + "#macro_end\n"
    scene = write(tmp_path / "s.ray", text + "#macro_instance l12\n")
    r = run_rt("-I", "-Q", "-s", scene, "-d", tmp_path / "o.png", timeout=300)  # a hang guard only
    assert r.returncode == 2, r.stderr
    assert "scene expands to more than" in r.stderr and ("shape items" if empty else "primitives") in r.stderr
    assert not (tmp_path / "o.png").exists()


# ---- absurd numbers: an error with file and line, or a finite image ----

ABSURD_ERRORS = {
    "nan radius": ("#sphere -m m -- 0 0 0 nan\n", ":7:", "expected a number, got 'nan'"),
    "inf position": ("#sphere -m m -- inf 0 0 1\n", ":7:", "expected a number, got 'inf'"),
    "1e309": ("#sphere -m m -- 0 0 0 1e309\n", ":7:", "out of range"),
    "1e308 radius": ("#sphere -m m -- 0 0 0 1e308\n", ":7:", "too large for the renderer's single-precision"),
    "1e308 position": ("#box -m m -- 1e308 0 0 1 1 1\n", ":7:", "too large"),
    "torus extent": ("#torus -m m -- 3e38 0 0 3e38 1e38\n", ":7:", "too large"),
    "triangle vertex": ("#triangle -m m -- 0 0 0 1 0 0 0 -1e308 0\n", ":7:", "too large"),
    "transform": ("#group_begin -- #scale 1e30 1e30 1e30\n#sphere -m m -- 0 0 0 1e30\n#group_end\n", ":8:",
                  "too large"),
    "bump scale": ("#sphere -u 1e308 -m m -- 0 0 0 1\n", ":7:", "too large"),
    "material colour": ("#material -n c -- 1e308 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n#sphere -m c -- 0 0 0 1\n", ":7:",
                        "material 'c': a number is too large"),
    "refraction index": ("#material -n c -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0.5 1e300\n#sphere -m c -- 0 0 0 1\n", ":7:",
                         "too large"),
    "light colour": ("#light_point -- 1e308 1 1  0 0 5  1 0 0\n#sphere -m m -- 0 0 0 1\n", ":7:", "light is too large"),
    "attenuation": ("#light_point -- 1 1 1  0 0 5  1e300 0 0\n#sphere -m m -- 0 0 0 1\n", ":7:", "too large"),
    "light radius": ("#light_point -r 1e300 -- 1 1 1  0 0 5  1 0 0\n#sphere -m m -- 0 0 0 1\n", ":7:", "too large"),
    "background": ("#background 1e308 0 0\n#sphere -m m -- 0 0 0 1\n", "s.ray: error", "#background"),
    "camera": ("#camera 1e300 0 10  0 0 -1  0 1 0  30\n#sphere -m m -- 0 0 0 1\n", "s.ray: error", "#camera"),
    "focal blur": ("#focal_blur 1e300 1\n#sphere -m m -- 0 0 0 1\n", "s.ray: error", "#focal_blur"),
    "singular scale": ("#group_begin -- #scale 1e-300 1e-300 1e-300\n#sphere -m m -- 0 0 0 1\n#group_end\n", ":7:",
                       "singular"),
    "negative radius": ("#sphere -m m -- 0 0 0 -1e308\n", ":7:", "must be > 0"),
    "pattern numbers": ("#material -n c -p -ps 1e308 -- 0 0 0 .5 .5 .5 0 0 0 0 0 0 0 0 1\n#sphere -t -m c -- 0 0 0 1\n",
                        ":7:", "too large"),
    "gradient": ("#grad_begin -n g -- 1e308 1e308 0 0 -1e308 0 0 1 #grad_end\n"
                 "#material -n c -p -pg g -- 0.2 0.2 0.2 0.5 0.5 0.5 0 0 0 0 0 0 0 0 1\n#sphere -t -m c -- 0 0 0 1\n",
                 ":8:", "too large"),
}


@pytest.mark.parametrize("name", sorted(ABSURD_ERRORS))
def test_absurd_numbers_are_scene_errors(tmp_path, name):
    body, where, needle = ABSURD_ERRORS[name]
    scene = write(tmp_path / "s.ray", HEAD + body)
    r = run_rt("-I", "-Q", "-s", scene, "-d", tmp_path / "o.pfm", "-z", 8, 6)
    assert r.returncode == 2, r.stderr
    assert where in r.stderr and needle in r.stderr, r.stderr
    assert not (tmp_path / "o.pfm").exists()


ABSURD_RENDERS = {
    "huge sphere": "#sphere -m m -- 0 0 0 1e30\n",
    "far sphere": "#sphere -m m -- 0 0 -1e20 1e19\n",
    "huge box": "#box -m m -- 0 0 0 1e30 1e30 1e30\n",
    "huge cylinder": "#cylinder -c -m m -- 0 0 -1e30 1e30 1e30\n",
    "huge torus": "#torus -m m -- 0 0 0 1e30 1e29\n",
    "huge triangle": "#triangle -m m -- -1e30 -1e30 -5 1e30 -1e30 -5 0 1e30 -5\n",
    "tiny sphere": "#sphere -m m -- 0 0 0 1e-30\n",
    "scaled up and down": "#group_begin -- #scale 1e-30 1e-30 1e-30\n#sphere -m m -- 0 0 0 1e30\n#group_end\n",
    "huge rotation": "#group_begin -- #rotate 1e308 1 1 1\n#sphere -m m -- 0 0 0 1\n#group_end\n",
    "far light": "#light_point -- 1 1 1  1e30 0 5  0 0 0\n#sphere -m m -- 0 0 0 1\n",
    "huge spot": "#light_spot -- 1 1 1  0 0 5  0 0 -1  1 0 0  1e300 1e300\n#sphere -m m -- 0 0 0 1\n",
    "huge shine": "#material -n c -- 0 0 0 .5 .5 .5 .5 .5 .5 0 0 0 1e308 1e308 1\n#sphere -m c -- 0 0 0 1\n",
    "huge index": "#material -n c -- 0 0 0 .5 .5 .5 .5 .5 .5 0 0 0 1 0.9 1e38\n#sphere -m c -- 0 0 0 1\n",
    "far camera": "#camera 1e30 0 10  0 0 -1  0 1 0  30\n#sphere -m m -- 0 0 0 1\n",
    "degenerate angle": "#camera 0 0 10  0 0 -1  0 1 0  1e308\n#sphere -m m -- 0 0 0 1\n",
    "huge pattern": "#material -n c -p -pf exp(x*1e308)/x^1e38 -po 2147483647 -- "
                    "0.2 0.2 0.2 0.5 0.5 0.5 0 0 0 0 0 0 0 0 1\n#sphere -t -m c -- 0 0 0 1\n",
}


@pytest.mark.parametrize("name", sorted(ABSURD_RENDERS))
def test_absurd_but_representable_numbers_render_finite(tmp_path, name):
    scene = write(tmp_path / "s.ray", HEAD + ABSURD_RENDERS[name])
    r = run_rt("-I", "-Q", "-s", scene, "-d", tmp_path / "o.pfm", "-z", 16, 12, "-r", 3, "-j", 2, "-h", 2,
               "--kernel", "generic")
    assert r.returncode == 0, r.stderr
    img = read_pfm(tmp_path / "o.pfm")
    assert np.isfinite(img).all()


# ---- device faults: a clear message and exit code 1, nothing written ----

def test_no_opencl_platform(tmp_path):
    empty = tmp_path / "vendors"
    empty.mkdir()
    r = rt("-I", "-Q", "-s", SPHERE, "-d", tmp_path / "o.png", "-z", 8, 6, OCL_ICD_VENDORS=str(empty))
    assert r.returncode == 1
    assert "no OpenCL platform found" in r.stderr
    assert not (tmp_path / "o.png").exists()
    r = rt("--list-devices", OCL_ICD_VENDORS=str(empty))
    assert r.returncode == 1 and "no OpenCL platform found" in r.stderr


@pytest.mark.parametrize("spec", ["no-such-device", "7:7"])
def test_no_matching_device(tmp_path, spec):
    r = run_rt("-I", "-Q", "-s", SPHERE, "-d", tmp_path / "o.png", "-z", 8, 6, "--device", spec)
    assert r.returncode == 1
    assert f"no OpenCL device matches --device '{spec}'" in r.stderr
    assert not (tmp_path / "o.png").exists()


def test_kernel_build_failure_shows_the_log_with_file_and_line(tmp_path):
    kdir = tmp_path / "kernels"
    shutil.copytree(ROOT / "kernels", kdir)
    text = (kdir / "shade.cl").read_text()
    if not text.endswith("\n"):
        text += "\n"
    at = text.count("\n") + 1  # 1-based line of the injected error: after everything, outside any comment
    (kdir / "shade.cl").write_text(text + "this is not OpenCL C;\n")
    r = rt("-I", "-Q", "-s", SPHERE, "-d", tmp_path / "o.png", "-z", 8, 6, RT_KERNEL_DIR=str(kdir),
           RT_CACHE_DIR=str(tmp_path / "cache"))
    assert r.returncode == 1
    assert "kernel build failed" in r.stderr
    assert f"shade.cl:{at}:" in r.stderr, r.stderr
    assert not (tmp_path / "o.png").exists()


def test_out_of_resources_at_launch(tmp_path):
    r = rt("-I", "-Q", "-s", SPHERE, "-d", tmp_path / "o.png", "-z", 8, 6, RT_TEST_FAULT="launch")
    assert r.returncode == 1
    assert "clEnqueueNDRangeKernel (rt_render) failed: CL_OUT_OF_RESOURCES" in r.stderr
    assert not (tmp_path / "o.png").exists()


@pytest.mark.parametrize("hook, needle", [
    ({"RT_TEST_MAX_ALLOC": "1000"}, "more than the device's largest allocation (1000)"),
    ({"RT_TEST_GLOBAL_MEM": "3000"}, "more than the device's memory (3000)"),
])
def test_scene_larger_than_the_device_memory(tmp_path, hook, needle):
    spheres = "".join(f"#sphere -m m -- {i % 5} {i // 5} 0 0.3\n" for i in range(25))  # 25 * 96 bytes of prims
    scene = write(tmp_path / "s.ray", HEAD + spheres)
    r = rt("-I", "-Q", "-s", scene, "-d", tmp_path / "o.png", "-z", 8, 6, **hook)
    assert r.returncode == 1, r.stderr
    assert needle in r.stderr
    assert not (tmp_path / "o.png").exists()
    r = run_rt("-I", "-Q", "-s", scene, "-d", tmp_path / "o.png", "-z", 8, 6)  # the real device has room
    assert r.returncode == 0, r.stderr


# ---- interrupted renders ----

def _env():
    env = dict(os.environ)
    env.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")
    return env


def _start_slow(tmp_path, dest, *extra, min_pct=0):
    """Starts the long render (INTERRUPT_ARGS); returns once a progress line shows at least
    min_pct percent done (a tile's sample passes report 0% until it is done)."""
    scene = write(tmp_path / "scene" / "slow.ray", SLOW)
    # warm the kernel cache so the render starts at once
    run_rt("-I", "-Q", "-s", scene, "-d", tmp_path / "scene" / "warm.pfm", "-z", 2, 2, *INTERRUPT_ARGS[3:])
    # SIGINT as an interactive shell leaves it: a background job (CI, `cmd &`) has it ignored, which rt keeps
    p = subprocess.Popen([str(RT), "-I", "-s", str(scene), "-d", str(dest), *map(str, INTERRUPT_ARGS), *extra],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env(),
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines = []
    for raw in p.stderr:  # not a tty: a progress line per 10%
        line = raw.decode(errors="replace")
        lines.append(line)
        m = re.search(r"(\d+)%", line) if "Mrays/s" in line else None
        if m and int(m.group(1)) >= min_pct:
            return p, lines
    p.wait()
    pytest.fail("rt ended before its first progress line: " + "".join(lines))


def _finish(p, lines, timeout=300):
    """Waits for rt to end (the timeout is a hang guard, not a bound asserted)."""
    _, rest = p.communicate(timeout=timeout)
    return p.returncode, "".join(lines) + rest.decode(errors="replace")


def _wait_delivered(p, sig):
    """Returns once `sig` is no longer pending for process p (its handler has
    run: /proc/PID/status lists pending signals as bit masks)."""
    bit = 1 << (sig - 1)
    while True:
        try:
            status = open(f"/proc/{p.pid}/status").read()
        except FileNotFoundError:
            return
        pending = [int(line.split()[1], 16) for line in status.splitlines() if line.startswith(("SigPnd", "ShdPnd"))]
        if p.poll() is not None or not any(m & bit for m in pending):
            return
        time.sleep(0.001)


def _png_is_valid(path, w, h):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, chunks = 8, b"", []
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        assert len(body) == n and zlib.crc32(kind + body) == struct.unpack(">I", data[pos + 8 + n:pos + 12 + n])[0]
        chunks.append(kind)
        if kind == b"IHDR":
            assert struct.unpack(">II", body[:8]) == (w, h)
        if kind == b"IDAT":
            idat += body
        pos += 12 + n
    assert chunks[0] == b"IHDR" and chunks[-1] == b"IEND"
    assert len(zlib.decompress(idat)) == h * (1 + 3 * w)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_writes_nothing_by_default(tmp_path, sig):
    out = tmp_path / "out"
    out.mkdir()
    p, lines = _start_slow(tmp_path, out / "o.png")
    p.send_signal(sig)
    code, err = _finish(p, lines)
    assert code == 1, err
    assert "interrupted: nothing written" in err
    assert "100%" not in err, "the launch in flight finishes, no more"
    assert files_in(out) == []


def test_interrupt_with_partial_writes_the_finished_tiles(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    p, lines = _start_slow(tmp_path, out / "o.pfm", "--partial", min_pct=1)
    p.send_signal(signal.SIGINT)
    code, err = _finish(p, lines)
    assert code == 1, err
    assert "(partial)" in err
    assert files_in(out) == ["o.pfm"]
    img = read_pfm(out / "o.pfm")
    assert img.shape == (H, W, 3)
    lit = img.reshape(-1, 3).max(axis=1) > 0  # every rendered pixel has ambient light
    # the launch order (kernels/render.cl): the finished tiles are the first launch indices
    total = W * H
    stride = lib.rt_launch_stride(W, H)
    order = launch_pixels(W, H, 0, lib.rt_launch_count(W, H, stride), stride)
    order = order[order >= 0]
    assert sorted(order.tolist()) == list(range(total)), "the launch order is a permutation of the pixels"
    lit = lit[order]
    done = int(np.argmin(lit)) if not lit.all() else lit.size
    assert 0 < done < lit.size, "a partial render has finished tiles and black ones"
    assert lit[:done].all() and not lit[done:].any(), "finished tiles first (launch order), the rest black"
    if done >= 4 * RT_RUN:  # four runs of the launch order or more: spread over the image, not one band
        rows = order[:done] // W
        assert rows.max() - rows.min() > H // 2, "a launch's pixels are spread over the whole image"


def test_interrupt_with_partial_png_is_a_valid_file(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    p, lines = _start_slow(tmp_path, out / "o.png", "--partial")
    p.send_signal(signal.SIGINT)
    code, err = _finish(p, lines)
    assert code == 1, err
    assert files_in(out) == ["o.png"]
    _png_is_valid(out / "o.png", W, H)


@pytest.mark.parametrize("partial", [False, True])
def test_second_interrupt_exits_at_once_without_temp_files(tmp_path, partial):
    out = tmp_path / "out"
    out.mkdir()
    dest = out / "o.png"
    if partial:  # an older image at the destination is replaced whole or kept, never damaged
        dest.write_bytes(b"old image")
    p, lines = _start_slow(tmp_path, dest, *(["--partial"] if partial else []))
    p.send_signal(signal.SIGINT)
    _wait_delivered(p, signal.SIGINT)  # two signals sent at once would merge into one
    p.send_signal(signal.SIGINT)
    code, err = _finish(p, lines)
    assert code == 1, err
    assert "100%" not in err
    names = files_in(out)
    assert not [n for n in names if n != "o.png"], names  # no temp files (".o.png.XXXXXX")
    if partial and dest.read_bytes() != b"old image":
        _png_is_valid(dest, W, H)
    elif not partial:
        assert names == []


def test_long_render_is_launched_in_many_tiles_with_progress(tmp_path):
    """A render of seconds goes in many launches, each followed by a progress
    update on a tty, and its tiles (all the samples of a run of pixels) are at
    most 2^16 pixels. How long launches take is timing, which tests do not
    assert: bench/launch_bench.py reports the longest launch against the
    0.25 s target."""
    import pty

    scene = write(tmp_path / "slow.ray", SLOW)
    run_rt("-I", "-Q", "-s", scene, "-d", tmp_path / "warm.pfm", "-z", 2, 2, *SLOW_ARGS[3:])
    master, slave = pty.openpty()
    p = subprocess.Popen([str(RT), "-I", "-s", str(scene), "-d", str(tmp_path / "o.pfm"), *map(str, SLOW_ARGS),
                          "--stats"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave, env=_env())
    os.close(slave)
    text = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:
            break
        if not chunk:
            break
        text += chunk
    os.close(master)
    assert p.wait(timeout=300) == 0, text[-2000:]
    out = text.decode(errors="replace")
    m = re.search(r"(\d+) launches, (\d+) tiles, longest launch [\d.]+ s \((\d+) pixel-samples\)", out)
    assert m, out[-2000:]
    launches, tiles, most = map(int, m.groups())
    assert launches >= 8 and 1 <= tiles <= launches, m.group(0)
    assert most <= 2 ** 16 * 16, m.group(0)  # -j 16: 16 samples a pixel
    assert out.count("Mrays/s") >= launches, "a progress update after every launch"


# ---- the fuzz regression corpus through rt ----

def test_fuzz_regressions_through_rt(tmp_path):
    """Every saved fuzz input (tests/fuzz/regressions/ray), as the main file beside
    the harness's fixtures: rt exits 0 (finite image) or 2 (an error message),
    never by a signal or a sanitizer report, and never hanging."""
    inputs = sorted((FUZZ / "regressions" / "ray").iterdir())
    assert inputs
    local = threading.local()  # one copy of the fixtures per worker thread

    def one(path):
        if not hasattr(local, "dir"):
            local.dir = tmp_path / f"w{threading.get_ident()}"
            shutil.copytree(FUZZ / "fixtures", local.dir)
        d = local.dir
        (d / "o.pfm").unlink(missing_ok=True)
        (d / "main.ray").write_bytes(path.read_bytes())
        # the timeout is a hang guard (an input that loops forever), not a time asserted: generous,
        # since an input with a new CSG loop bound compiles a kernel, minutes on a loaded machine
        try:
            r = rt("-I", "-Q", "-s", d / "main.ray", "-d", d / "o.pfm", "-z", 8, 6, "--kernel", "generic",
                   timeout=900)
        except subprocess.TimeoutExpired:
            return f"{path.name}: hung (no exit in 900 s)"
        problems = []
        if r.returncode not in (0, 2):
            problems.append(f"exit {r.returncode}")
        if "Sanitizer" in r.stderr or "runtime error" in r.stderr:
            problems.append("sanitizer report")
        if r.returncode == 2 and "error" not in r.stderr:
            problems.append("exit 2 without an error message")
        if r.returncode == 0 and not np.isfinite(read_pfm(d / "o.pfm")).all():
            problems.append("non-finite pixels")
        return f"{path.name}: {', '.join(problems)}: {r.stderr[-300:]}" if problems else None

    run_rt("-I", "-Q", "-s", SPHERE, "-d", tmp_path / "warm.pfm", "-z", 2, 2, "--kernel", "generic")
    with concurrent.futures.ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        bad = [b for b in pool.map(one, inputs) if b]
    assert not bad, "\n".join(bad)

"""Hostile inputs (issue 19): files that never end or never open (FIFOs,
/dev/zero, sparse files of gigabytes), a PNG bomb, a destination that names an
input or is a link, a scene that would exhaust memory, 100,000 chained macros,
odd numbers and bytes, sample counts below one, and signals ignored by whoever
started rt. Each case runs under a generous subprocess timeout, so a
regression fails instead of hanging CI; the tests assert outcomes (exit code,
message, files, pixels, memory), never durations."""
import os
import signal
import struct
import subprocess
import sys
import zlib

import numpy as np
import pytest

from rtutil import RT, ROOT, read_pfm, run_rt

FUZZ = ROOT / "tests" / "fuzz"
BOMB = FUZZ / "regressions" / "image" / "png-bomb-16384x16384-1bit.png"
LIMIT = 60  # seconds: far above any case here; reached only by a hang

HEAD = """#version HMCCS155FALL2002
#background 0.1 0.2 0.3
#ambient 0.2 0.2 0.2
#camera 0 0 10  0 0 -1  0 1 0  30
#light_point -- 1 1 1  3 4 10  1 0 0
"""
MATERIAL = "#material -n m -- 0.2 0.2 0.2  0.8 0.6 0.4  0 0 0  0 0 0  0 0 1\n"


def write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def rt(*args, timeout=LIMIT):
    return run_rt("-I", "-Q", *args, timeout=timeout, errors="replace")


def errors_of(stderr):
    return [l for l in stderr.splitlines() if ": error: " in l]


def files_in(d):
    return sorted(p.name for p in d.iterdir())


def chunk(kind, body):
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def png(w, h, depth, colour, raw):
    """A PNG of the given IHDR whose image data is `raw` (filter bytes included), deflated."""
    ihdr = struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", raw) + chunk(b"IEND", b"")


def png_bomb(side=16384):
    """side x side 1-bit grey, all black: 33.5 MB of rows deflated to about 32 KB,
    9.3 GB of memory if decoded as rt held maps before the texel budget."""
    row = b"\0" * (1 + side // 8)
    z = zlib.compressobj(9)
    data = b"".join(z.compress(row) for _ in range(side)) + z.flush()
    return png(side, side, 1, 0, data)


def small_png(w, h, rgb=(255, 0, 0)):
    row = b"\0" + bytes(rgb) * w
    return png(w, h, 8, 2, zlib.compress(row * h))


def bmp_24(w, h, bgr=(0, 0, 255)):
    stride = (3 * w + 3) // 4 * 4
    pixels = (bytes(bgr) * w + b"\0" * (stride - 3 * w)) * h
    header = struct.pack("<2sIHHI", b"BM", 54 + len(pixels), 0, 0, 54)
    info = struct.pack("<IiiHHIIiiII", 40, w, h, 1, 24, 0, len(pixels), 2835, 2835, 0, 0)
    return header + info + pixels


def textured(tmp_path, *maps, name="s.ray"):
    """A scene whose one sphere fills the middle of the image, with a texture map per path."""
    mats = "".join(f"#material -n t{i} -t {p} -- 0.2 0.2 0.2  1 1 1  0 0 0  0 0 0  0 0 1\n"
                   for i, p in enumerate(maps))
    shapes = "".join(f"#sphere -m t{i} -t -- {3 * i} 0 0 1.5\n" for i in range(len(maps)))
    return write(tmp_path / name, HEAD + mats + shapes)


def max_rss_of(*args):
    """Peak resident memory (bytes) of one rt run, measured alone in a fresh Python
    process (RUSAGE_CHILDREN there covers that rt only); and its CompletedProcess."""
    code = ("import resource, subprocess, sys\n"
            "r = subprocess.run(sys.argv[1:], capture_output=True, text=True, errors='replace')\n"
            "sys.stdout.write(str(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) + '\\n' + str(r.returncode))\n"
            "sys.stderr.write(r.stderr)\n")
    env = dict(os.environ, POCL_WORK_GROUP_SPECIALIZATION="0")
    p = subprocess.run([sys.executable, "-c", code, str(RT), "-I", "-Q", *map(str, args)], capture_output=True,
                       text=True, timeout=LIMIT, env=env, stdin=subprocess.DEVNULL)
    kb, rc = p.stdout.split()
    return int(kb) * 1024, int(rc), p.stderr


# ---- sample counts (extensions.md 8.4: N <= 1 means one sample) ----

@pytest.mark.parametrize("opt,scene_extra", [("-j", ""), ("-h", ""), ("-f", "#focal_blur 10 0.3\n")])
def test_sample_counts_below_one_are_one_sample(tmp_path, opt, scene_extra):
    scene = write(tmp_path / "s.ray", HEAD.replace("#light_point -- 1 1 1  3 4 10  1 0 0",
                                                   "#light_point -r 0.5 -- 1 1 1  3 4 10  1 0 0")
                  + scene_extra + MATERIAL + "#sphere -m m -- 0 0 0 2\n#sphere -m m -- 1 1 3 0.5\n")
    one = tmp_path / "one.pfm"
    assert rt("-s", scene, "-d", one, "-z", 8, 8, opt, 1).returncode == 0
    for n in ("-5", "0", "-2147483648", "-99999999999999999999"):
        out = tmp_path / f"n{n}.pfm"
        r = rt("-s", scene, "-d", out, "-z", 8, 8, opt, n)
        assert r.returncode == 0, r.stderr
        # one sample is the pixel centre (light centre, lens centre): bit-identical images
        assert np.array_equal(read_pfm(out), read_pfm(one)), n


def test_sample_counts_above_the_limit_stay_errors(tmp_path):
    for opt in ("-j", "-h", "-f"):
        r = rt("-s", tmp_path / "none.ray", "-d", tmp_path / "o.png", opt, 4097)
        assert r.returncode == 2 and "out of range" in r.stderr, r.stderr
        r = rt("-s", tmp_path / "none.ray", "-d", tmp_path / "o.png", opt, "-5x")
        assert r.returncode == 2 and "not an integer" in r.stderr, r.stderr


# ---- signals ignored at start stay ignored ----

@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_ignored_at_start_stays_ignored(tmp_path, sig):
    scene = write(tmp_path / "s.ray", HEAD.replace("#light_point --", "#light_point -r 0.5 --") + MATERIAL
                  + "#sphere -m m -- 0 0 -30 34\n#sphere -m m -- 1 0 2 0.5\n")
    args = ["-z", 160, 120, "-j", 16, "-h", 8]
    rt("-s", scene, "-d", tmp_path / "warm.pfm", "-z", 2, 2, *args[3:])  # the kernel cached: the render starts at once
    dest = tmp_path / "o.png"
    p = subprocess.Popen([str(RT), "-I", "-s", str(scene), "-d", str(dest), *map(str, args)],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         env=dict(os.environ, POCL_WORK_GROUP_SPECIALIZATION="0"),
                         preexec_fn=lambda: signal.signal(sig, signal.SIG_IGN))  # as nohup and `cmd &` do
    try:
        lines = []
        for raw in p.stderr:  # the first progress line: the render has begun and the handlers are set
            lines.append(raw.decode(errors="replace"))
            if "Mrays/s" in lines[-1]:
                break
        else:
            pytest.fail("no progress line: " + "".join(lines))
        # caught, the signal would end the render ("interrupted", exit 1); ignored, it is lost
        p.send_signal(sig)
        _, rest = p.communicate(timeout=LIMIT)
    finally:
        p.kill()
        p.wait()
    err = "".join(lines) + rest.decode(errors="replace")
    assert p.returncode == 0, err
    assert "interrupted" not in err
    assert dest.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ---- bytes and numbers that are not RAY text ----

@pytest.mark.parametrize("byte", [0x00, 0x01, 0x1b, 0x7f])
def test_control_byte_is_named(tmp_path, byte):
    scene = tmp_path / "s.ray"
    scene.write_bytes((HEAD + MATERIAL).encode() + b"#sphere -m m -- 0 0 " + bytes([byte]) + b"0 1\n")
    r = rt("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8)
    assert r.returncode == 2, r.stderr
    assert f"s.ray:7:21: error: unexpected byte 0x{byte:02x}" in errors_of(r.stderr)[0]
    assert files_in(tmp_path) == ["s.ray"]


@pytest.mark.parametrize("token,value", [("0x10", 0), ("0X1p4", 0), ("-0x3", -0.0)])
def test_hexadecimal_is_not_a_ray_number(tmp_path, token, value):
    """strtod reads 0x10 as 16; the format's numbers are decimal, so the prefix 0 is
    used with a warning (the rule of extensions.md 8.6 for a number followed by
    other characters) that says why, at the token's line and column."""
    scene = write(tmp_path / "s.ray", HEAD + MATERIAL + f"#sphere -m m -- {token} 0 0 1\n")
    out = tmp_path / "o.pfm"
    r = rt("-s", scene, "-d", out, "-z", 9, 9)
    assert r.returncode == 0, r.stderr
    assert f"s.ray:7:17: warning: number '{token}' read as {value:g} (hexadecimal is not a RAY number)" in r.stderr
    img = read_pfm(out)
    background = np.array([0.1, 0.2, 0.3], np.float32)
    # the sphere at x = 0 covers the centre pixel; read as 16 (or 1 for 0x1p4 / 16) it would be off-screen
    assert not np.allclose(img[4, 4], background)
    assert np.allclose(img[0, 0], background)


@pytest.mark.parametrize("token", ["inf", "-inf", "nan", "infinity", "+nan", "0x", "x10"])
def test_non_numbers_are_errors(tmp_path, token):
    scene = write(tmp_path / "s.ray", HEAD + MATERIAL + f"#sphere -m m -- 0 0 0 {token}\n")
    r = rt("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8)
    if token == "0x":  # the prefix 0: a zero radius, refused as such, after the prefix warning
        assert r.returncode == 2 and "read as 0" in r.stderr and "radius" in r.stderr, r.stderr
        return
    assert r.returncode == 2, r.stderr
    assert f"s.ray:7:23: error: expected a number, got '{token}'" in errors_of(r.stderr)[0]


# ---- files that never end, never open, or are far too large ----

def test_fifo_as_scene_fails_at_once(tmp_path):
    fifo = tmp_path / "scene.ray"
    os.mkfifo(fifo)
    r = rt("-s", fifo, "-d", tmp_path / "o.png", "-z", 8, 8)
    assert r.returncode == 2, r.stderr
    assert "cannot open scene file" in r.stderr and "a FIFO" in r.stderr
    assert files_in(tmp_path) == ["scene.ray"]


@pytest.mark.parametrize("kind", ["fifo", "/dev/zero", "dir"])
def test_unreadable_include_is_an_error(tmp_path, kind):
    if kind == "fifo":
        os.mkfifo(tmp_path / "inc.ray")
        target, why = "inc.ray", "a FIFO"
    elif kind == "dir":
        (tmp_path / "inc.ray").mkdir()
        target, why = "inc.ray", "a directory"
    else:
        target, why = kind, "a character device"
    scene = write(tmp_path / "s.ray", HEAD + MATERIAL + f"#rayfile_include -n i -f {target} --\n"
                  "#sphere -m m -- 0 0 0 1\n")
    r = rt("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8)
    assert r.returncode == 2, r.stderr
    err = errors_of(r.stderr)[0]
    assert "s.ray:7:26: error: cannot open included rayfile" in err and why in err, err
    assert not (tmp_path / "o.png").exists()


def test_dev_zero_as_scene_is_refused_without_reading(tmp_path):
    size, rc, err = max_rss_of("-s", "/dev/zero", "-d", tmp_path / "o.png", "-z", 8, 8)
    assert rc == 2, err
    assert "cannot open scene file '/dev/zero': a character device: only regular files are read" in err
    assert size < 256 << 20  # not a byte of /dev/zero held (1 GiB was read before)


@pytest.mark.parametrize("as_include", [False, True])
def test_scene_file_over_the_size_limit(tmp_path, as_include):
    big = tmp_path / "big.ray"
    with open(big, "wb") as f:  # sparse: no disk space used
        f.truncate((1 << 30) + 1)
    scene = big
    if as_include:
        scene = write(tmp_path / "s.ray", HEAD + MATERIAL + "#rayfile_include -n b -f big.ray --\n")
    size, rc, err = max_rss_of("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8)
    assert rc == 2, err
    assert "1073741825 bytes, over the limit of 1073741824 bytes (1 GiB) for a scene file" in err
    if as_include:
        assert "s.ray:7:26: error: cannot open included rayfile 'big.ray'" in err
    assert size < 256 << 20


@pytest.mark.parametrize("kind", ["fifo", "dir", "/dev/zero"])
def test_unreadable_texture_is_the_specs_warning(tmp_path, kind):
    """extensions.md: a map that cannot be read is a warning and does nothing."""
    path = {"fifo": "t.png", "dir": "t.png", "/dev/zero": "/dev/zero"}[kind]
    if kind == "fifo":
        os.mkfifo(tmp_path / "t.png")
    elif kind == "dir":
        (tmp_path / "t.png").mkdir()
    scene = textured(tmp_path, path)
    r = rt("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8)
    assert r.returncode == 0, r.stderr
    why = {"fifo": "a FIFO", "dir": "is a directory", "/dev/zero": "not a regular file"}[kind]
    assert f"s.ray:6:20: warning: cannot load texture '{path}' for material 't0'" in r.stderr
    assert why in r.stderr


def test_huge_sparse_texture_reads_only_what_the_format_needs(tmp_path):
    """A 4x4 BMP padded to 2 GiB (sparse): the header says where the pixels end, and
    only that much is read; the map works."""
    tex = tmp_path / "t.bmp"
    tex.write_bytes(bmp_24(4, 4, bgr=(0, 0, 255)))  # red
    with open(tex, "r+b") as f:
        f.truncate(2 << 30)
    zero = tmp_path / "z.png"
    with open(zero, "wb") as f:
        f.truncate(2 << 30)
    scene = textured(tmp_path, "t.bmp", "z.png")
    out = tmp_path / "o.pfm"
    size, rc, err = max_rss_of("-s", scene, "-d", out, "-z", 9, 9)
    assert rc == 0, err
    assert "t.bmp" not in err  # the padded BMP loads
    assert "cannot load texture 'z.png' for material 't1'" in err and "unknown image format" in err
    assert size < 512 << 20  # 2 GiB were read whole before
    centre = read_pfm(out)[4, 4]
    assert centre[0] > 2 * centre[1] and centre[0] > 2 * centre[2], centre  # the red texel, lit


# ---- the texel budget ----

def test_png_bomb_is_refused_from_its_header(tmp_path):
    (tmp_path / "bomb.png").write_bytes(png_bomb())
    scene = textured(tmp_path, "bomb.png")
    size, rc, err = max_rss_of("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8)
    assert rc == 0, err
    assert "s.ray:6:20: warning: cannot load texture 'bomb.png' for material 't0': " in err
    assert ("bomb.png: PNG image 16384x16384 has 268435456 texels, over the limit of 16777216 texels (a map's "
            "limit; --max-texels raises it)") in err
    assert size < 256 << 20  # 9.3 GB before


def test_the_bomb_is_in_the_fuzz_corpus():
    """The saved input of the image fuzz target is this bomb: 16384x16384 1-bit grey,
    within libFuzzer's -max_len of tests/fuzz/run.sh (65536)."""
    data = BOMB.read_bytes()
    assert len(data) <= 65536
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    assert struct.unpack(">IIBB", data[16:26]) == (16384, 16384, 1, 0)
    assert len(zlib.decompress(data[41:-16])) == 16384 * (1 + 16384 // 8)
    assert data == png_bomb()  # the generator above made it


def test_max_texels_raises_and_lowers_the_budget(tmp_path):
    (tmp_path / "a.png").write_bytes(small_png(64, 64))
    scene = textured(tmp_path, "a.png")
    r = rt("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8, "--max-texels", 4095)
    assert r.returncode == 0, r.stderr
    assert "64x64 has 4096 texels, over the limit of 4095 texels (a map's limit; --max-texels raises it)" in r.stderr
    r = rt("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8, "--max-texels", 4096)
    assert r.returncode == 0 and "a.png" not in r.stderr, r.stderr


def test_scene_texel_budget(tmp_path):
    for name in "abc":
        (tmp_path / f"{name}.png").write_bytes(small_png(64, 64))
    scene = textured(tmp_path, "a.png", "b.png", "c.png")
    r = rt("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8, "--max-scene-texels", 10000)
    assert r.returncode == 0, r.stderr
    warned = [l for l in r.stderr.splitlines() if "cannot load texture" in l]
    assert len(warned) == 1 and "'c.png'" in warned[0], r.stderr  # 4096 + 4096 fit, the third does not
    assert "over the limit of 1808 texels (what is left of the scene's limit; --max-scene-texels raises it)" \
        in warned[0]


def test_budget_options_are_checked_and_documented(tmp_path):
    for opt, bad in (("--max-texels", "0"), ("--max-texels", str((1 << 28) + 1)), ("--max-scene-texels", "x"),
                     ("--max-memory", "0"), ("--max-memory", "12Q"), ("--max-memory", "1K")):
        r = rt("-s", tmp_path / "s.ray", "-d", tmp_path / "o.png", opt, bad)
        assert r.returncode == 2 and opt in r.stderr, (opt, bad, r.stderr)
    usage = run_rt("--help").stdout
    for opt in ("--max-texels N", "--max-scene-texels N", "--max-memory SIZE"):
        assert opt in usage


# ---- the destination ----

def test_destination_naming_the_scene_is_refused(tmp_path):
    scene = write(tmp_path / "scene.png", HEAD + MATERIAL + "#sphere -m m -- 0 0 0 1\n")
    before = scene.read_bytes()
    sub = tmp_path / "sub"
    sub.mkdir()
    os.symlink("../scene.png", sub / "link.png")
    for dest in ("scene.png", "./scene.png", "sub/../scene.png", str(scene), "sub/link.png"):
        r = run_rt("-I", "-Q", "-s", "scene.png", "-d", dest, "-z", 8, 8, cwd=tmp_path, timeout=LIMIT)
        assert r.returncode == 2, (dest, r.stderr)
        assert f"rt: error: destination '{dest}' is 'scene.png', a file the scene reads" in r.stderr
        assert scene.read_bytes() == before
        assert files_in(tmp_path) == ["scene.png", "sub"] and files_in(sub) == ["link.png"]


def test_destination_naming_an_include_or_a_texture_is_refused(tmp_path):
    (tmp_path / "maps").mkdir()
    tex = tmp_path / "maps" / "t.bmp"
    tex.write_bytes(bmp_24(2, 2))
    inc = write(tmp_path / "parts" / "inc.ppm", "#version HMCCS155FALL2002\n" + MATERIAL)
    scene = write(tmp_path / "s.ray", HEAD + "#material -n t -t maps/t.bmp -- 0.2 0.2 0.2  1 1 1  0 0 0  0 0 0  0 0 1\n"
                  "#rayfile_include -n i -f parts/inc.ppm --\n#sphere -m t -t -- 0 0 0 1\n")
    os.symlink("maps/t.bmp", tmp_path / "alias.bmp")
    saved = {p: p.read_bytes() for p in (tex, inc, scene)}
    for dest in (tex, tmp_path / "maps" / ".." / "maps" / "t.bmp", tmp_path / "alias.bmp", inc,
                 tmp_path / "parts" / "." / "inc.ppm"):
        r = rt("-s", scene, "-d", dest, "-z", 8, 8)
        assert r.returncode == 2, (dest, r.stderr)
        assert "a file the scene reads: refusing to overwrite it" in r.stderr
        assert {p: p.read_bytes() for p in saved} == saved
    assert files_in(tmp_path) == ["alias.bmp", "maps", "parts", "s.ray"]
    assert files_in(tmp_path / "maps") == ["t.bmp"] and files_in(tmp_path / "parts") == ["inc.ppm"]
    r = rt("-s", scene, "-d", tmp_path / "maps" / "other.bmp", "-z", 8, 8)  # beside them is fine
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("chain", [1, 2])
def test_symlink_destination_is_written_through(tmp_path, chain):
    scene = write(tmp_path / "s.ray", HEAD + MATERIAL + "#sphere -m m -- 0 0 0 1\n")
    (tmp_path / "out").mkdir()
    target = tmp_path / "out" / "image.pfm"
    target.write_bytes(b"old")
    os.symlink("out/image.pfm", tmp_path / "l1.pfm")
    if chain == 2:
        os.symlink("l1.pfm", tmp_path / "l2.pfm")
    link = tmp_path / f"l{chain}.pfm"
    r = rt("-s", scene, "-d", link, "-z", 8, 8)
    assert r.returncode == 0, r.stderr
    assert link.is_symlink() and (tmp_path / "l1.pfm").is_symlink()
    assert os.readlink(tmp_path / "l1.pfm") == "out/image.pfm"
    assert read_pfm(target).shape == (8, 8, 3)
    assert files_in(tmp_path / "out") == ["image.pfm"]  # the temp file was beside the target, and is gone


def test_dangling_symlink_destination_creates_its_target(tmp_path):
    scene = write(tmp_path / "s.ray", HEAD + MATERIAL + "#sphere -m m -- 0 0 0 1\n")
    (tmp_path / "out").mkdir()
    os.symlink("out/new.pfm", tmp_path / "l.pfm")
    r = rt("-s", scene, "-d", tmp_path / "l.pfm", "-z", 8, 8)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "l.pfm").is_symlink()
    assert read_pfm(tmp_path / "out" / "new.pfm").shape == (8, 8, 3)


def test_symlink_loop_destination_is_a_write_error(tmp_path):
    scene = write(tmp_path / "s.ray", HEAD + MATERIAL + "#sphere -m m -- 0 0 0 1\n")
    os.symlink("b.png", tmp_path / "a.png")
    os.symlink("a.png", tmp_path / "b.png")
    r = rt("-s", scene, "-d", tmp_path / "a.png", "-z", 8, 8)
    assert r.returncode == 1, r.stderr
    assert "cannot write" in r.stderr and "symbolic links" in r.stderr
    assert files_in(tmp_path) == ["a.png", "b.png", "s.ray"]


# ---- memory ----

def test_memory_budget_stops_a_huge_scene_while_it_is_read(tmp_path):
    spheres = "".join(f"#sphere -m m -- {i % 100} {i // 100} 0 0.4\n" for i in range(60000))
    scene = write(tmp_path / "s.ray", HEAD + MATERIAL + spheres)
    size, rc, err = max_rss_of("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8, "--max-memory", "16M")
    assert rc == 2, err
    e = errors_of(err)[0]
    assert "error: the scene needs more memory than the budget of 16.0 MiB" in e and "--max-memory" in e, e
    line = int(e.split(":")[1])
    assert 7 < line < 7 + 60000  # stopped part way through the file, at the shape that passed the budget
    r = rt("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8, "--max-memory", "1G")
    assert r.returncode == 0, r.stderr


def test_memory_budget_counts_instancing_before_packing(tmp_path):
    """1000 spheres in a macro instanced 1000 times: a small file and model, a million
    primitives; the estimate after instancing is refused before they are made."""
    body = "".join(f"#sphere -m m -- {i % 10} {i // 10} 0 0.1\n" for i in range(1000))
    scene = write(tmp_path / "s.ray", HEAD + MATERIAL + "#macro_begin -n a --\n" + body + "#macro_end\n"
                  + "#macro_instance a\n" * 1000)
    size, rc, err = max_rss_of("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8, "--max-memory", "64M")
    assert rc == 2, err
    assert "(1000000 primitives after instancing; 0 MiB of it the image's buffers), over the memory budget of " \
           "64 MiB (--max-memory" in err
    assert size < 256 << 20


def test_memory_budget_counts_the_image(tmp_path):
    """A scene of one sphere and a large image: the render's buffers a pixel (options.h
    RT_PIXEL_*: 16 bytes; 16 + 84 + 94 with adaptive sampling) are in the estimate, checked
    before any of them is allocated, for the CLI and for a session whose size is changed."""
    scene = write(tmp_path / "s.ray", HEAD + MATERIAL + "#sphere -m m -- 0 0 0 1\n")
    out = tmp_path / "o.png"
    r = rt("-s", scene, "-d", out, "-z", 4096, 4096, "--max-memory", "200M")  # 4096^2 x 16 = 256 MiB
    assert r.returncode == 2 and "256 MiB of it the image's buffers" in r.stderr, r.stderr
    # 1024^2 x 194 = 194 MiB with adaptive sampling, 16 MiB without
    r = rt("-s", scene, "-d", out, "-z", 1024, 1024, "--target-error", "0.01", "--max-memory", "100M")
    assert r.returncode == 2 and "194 MiB of it the image's buffers" in r.stderr, r.stderr
    assert not out.exists()
    import rtcl
    with rtcl.Session(scene, "-z", "8", "8", "--max-memory", "100M") as s:
        with pytest.raises(ValueError, match="1024 x 1024 image"):
            s.set_options(size=(1024, 1024), target_error=0.01)
        s.set_options(size=(16, 16), target_error=0.01)  # a small image still fits
        assert s.render().image.shape == (16, 16, 3)


@pytest.mark.parametrize("accel", ["octree", "bbox"])
def test_peak_memory_of_a_batch_render_stays_lean(tmp_path, monkeypatch, accel):
    """The whole process's peak resident memory rendering 216,000 spheres (the benchmark
    generator's scene), less that of one sphere's render (the OpenCL runtime, the program
    and the image: the same in both), a sphere, with the slim leaf references a larger
    scene gets (this one's 48-byte references would take 27 MB, under the 32 MiB past
    which the session chooses slim ones; with them it measures 319 with the octree):
    measured 173 bytes with the octree and 158 with the bounding-box tree
    (bench/speed_report.md section 3). The bound, 250, leaves 15 MB for allocator and
    thread-count differences and fails on each saving it guards: scene buffers copied by
    OpenCL again (+130 with the octree), the shape tree kept through the build (+170),
    slim references not honoured (+117 with the octree)."""
    if os.environ.get("RT_BIN") or os.environ.get("RTCL_LIB"):
        pytest.skip("another rt (tests/sanitize.sh's ASan build): its peak is the sanitizer's shadow memory and quarantine")
    monkeypatch.setenv("RT_TEST_SLIM_REFS", "1")
    import importlib.util
    spec = importlib.util.spec_from_file_location("gen_scenes", ROOT / "bench" / "gen_scenes.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    n = 216000
    peaks = {}
    for count in (1, n):
        scene = tmp_path / f"s{count}.ray"
        gen.write("spheres", count, scene)
        size, rc, err = max_rss_of("-s", scene, "-d", tmp_path / "o.png", "-z", 32, 24, "--accel", accel)
        assert rc == 0, err
        peaks[count] = size
    per_sphere = (peaks[n] - peaks[1]) / n
    assert 120 < per_sphere < 250, per_sphere  # below 120: not the packed primitive and bounds, not measured


# ---- names ----

def test_100000_chained_macros_fail_with_the_nesting_error(tmp_path):
    lines = ["#macro_begin -n m0 --", "#sphere -m m -- 0 0 0 1", "#macro_end"]
    for i in range(1, 100000):
        lines += [f"#macro_begin -n m{i} --", f"#macro_instance m{i - 1}", "#macro_end"]
    scene = write(tmp_path / "s.ray", HEAD + MATERIAL + "\n".join(lines) + "\n#macro_instance m99999\n")
    r = rt("-s", scene, "-d", tmp_path / "o.png", "-z", 8, 8, timeout=120)  # minutes of CPU with a linear lookup
    assert r.returncode == 2, r.stderr
    assert "error: shapes nested more than 256 deep" in r.stderr

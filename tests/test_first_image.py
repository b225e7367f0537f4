"""The first image without a compiler (host/api/choice.c, host/cl/program.c): one generic
kernel program renders any scene, so a new feature set or -pf expression needs no build;
--kernel auto's cost model builds the specialised program only when the render is long
enough to repay it; the binary cache is bounded and survives damaged files.

Every image comparison here is exact (bit for bit): the generic and the specialised
programs run the same code on the same values (kernels/render.cl: no contraction, the
summation functions read from the same postfix programs), so there is no tolerance."""
import math
import os
import random
import re
import shutil

import numpy as np

from rtutil import read_pfm, run_rt

PROGRAM = re.compile(r"stats: kernel build (\S+) s \((\w+)\), program (.*), defines: (.*)")
KEY = re.compile(r"stats: kernel cache key (\w+)")


def _scene(tmp_path, expr):
    """Many features at once: a -pf pattern, a transform, a spot light, a soft light, CSG,
    reflection and transparency."""
    text = f"""#version HMCCS155FALL2005
#camera 0 1.5 9   0 -0.1 -1   0 1 0   25
#background 0.1 0.1 0.15
#ambient 0.2 0.2 0.2
#light_point -n key -r 0.3 -- 1 1 1   3 6 5   1 0 0
#light_spot -n spot -- 0.5 0.5 0.8   -3 5 3   0.5 -1 -0.5   1 0 0   25 0.5
#grad_begin -n g -- 0 0.9 0.8 0.6  1 0.2 0.1 0.05 #grad_end
#material -n pat -p -po 3 -pp 0.5 -pg g -pf {expr} -ps 1.3 -- 1 1 1  0.8 0.8 0.8  0.2 0.2 0.2  0 0 0  0.5 0 1
#material -n glass -- 0.05 0.05 0.05  0.2 0.3 0.3  0.5 0.5 0.5  0 0 0  0.9 0.6 1.4
#material -n red -- 0.2 0 0  0.8 0.1 0.1  0.3 0.3 0.3  0 0 0  0.5 0 1
#box -m red -- 0 -0.6 0   10 0.2 10
#sphere -m pat -t -- -1.2 0.5 0   0.9
#group_begin -- #translate 1.3 0.4 0.5 #rotate 30 0 1 0
#box -m glass -- 0 0 0   1 1 1
#group_end
#csg_begin -o difference --
#sphere -m red -- 0.3 0.4 -2   0.6
#sphere -m red -- 0.7 0.4 -2   0.6
#csg_end
#rayfile_end
"""
    path = tmp_path / "scene.ray"
    path.write_text(text)
    return path


def _render(path, out, *opts, env=None, timeout=300):
    r = run_rt("-I", "-Q", "-s", path, "-d", out, "--stats", *opts, extra_env=env, timeout=timeout)
    assert r.returncode == 0, r.stderr
    m = PROGRAM.search(r.stderr)
    assert m, r.stderr
    return read_pfm(out), m, r.stderr


# an option set no other test uses: soft shadows, jitter, fisheye, colour shadows, recursion 3
OPTS = ("-z", 40, 30, "-r", 3, "-j", 3, "-h", 3, "-e", 70, "-k", "--seed", 7)


def test_new_feature_set_renders_with_no_build(tmp_path):
    """A -pf expression and an option set that no cache has seen: --kernel auto renders with
    the cached generic program (no build), and the image is the specialised program's, bit
    for bit."""
    c = random.Random().uniform(2, 9)  # a fresh constant each run: code no cache can hold
    expr = f"abs(sin(x*{c:.6f}))^1.5+0.1*x"
    path = _scene(tmp_path, expr)
    cache, _ = _tmp_cache_with_generic(tmp_path)  # what an install leaves: the generic program only
    env = {"RT_CACHE_DIR": str(cache)}
    img, m, err = _render(path, tmp_path / "auto.pfm", *OPTS, env=env)
    assert m.group(2) == "cached" and m.group(3).startswith("generic (auto:"), m.group(0)
    assert "RT_PF" not in m.group(4)  # the expression is data, not code
    spec, ms, _ = _render(path, tmp_path / "spec.pfm", *OPTS, "--kernel", "specialised", env=env)
    assert ms.group(3).startswith("specialised")
    assert "RT_ACCEL_ANY" in m.group(4) and "RT_ACCEL_ANY" not in ms.group(4)  # every kind, or one
    assert img.std() > 0.01  # a real picture: the pattern, shadows and glass make it vary
    assert np.array_equal(img.view(np.uint32), spec.view(np.uint32))


def test_opaque_scene_colour_shadows_are_any_hit_in_both_programs(tmp_path):
    """-k in a scene where nothing lets light through: the specialised program compiles no
    colour shadows, and the generic program takes the same any-hit shadow queries (the frame's
    flag is off), so both test as many primitives, not a nearest-hit walk per shadow ray in
    one of them (fewer tests: a shadow query stops at its first blocker)."""
    path = tmp_path / "opaque.ray"
    path.write_text("""#version HMCCS155FALL2005
#camera 0 1.5 9   0 -0.1 -1   0 1 0   25
#background 0.1 0.1 0.15
#ambient 0.2 0.2 0.2
#light_point -- 1 1 1   3 6 5   1 0 0
#material -n red -- 0.2 0 0  0.8 0.1 0.1  0 0 0  0 0 0  0 0 1
#box -m red -- 0 -0.6 0   10 0.2 10
#sphere -m red -- -1 0.6 0   0.8
#sphere -m red -- 1 0.6 0.5   0.8
#sphere -m red -- 0 2.4 0.2   0.5
#rayfile_end
""")
    opts = ("-z", 48, 36, "-h", 1, "-k", "--accel", "none")
    tests = re.compile(r"primitive tests per ray (\S+) mean, (\d+) max")
    gen, mg, eg = _render(path, tmp_path / "g.pfm", *opts, "--kernel", "generic")
    spec, ms, es = _render(path, tmp_path / "s.pfm", *opts, "--kernel", "specialised")
    assert mg.group(3).startswith("generic") and "RT_COLOR_SHADOWS" not in ms.group(4), ms.group(0)
    assert np.array_equal(gen.view(np.uint32), spec.view(np.uint32))
    tg, ts = tests.search(eg).groups(), tests.search(es).groups()
    assert tg == ts, (tg, ts)
    # the shadow rays here do stop early: a nearest-hit walk would test all 4 for each one
    assert float(ts[0]) < 4, ts


def _tmp_cache_with_generic(tmp_path):
    """A cache folder holding just the generic float program (copied from the suite's cache),
    so auto mode finds the generic program and no specialised one."""
    (tmp_path / "probe").mkdir()
    probe = _scene(tmp_path / "probe", "x")
    # the first test of a cold cache compiles the generic program here: minutes on a loaded machine
    _, _, err = _render(probe, tmp_path / "probe" / "p.pfm", "-z", 4, 4, "--kernel", "generic", timeout=1800)
    key = KEY.search(err).group(1)
    src = os.environ.get("RT_CACHE_DIR") or os.path.join(os.environ.get("XDG_CACHE_HOME") or
                                                         os.path.expanduser("~/.cache"), "rt")
    cache = tmp_path / "cache"
    cache.mkdir()
    shutil.copy(os.path.join(src, key + ".bin"), cache / (key + ".bin"))
    return cache, key


def test_cost_model_long_render_specialises_short_stays_generic(tmp_path):
    """The model's decision, read from --stats (not from timing): with the build measured
    (RT_TEST_BUILD_SECONDS, the model's hook) at 1e9 s nothing is worth building; at 1e-6 s
    a render of several launches is, and the specialised program, built on a thread, takes
    over: the image is still the generic program's, bit for bit. The cache limit evicts the
    oldest entries when the new program is written, and keeps what was just used."""
    cache, key = _tmp_cache_with_generic(tmp_path)
    path = _scene(tmp_path, "x*x")
    opts = ("-z", 96, 72, "-j", 4, "-r", 2)
    env = {"RT_CACHE_DIR": str(cache), "RT_TEST_BUILD_SECONDS": "1e9"}
    gen, m, _ = _render(path, tmp_path / "g.pfm", *opts, env=env)
    assert m.group(3).startswith("generic (auto:") and "less than a 1e+09 s build" in m.group(3), m.group(0)
    assert "0 renders to come" in m.group(3)

    # old entries (2 MB each, old times) and a limit of the generic program's size and 1.5 MB
    # more (a specialised program of this scene is well under that): writing the new program
    # evicts every old one and keeps the generic one, used since
    for i in range(4):
        old = cache / f"{i:016x}.bin"
        old.write_bytes(b"\0" * 2_000_000)
        os.utime(old, (1_000_000 + i, 1_000_000 + i))
    limit_mb = ((cache / (key + ".bin")).stat().st_size + 1_500_000) / 2**20
    env.update(RT_TEST_BUILD_SECONDS="1e-6", RT_CACHE_LIMIT_MB=f"{limit_mb:.3f}")
    img, m, _ = _render(path, tmp_path / "a.pfm", *opts, env=env)
    assert m.group(3).startswith("generic, then specialised (auto:") and "1 renders to come" in m.group(3), m.group(0)
    assert np.array_equal(img.view(np.uint32), gen.view(np.uint32))
    left = sorted(p.name for p in cache.glob("*.bin"))
    assert key + ".bin" in left and len(left) == 2, left  # the generic one and the new one
    # now cached: auto picks it at once
    img2, m, _ = _render(path, tmp_path / "b.pfm", *opts, env=env)
    assert m.group(3) == "specialised (auto: cached)" and m.group(2) == "cached", m.group(0)
    assert np.array_equal(img2.view(np.uint32), gen.view(np.uint32))


def test_short_render_decides_generic_without_a_second_launch(tmp_path):
    """A render done in its first launches never reaches the model: generic, saying so."""
    path = _scene(tmp_path, "x")
    _, m, _ = _render(path, tmp_path / "s.pfm", "-z", 8, 8)
    assert m.group(3).startswith("generic (auto: the render ended"), m.group(0)


def test_damaged_cache_file_is_rebuilt_with_a_warning(tmp_path):
    """A cache file cut short, or overwritten with other bytes: a warning naming it, a rebuild
    (never handed to the driver), the same image, and a whole file again afterwards."""
    cache, key = _tmp_cache_with_generic(tmp_path)
    path = _scene(tmp_path, "x")
    env = {"RT_CACHE_DIR": str(cache)}
    good, _, _ = _render(path, tmp_path / "g.pfm", "-z", 16, 12, env=env)
    f = cache / (key + ".bin")
    whole = f.read_bytes()
    for damage in (whole[: len(whole) // 2], whole[:64] + bytes(len(whole) - 64), b"junk"):
        f.write_bytes(damage)
        img, m, err = _render(path, tmp_path / "d.pfm", "-z", 16, 12, env=env)
        assert f"rt: warning: kernel cache file {f} is damaged; rebuilding it" in err, err
        assert m.group(2) == "cold"
        assert np.array_equal(img.view(np.uint32), good.view(np.uint32))
        assert f.read_bytes() != damage and len(f.read_bytes()) > 1000
        _, m, err = _render(path, tmp_path / "d.pfm", "-z", 16, 12, env=env)
        assert m.group(2) == "cached" and "warning" not in err


def _bucket_scene(tmp_path, name, extra=""):
    """A small scene of spheres and triangles (one a mirror: recursion), a spot light."""
    path = tmp_path / name
    path.write_text(f"""#version HMCCS155FALL2005
#camera 0 1.5 9   0 -0.1 -1   0 1 0   25
#background 0.1 0.1 0.15
#ambient 0.2 0.2 0.2
#light_point -- 1 1 1   3 6 5   1 0 0
#light_spot -- 0.5 0.5 0.8   -3 5 3   0.5 -1 -0.5   1 0 0   25 0.5
#material -n red -- 0.2 0 0  0.8 0.1 0.1  0.3 0.3 0.3  0 0 0  0 0 1
#material -n mirror -- 0.05 0.05 0.05  0.2 0.2 0.2  0.8 0.8 0.8  0 0 0  0 0 1
#triangle -m red -- -5 -0.6 -5   5 -0.6 -5   5 -0.6 5
#triangle -m red -- -5 -0.6 -5   5 -0.6 5   -5 -0.6 5
#sphere -m mirror -- -1 0.5 0   0.9
#sphere -m red -- 1.2 0.4 0.6   0.7
{extra}#rayfile_end
""")
    return path


def test_cached_bucket_renders_a_small_scene_with_no_build(tmp_path):
    """A cache holding the generic program and a bucket (a prebuilt feature class, as
    rt --warm-cache leaves them): --kernel auto renders a scene the bucket holds with the
    bucket (no build, the smallest that holds it), the cost model still specialising where it
    pays, and the generic one where no bucket holds the scene (a cylinder with refraction: no
    class has both); the images are the specialised program's, bit for bit."""
    cache, _ = _tmp_cache_with_generic(tmp_path)
    src = os.environ.get("RT_CACHE_DIR") or os.path.join(os.environ.get("XDG_CACHE_HOME") or
                                                         os.path.expanduser("~/.cache"), "rt")
    path = _bucket_scene(tmp_path, "small.ray")
    opts = ("-z", 40, 30, "-r", 2, "-j", 2, "--accel", "none", "--seed", 3)
    # --kernel bucket picks the smallest class that holds the scene, from all of them
    # (built into the suite's cache once), and names it
    _, mb, err = _render(path, tmp_path / "b.pfm", *opts, "--kernel", "bucket", timeout=1800)
    assert mb.group(3) == "bucket opaque (--kernel bucket)", mb.group(0)
    assert "RT_GENERIC" not in mb.group(4) and "RT_HAS_BOX" not in mb.group(4), mb.group(4)
    key = KEY.search(err).group(1)
    shutil.copy(os.path.join(src, key + ".bin"), cache / (key + ".bin"))
    env = {"RT_CACHE_DIR": str(cache)}
    img, m, _ = _render(path, tmp_path / "auto.pfm", *opts, env=env)
    assert m.group(2) == "cached" and m.group(3).startswith("bucket opaque (auto: the smallest prebuilt"), m.group(0)
    assert m.group(4) == mb.group(4)
    # the cost model weighs a specialised build against the bucket (at its own gain): with the
    # build's time at 1e-6 s it pays, and the specialised program takes over from the bucket
    long = ("-z", 96, 72, "-r", 2, "-j", 4, "--accel", "none", "--seed", 3)
    blong, m, _ = _render(path, tmp_path / "long.pfm", *long, env=dict(env, RT_TEST_BUILD_SECONDS="1e-6"))
    assert m.group(3).startswith("bucket opaque, then specialised (auto: the smallest prebuilt"), m.group(0)
    assert "at 1.03x" in m.group(3), m.group(0)
    slong, m, _ = _render(path, tmp_path / "long2.pfm", *long, env=env)
    assert m.group(3) == "specialised (auto: cached)", m.group(0)
    assert np.array_equal(blong.view(np.uint32), slong.view(np.uint32))
    spec, ms, _ = _render(path, tmp_path / "spec.pfm", *opts, "--kernel", "specialised", env=env)
    gen, mg, _ = _render(path, tmp_path / "gen.pfm", *opts, "--kernel", "generic", env=env)
    assert ms.group(3).startswith("specialised") and mg.group(3).startswith("generic"), (ms.group(0), mg.group(0))
    assert img.std() > 0.01  # a real picture: shadows, the mirror, the spot light's cone
    assert np.array_equal(img.view(np.uint32), spec.view(np.uint32))
    assert np.array_equal(img.view(np.uint32), gen.view(np.uint32))

    # a scene outside every class: the generic program, with the bucket cached beside it
    glass_cyl = ("#material -n glass -- 0.05 0.05 0.05  0.2 0.3 0.3  0.5 0.5 0.5  0 0 0  0.9 0.6 1.4\n"
                 "#cylinder -m glass -- 0 -0.6 2   0.4 1\n")
    other = _bucket_scene(tmp_path, "other.ray", glass_cyl)
    _, mo, _ = _render(other, tmp_path / "o.pfm", *opts, "--kernel", "bucket", env=env)
    assert mo.group(3) == "generic (--kernel bucket: no bucket holds the scene)", mo.group(0)
    img, m, _ = _render(other, tmp_path / "oa.pfm", *opts, env=env)
    assert m.group(2) == "cached" and m.group(3).startswith("generic (auto:"), m.group(0)
    spec, _, _ = _render(other, tmp_path / "os.pfm", *opts, "--kernel", "specialised", env=env)
    assert np.array_equal(img.view(np.uint32), spec.view(np.uint32))


def test_a_build_the_driver_cache_served_is_not_taken_as_the_compile_cost(tmp_path):
    """The cost model prices a specialised build at this device's last build from source.
    A build PoCL's own cache served (the same program compiled before under another rt
    cache) takes a fraction of a second; recorded, it would make every later render
    specialise and wait for a real compile. So a build under RT_MIN_COMPILE_SECONDS (0.5 s)
    is not recorded. The second build below is served by PoCL's cache (the first filled
    it), typically in 0.05-0.2 s; where load makes it slower than 0.5 s, recording it is
    right and the test checks only that no value under 0.5 s was kept."""
    scene = tmp_path / "s.ray"
    scene.write_text("#version HMCCS155FALL2005\n#camera 0 0 5 0 0 -1 0 1 0 40\n#light_point -- 1 1 1 2 3 4 1 0 0\n"
                     "#material -n m -- 0.1 0.1 0.1 0.7 0.2 0.2 0.2 0.2 0.2 0 0 0 0.3 0 1\n"
                     "#sphere -m m -- 0 0 0 1\n#rayfile_end\n")
    for name in ("a", "b"):
        cache = tmp_path / name
        cache.mkdir()
        _, m, err = _render(scene, tmp_path / f"{name}.pfm", "-z", 8, 6, "--kernel", "specialised",
                            env={"RT_CACHE_DIR": str(cache)})
        assert m.group(2) == "cold", m.group(0)
        took = float(re.search(r"stats: kernel build (\S+) s", err).group(1))
        recorded = [float(v) for f in cache.glob("build-seconds-*.txt")
                    for v in re.findall(r"specialised (\S+)", f.read_text())]
        assert all(v < 0 or v >= 0.5 for v in recorded), recorded
        if took < 0.5:
            assert all(v < 0 for v in recorded), (took, recorded)


ESTIMATE = re.compile(r"(?:less|more) than a (\S+) s build \(est\.: (\S+) units of compile cost at (\S+) s, "
                      r"the median of (\d+) builds\)")


def test_a_specialised_build_is_priced_by_its_compile_cost(tmp_path):
    """The cost model prices a specialised build as its compile cost (host/cl/config.c
    rt_cl_config_weight: 1 for spheres alone, more for each feature's code, a hierarchy and
    packets) times the median seconds a unit took in the builds recorded on this device. So
    a build from source of one program records its seconds per unit, from which that same
    program is priced at what its build took, and a larger one (the many-feature scene with a
    bounding-box tree and packets) higher, in proportion; rt --warm-cache's buckets, small
    programs, no longer price the showcase's build at a bucket's."""
    sphere = tmp_path / "s.ray"
    sphere.write_text("#version HMCCS155FALL2005\n#camera 0 0 5 0 0 -1 0 1 0 40\n#light_point -- 1 1 1 2 3 4 1 0 0\n"
                      "#material -n m -- 0.1 0.1 0.1 0.7 0.2 0.2 0.2 0.2 0.2 0 0 0 0.3 0 1\n"
                      "#sphere -m m -- 0 0 0 1\n#rayfile_end\n")
    opts = ("-z", 96, 72, "-j", 4, "-r", 2)
    cache, _ = _tmp_cache_with_generic(tmp_path)
    # a build from source (PoCL's cache empty too): seconds, not a cache's fraction of one
    (tmp_path / "pocl").mkdir()
    _, m, err = _render(sphere, tmp_path / "sp.pfm", *opts, "--kernel", "specialised",
                        env={"RT_CACHE_DIR": str(cache), "POCL_CACHE_DIR": str(tmp_path / "pocl")}, timeout=600)
    assert m.group(2) == "cold", m.group(0)
    took = float(re.search(r"stats: kernel build (\S+) s", err).group(1))
    (record,) = cache.glob("build-seconds-*.txt")
    lines = record.read_text().splitlines()
    rates = [float(v) for v in lines[1].split()[1:]]
    assert lines[1].startswith("per-unit ") and len(rates) == 1, lines
    # the same program, now priced by auto (the cached specialised program moved aside so that
    # the generic one renders and the model runs): its weight times the rate is what it took
    key = KEY.search(err).group(1)
    (cache / f"{key}.bin").rename(tmp_path / "spec.bin")
    _, m, _ = _render(sphere, tmp_path / "a.pfm", *opts, env={"RT_CACHE_DIR": str(cache)})
    est = ESTIMATE.search(m.group(3))
    assert m.group(3).startswith("generic") and est, m.group(0)
    cost, weight, rate, n = float(est.group(1)), float(est.group(2)), float(est.group(3)), int(est.group(4))
    # --stats prints the rate to 3 significant digits (%.3g): within half a unit of the last
    half_unit = 0.5 * 10 ** (math.floor(math.log10(rates[0])) - 2)
    assert n == 1 and abs(rate - rates[0]) <= half_unit * 1.0001, (est.group(0), rates)
    # 3 significant digits in --stats, build seconds to the millisecond (the kernel's creation after)
    assert abs(cost - took) <= 0.01 * took + 0.01, (cost, took)
    assert 1 <= weight < 1.5, weight  # spheres, recursion and -j: near the unit

    # the median of the builds recorded (here written in: 2, 3 and 9 s a unit), times each
    # program's weight; the many-feature scene with a hierarchy weighs several times more
    record.write_text(lines[0] + "\nper-unit 2.0 9.0 3.0\n")
    many = _scene(tmp_path, "x")
    prices = {}
    for name, path, extra in (("sphere", sphere, ()), ("many", many, ("--accel", "bbox"))):
        _, m, _ = _render(path, tmp_path / f"{name}.pfm", *opts, *extra, env={"RT_CACHE_DIR": str(cache)})
        est = ESTIMATE.search(m.group(3))
        assert est and est.group(4) == "3" and float(est.group(3)) == 3.0, m.group(0)
        prices[name] = (float(est.group(1)), float(est.group(2)))
        assert abs(prices[name][0] - 3.0 * prices[name][1]) <= 0.01 * prices[name][0], m.group(0)
    assert prices["sphere"][1] == weight
    assert prices["many"][1] > 3 * prices["sphere"][1], prices

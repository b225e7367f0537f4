"""The rt command line end to end: help, usage errors, exit codes
(extensions.md 8.6), output formats and the no-half-written-file rule."""
import os

import numpy as np
import pytest

from rtutil import EXTERNAL, ROOT, read_pfm, run_rt

SPHERE = EXTERNAL / "hmc-rayFiles-2015" / "1.sphere.ray"
SPOT = EXTERNAL / "hmc-rayFiles-2015" / "12.spot.ray"


def test_help_exits_zero_and_lists_every_option():
    for flag in ("-H", "--help"):
        r = run_rt(flag)
        assert r.returncode == 0
        for opt in ("-s", "-d", "-z", "-r", "-c", "-j", "-h", "-f", "-e", "-b", "-k", "-Q", "--seed", "--device",
                    "--list-devices", "--stats", "--sampler", "--accel", "--kernel", "--precision", "--partial"):
            assert opt in r.stdout, opt


@pytest.mark.parametrize("args, needle", [
    (["-I", "-s", SPHERE], "requires -d"),
    (["-I", "-d", "x.png"], "requires -s"),
    (["-I", "-s", SPHERE, "-d", "x.png", "-z", "0", "10"], "out of range"),
    (["-I", "-s", SPHERE, "-d", "x.png", "-z", "20000", "10"], "out of range"),
    (["-I", "-s", SPHERE, "-d", "x.png", "-z", "100000", "100000"], "[1, 16384]"),
    (["-I", "-s", SPHERE, "-d", "x.png", "-r", "65"], "out of range"),
    (["-I", "-s", SPHERE, "-d", "x.png", "-r", "-1"], "out of range"),
    (["-I", "-s", SPHERE, "-d", "x.png", "-j", "5000"], "out of range"),
    (["-I", "-s", SPHERE, "-d", "x.png", "-e", "181"], "out of range"),
    (["-I", "-s", SPHERE, "-d", "x.png", "-c", "abc"], "not a finite number"),
    (["-I", "-s", SPHERE, "-d", "x.png", "-z", "10"], "needs a value"),
    (["-I", "-s", SPHERE, "-d", "x.png", "-source"], "unrecognized option"),
    (["-I", "-s", SPHERE, "-d", "x.png", "--accel", "kd"], "not one of"),
    (["-I", "-s", SPHERE, "-d", "x.jpg"], "unsupported image type"),
    (["-s", SPHERE, "-I", "-d", "x.png"], "must be the first option"),
])
def test_usage_errors_exit_2_and_write_nothing(tmp_path, args, needle):
    args = [str(a).replace("x.png", str(tmp_path / "x.png")).replace("x.jpg", str(tmp_path / "x.jpg"))
            for a in args]
    r = run_rt(*args)
    assert r.returncode == 2, r.stderr
    assert needle in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_interactive_mode_without_display_exits_2():
    r = run_rt("-s", SPHERE, unset=("DISPLAY", "WAYLAND_DISPLAY"), timeout=60)
    assert r.returncode == 2
    assert "display" in r.stderr.lower() or "interactive" in r.stderr


def test_missing_scene_file_exits_2(tmp_path):
    r = run_rt("-I", "-s", tmp_path / "nope.ray", "-d", tmp_path / "o.png")
    assert r.returncode == 2
    assert "nope.ray" in r.stderr
    assert not (tmp_path / "o.png").exists()


def test_scene_error_keeps_existing_destination(tmp_path):
    bad = tmp_path / "bad.ray"
    bad.write_text("#version HMCCS155FALL2002\n#camera 0 0 1 0 0 -1 0 1 0 30\n#sphere -m nothing -- 0 0 0 1\n")
    dest = tmp_path / "keep.png"
    dest.write_bytes(b"precious")
    r = run_rt("-I", "-s", bad, "-d", dest)
    assert r.returncode == 2
    assert "bad.ray:3:" in r.stderr and "nothing" in r.stderr
    assert dest.read_bytes() == b"precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.ray", "keep.png"]


def test_unwritable_destination_exits_1(tmp_path):
    r = run_rt("-I", "-Q", "-s", SPHERE, "-d", tmp_path / "missing-dir" / "o.png", "-z", 8, 8)
    assert r.returncode == 1
    assert "missing-dir" in r.stderr


def test_quiet_prints_nothing_on_success(tmp_path):
    r = run_rt("-I", "-Q", "-s", SPOT, "-d", tmp_path / "o.png", "-z", 16, 16)
    assert r.returncode == 0
    assert r.stderr == ""


def test_progress_and_option_block_without_quiet(tmp_path):
    r = run_rt("-I", "-s", SPOT, "-d", tmp_path / "o.png", "-z", 16, 16, "-r", 2)
    assert r.returncode == 0
    for label in ("source:", "destination:", "image size: 16 x 16", "recursive depth: 2", "contribution limit:"):
        assert label in r.stderr
    assert "100%" in r.stderr and "Mrays/s" in r.stderr and "eta" in r.stderr


def test_stats_report_rays_and_build(tmp_path):
    r = run_rt("-I", "-Q", "--stats", "-s", SPOT, "-d", tmp_path / "o.png", "-z", 16, 16)
    assert r.returncode == 0
    assert "rays cast" in r.stderr and "Mrays/s" in r.stderr and "kernel build" in r.stderr
    assert "(camera 256," in r.stderr


def test_all_formats_agree(tmp_path):
    """BMP, PPM, PNG hold round(clamp(E,0,1)*255) of the PFM's E (8.6)."""
    from PIL import Image

    paths = {ext: tmp_path / f"o.{ext}" for ext in ("bmp", "ppm", "png", "pfm")}
    for p in paths.values():
        r = run_rt("-I", "-Q", "-s", SPOT, "-d", p, "-z", 23, 17)
        assert r.returncode == 0, r.stderr
    e = read_pfm(paths["pfm"])
    assert e.shape == (17, 23, 3)
    want = np.floor(np.clip(e, 0, 1) * 255 + 0.5).astype(np.uint8)
    assert want.max() > 100  # the spot light's highlight is in the picture
    for ext in ("bmp", "ppm", "png"):
        got = np.asarray(Image.open(paths[ext]).convert("RGB"))
        assert np.array_equal(got, want), ext
    assert paths["ppm"].read_bytes().startswith(b"P3\n")
    assert paths["bmp"].read_bytes()[:2] == b"BM"


def test_list_devices():
    r = run_rt("--list-devices")
    assert r.returncode == 0
    assert "platform 0:" in r.stdout and "device 0:0:" in r.stdout


def test_bad_device_exits_1(tmp_path):
    r = run_rt("-I", "-Q", "-s", SPHERE, "-d", tmp_path / "o.png", "--device", "no-such-device")
    assert r.returncode == 1
    assert "no OpenCL device matches" in r.stderr
    assert not (tmp_path / "o.png").exists()

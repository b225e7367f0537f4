"""Malformed scenes through the rt binary: each exits 2, names the right
file and line, and writes no output file (the destination's directory stays
exactly as it was). The files and their expected line are in tests/data/errors;
the first line of each is `// expect-error LINE SUBSTRING`."""
import pathlib

import pytest

from rtutil import ROOT, run_rt

ERRORS = ROOT / "tests" / "data" / "errors"
CASES = sorted(p for p in ERRORS.glob("*.ray") if not p.name.endswith(".inc.ray"))


def _expect(path):
    first = path.read_text(errors="replace").splitlines()[0]
    tag, line, text = first.split(None, 3)[1:] if first.startswith("//") else (None, None, None)
    assert tag == "expect-error", path
    return int(line), text


def test_at_least_25_cases():
    assert len(CASES) >= 25


@pytest.mark.parametrize("scene", CASES, ids=lambda p: p.stem)
def test_bad_scene_exits_2_with_line_and_no_output(tmp_path, scene):
    line, text = _expect(scene)
    dest = tmp_path / "out.png"
    r = run_rt("-I", "-Q", "-s", scene, "-d", dest, "-z", 8, 8, timeout=60)
    assert r.returncode == 2, r.stderr
    errors = [l for l in r.stderr.splitlines() if ": error: " in l]
    assert errors, r.stderr
    assert f"{scene.name}:{line}:" in errors[0], errors[0]
    assert text in errors[0]
    assert list(tmp_path.iterdir()) == []

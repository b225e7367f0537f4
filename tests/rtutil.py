"""Helpers for tests that run the rt binary."""
import os
import pathlib
import re
import subprocess

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
RT = pathlib.Path(os.environ["RT_BIN"]) if os.environ.get("RT_BIN") else ROOT / "build" / "rt"  # RT_BIN: tests/sanitize.sh
EXTERNAL = ROOT.parent / "shared" / "external-scenes"


RT_RUN = int(re.search(r"#define RT_RUN (\d+)", (ROOT / "kernels" / "layout.h").read_text()).group(1))


def run_rt(*args, timeout=300, unset=(), extra_env=None, **kw):
    """Runs rt with the given arguments (environment variables in `unset` removed, those
    of `extra_env` added); returns CompletedProcess (text)."""
    env = dict(os.environ)
    env.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")
    for name in unset:
        env.pop(name, None)
    env.update(extra_env or {})
    return subprocess.run([str(RT), *map(str, args)], capture_output=True, text=True, timeout=timeout, env=env,
                          stdin=subprocess.DEVNULL, **kw)


def read_pfm(path):
    """PFM (little-endian, scale < 0, rows bottom-up) -> (H, W, 3) float32, row 0 on top."""
    with open(path, "rb") as f:
        assert f.readline().strip() == b"PF"
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        assert scale < 0
        data = np.frombuffer(f.read(), "<f4")
    return data.reshape(h, w, 3)[::-1].copy()


WARN_RE = re.compile(r"^(?P<file>.*?):(?P<line>\d+)(?::(?P<col>\d+))?: warning: (?P<text>.*)$")


def warnings_of(stderr):
    """Warnings printed by rt as (file-or-None, line, text), in order."""
    out = []
    for ln in stderr.splitlines():
        if ln.startswith("rt: warning: "):
            out.append((None, 0, ln[len("rt: warning: "):]))
            continue
        m = WARN_RE.match(ln)
        if m:
            out.append((m["file"], int(m["line"]), m["text"]))
    return out

"""The benchmark scenes of bench/REPORT.md (issue 8) and their render settings.

Each entry: (name, path relative to the repository root, rt options). The external scenes
are read where they are (../shared/external-scenes), never copied or changed. The settings
are what rt and POV-Ray are both given (bench/pov_bench.py): resolution, recursion depth
(-r; POV-Ray's max_trace_level is -r + 1), hard shadows (-h 1).
"""
import os
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXTERNAL = ROOT.parent / "shared" / "external-scenes"

SIZE = ("-z", "480", "360")

SCENES = [
    ("showcase", ROOT / "scenes" / "showcase.ray", SIZE + ("-r", "4")),
    ("glass", ROOT / "scenes" / "glass.ray", SIZE + ("-r", "5")),
    ("primitives", ROOT / "scenes" / "primitives.ray", SIZE + ("-r", "2")),
    ("lights", ROOT / "scenes" / "lights.ray", SIZE + ("-r", "2")),
    ("snowman", EXTERNAL / "hmc-rayFiles-2015" / "snowman.ray", SIZE + ("-r", "2")),
    ("9.refract", EXTERNAL / "hmc-rayFiles-2015" / "9.refract.ray", SIZE + ("-r", "5")),
    ("06.transform_refraction", EXTERNAL / "hmc-Tests2-2016" / "06.test_transform_refraction.ray",
     SIZE + ("-r", "5")),
]


def rt_binary():
    return pathlib.Path(os.environ.get("RT_BIN", ROOT / "build" / "rt"))


def available():
    return [(n, p, o) for n, p, o in SCENES if p.exists()]

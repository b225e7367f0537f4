"""rtcl.tradeoff on a tiny noisy scene: the CSV holds the swept points, the Pareto front is
non-dominated, the error falls with samples, and the two questions are answered."""
import csv
import json
import math

import pytest

from rtcl import tradeoff

# a floor, a sphere and a large point light (radius 0.8): soft shadows, so jitter and
# shadow-ray counts both change the noise
SCENE = """#version HMCCS155FALL2002
#camera 0 -6 3   0 6 -3   0 0 1   25
#background 0.2 0.3 0.4
#ambient 0.1 0.1 0.1
#light_point -r 0.8 -- 1 1 1   -2 -2 4   1 0 0
#material -n floor -- 0.2 0.2 0.2  0.8 0.8 0.8  0 0 0  0 0 0  0 0 1
#material -n ball -- 0.3 0.1 0.1  0.8 0.2 0.2  0.3 0.3 0.3  0 0 0  0.5 0 1
#triangle -m floor -- -5 -5 0   5 -5 0   5 5 0
#triangle -m floor -- -5 -5 0   5 5 0   -5 5 0
#sphere -m ball -- 0 0 1   1
"""


@pytest.fixture(scope="module")
def sweep_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("tradeoff")
    scene = d / "soft.ray"
    scene.write_text(SCENE)
    out = d / "out"
    rc = tradeoff.main([str(scene), "--base", "-z 40 30", "--sweep", "j=1,4,16", "--sweep", "h=1,4",
                        "--repeats", "2", "--ref-j", "64", "--ref-budget", "20", "--out", str(out),
                        "--max-error", "0.05", "--max-time", "1.0", "--quiet"])
    assert rc == 0
    return out


def test_csv_has_the_swept_points(sweep_run):
    with open(sweep_run / "soft.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert sorted((int(r["j"]), int(r["h"])) for r in rows) == [(j, h) for j in (1, 4, 16) for h in (1, 4)]
    for r in rows:
        assert float(r["time"]) > 0 and float(r["rmse"]) > 0
        assert 0 <= float(r["flip"]) <= 1
        assert int(r["nonfinite"]) == 0 and int(r["inf"]) == 0
        assert f"-j {r['j']}" in r["options"] and f"-h {r['h']}" in r["options"]
    assert (sweep_run / "soft.png").stat().st_size > 10_000
    info = json.loads((sweep_run / "soft.json").read_text())
    assert "--precision double" in info["reference"]["options"]
    assert info["reference"]["sigma_ref"] > 0


def test_pareto_front_is_non_dominated(sweep_run):
    pts = tradeoff.read_csv(sweep_run / "soft.csv")
    front = [p for p in pts if p["pareto"]]
    assert front
    for p in front:  # no point is at least as good in both and better in one
        assert not any(q["time"] <= p["time"] and q["rmse"] <= p["rmse"] and
                       (q["time"] < p["time"] or q["rmse"] < p["rmse"]) for q in pts)
    for p in pts:  # every other point is dominated by a front point
        if not p["pareto"]:
            assert any(q["time"] <= p["time"] and q["rmse"] <= p["rmse"] for q in front)
    assert min(pts, key=lambda p: p["time"])["pareto"]  # the fastest is always on the front
    assert min(pts, key=lambda p: p["rmse"])["pareto"]  # and so is the most accurate


def test_error_decreases_with_samples(sweep_run):
    pts = {(int(p["j"]), int(p["h"])): p for p in tradeoff.read_csv(sweep_run / "soft.csv")}
    for h in (1, 4):
        e = [pts[(j, h)]["rmse"] for j in (1, 4, 16)]
        # 4x the samples: the noise part falls by 2x; a margin of 10% keeps the test far from noise
        assert e[0] > 1.1 * e[1] > 1.1 * 1.1 * e[2], e
    # soft shadows need shadow rays: 16 camera x 4 shadow samples beat 16 x 1 (hard edge)
    assert pts[(16, 4)]["rmse"] < pts[(16, 1)]["rmse"]


def test_answers(sweep_run):
    pts = tradeoff.read_csv(sweep_run / "soft.csv")
    info = json.loads((sweep_run / "soft.json").read_text())
    a = info["answers"]
    fast = tradeoff.fastest_below(pts, 0.05)
    if fast is None:
        assert a["max_error"]["point"] is None
    else:
        assert a["max_error"]["point"]["label"] == fast["label"] and fast["rmse"] <= 0.05
        assert all(p["time"] >= fast["time"] for p in pts if p["rmse"] <= 0.05)
    best = tradeoff.best_within(pts, 1.0)
    assert best is not None and a["max_time"]["point"]["label"] == best["label"]
    assert all(p["rmse"] >= best["rmse"] for p in pts if p["time"] <= 1.0)


def test_helpers():
    assert tradeoff.parse_sweep(["jitter=1,4", "precision=float,double"]) == \
        {"j": [1, 4], "precision": ["float", "double"]}
    g = tradeoff.grid({"j": [1, 4], "h": [1, 2, 3]})
    assert len(g) == 6
    assert len(tradeoff.grid({"j": [1, 4], "h": [1, 2, 3]}, axes=True)) == 4
    pts = [{"time": 1, "rmse": 3}, {"time": 2, "rmse": 1}, {"time": 3, "rmse": 2}, {"time": 1, "rmse": 3}]
    assert tradeoff.pareto(pts) == [0, 3, 1] or tradeoff.pareto(pts) == [3, 0, 1]
    assert tradeoff.label_of({"j": 4, "precision": "double", "kernel": "generic"}) == "j4 dbl gen"
    assert tradeoff.label_of({"j": 4, "r": 2}, base={"j": 4, "r": 4}) == "r2"  # --axes: what differs
    assert tradeoff.label_of({"j": 4}, base={"j": 4}) == "base"
    import numpy as np

    ref = np.full((8, 8, 3), 0.5, np.float32)
    img = ref.copy()
    img[3, 3] = 0  # one isolated black pixel in a lit area
    img[0, 0] = math.nan
    e = tradeoff.errors(img, ref, with_flip=False)
    # the NaN pixel is written black (8-bit) in a lit area too: two speckles
    assert e["speckles"] == 2 and e["nonfinite"] == 1

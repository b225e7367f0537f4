"""rtcl.tradeoff: speed against accuracy over a grid of rt settings.

    python -m rtcl.tradeoff SCENE [--sweep KEY=V1,V2,...]... [--base "-z 160 120 -r 2"]
                            [--out DIR] [--name NAME] [--repeats 3] [--axes]
                            [--metric rmse|flip|max] [--max-error E] [--max-time T]
                            [--scheduler ADDR | --workers N]

Every point of the grid (the product of the --sweep lists; with --axes one key
at a time around the first value of each) is rendered and compared with a
converged reference. Sweep keys (rt's own options):

    j (jitter rays)  h (shadow rays)  f (focal-blur rays)  c (contribution limit)
    r (recursion depth)  sampler (random|stratified)  precision (float|double)
    kernel (specialised|generic)  accel (none|bbox|octree)
    octree-depth  octree-leaf  light-radius  seed

Per point: time = median over --repeats of librt's render seconds (the kernel
launches only; warm binary cache: the kernel build is reported apart), and
the error against the reference:

    rmse     RMS over pixels and channels of linear radiance (what a PFM holds)
    flip     mean FLIP (flip-evaluator, LDR) of the 8-bit images rt writes
    max      largest absolute difference of linear radiance
    nonfinite, inf   pixels with a NaN/Inf channel; pixels clamped to the fixed-point
                     limit (the kernel maps a NaN sample to 0 and clamps Inf: kernels/render.cl)
    speckles black pixels (8-bit 0 in all channels) where the reference is visibly
             lit and at least 6 of the 8 neighbours are not black: acne, holes and
             NaN samples (which the kernel turns into black)

Reference: double precision, the specialised kernel, the stratified sampler,
no contribution limit, the largest recursion depth, shadow and blur rays of
the sweep (h and f are models: -h 1 is a hard shadow, -h >= 2 samples the
light's disk, so the reference takes the largest h swept), and a large jitter
count J. J is chosen by measurement: two references with different seeds A and
B are rendered; the noise of one is rms(A - B)/sqrt(2), the reference is
(A + B)/2, whose noise is sigma_ref = rms(A - B)/2. An error measured against
it is sqrt(e^2 + sigma_ref^2) for a true error e, so with sigma_ref <=
--ref-frac (0.2) x the smallest error measured, no error is overstated by more
than 2%. J starts at --ref-j (default max(64, 4 x the largest j swept)) and is
multiplied by 4 until that holds or a reference would take longer than
--ref-budget seconds; sigma_ref and the ratio are written out either way.

Outputs in --out (default out/tradeoff): NAME.csv (one row per point),
NAME.png (error against time, log-log, every point labelled, the Pareto front
-- the points no other point beats in both time and error -- joined and
ringed), NAME.json (reference, answers). --max-error E prints the fastest
settings whose error is at most E; --max-time T the lowest error within T
seconds (both on --metric, default rmse).

With --scheduler ADDR (a dask scheduler) or --workers N (a LocalCluster) the
points are rendered through rtcl.farm.map_renders, one task per point (times
are then the workers' render seconds, under whatever load the cluster has).
"""
import argparse
import csv
import itertools
import json
import math
import os
import pathlib
import shlex
import statistics
import sys
import time

import numpy as np

from . import to_8bit
from .session import Session

KEYS = {
    "j": ("-j", int), "h": ("-h", int), "f": ("-f", int), "c": ("-c", float), "r": ("-r", int),
    "sampler": ("--sampler", str), "precision": ("--precision", str), "kernel": ("--kernel", str),
    "accel": ("--accel", str), "octree-depth": ("--octree-depth", int), "octree-leaf": ("--octree-leaf", int),
    "light-radius": ("--light-radius", float), "seed": ("--seed", int),
    "target-error": ("--target-error", float),
}
ALIASES = {"jitter": "j", "shadow": "h", "shadow-rays": "h", "blur": "f", "blur-rays": "f", "contribution": "c",
           "depth": "r", "te": "target-error"}
SHORT = {"precision": {"float": "flt", "double": "dbl"}, "kernel": {"specialised": "spec", "generic": "gen"},
         "sampler": {"random": "rnd", "stratified": "strat"}}
LABEL_KEY = {"target-error": "te", "octree-depth": "od", "octree-leaf": "ol", "light-radius": "lr", "sampler": "",
             "precision": "",
             "kernel": "", "accel": ""}
METRICS = ("rmse", "flip", "max")
# kernels/render.cl clamps a sample to 2^(62-bits)/S >= 2^20 (renderer.fix_limit): a pixel mean
# this large is no radiance a scene makes but samples at the clamp (an Inf; up to ~64 samples a pixel)
FIX_LIMIT = 2.0 ** 19
REF_SEEDS = (1001, 1002)


# ---------------------------------------------------------------------------
# settings


def parse_sweep(items):
    """["j=1,4,16", "precision=float,double"] -> {"j": [1, 4, 16], "precision": [...]} (order kept).
    Raises ValueError for a malformed item, an unknown key or a bad value."""
    sweep = {}
    for it in items:
        if "=" not in it:
            raise ValueError(f"tradeoff: --sweep wants KEY=V1,V2,... (got {it!r})")
        k, vs = it.split("=", 1)
        k = ALIASES.get(k.strip().lstrip("-"), k.strip().lstrip("-"))
        if k not in KEYS:
            raise ValueError(f"tradeoff: unknown sweep key {k!r} (keys: {', '.join(KEYS)})")
        conv = KEYS[k][1]
        try:
            sweep[k] = [conv(v) for v in vs.split(",") if v != ""]
        except ValueError as e:
            raise ValueError(f"tradeoff: bad value in {it!r}: {e}") from e
    return sweep


def grid(sweep, axes=False):
    """The points: dicts key -> value. Product of the lists, or (axes) one key at a time."""
    keys = list(sweep)
    if not keys:
        return [{}]
    if not axes:
        return [dict(zip(keys, vals)) for vals in itertools.product(*(sweep[k] for k in keys))]
    base = {k: sweep[k][0] for k in keys}
    pts = [dict(base)]
    for k in keys:
        for v in sweep[k][1:]:
            p = dict(base)
            p[k] = v
            pts.append(p)
    return pts


def options_of(point):
    out = []
    for k, v in point.items():
        out += [KEYS[k][0], str(v)]
    return out


def label_of(point, base=None):
    """A short label: every value (j4 h16 dbl ...), or with `base` (the --axes centre) only the
    values that differ from it ("base" for the centre itself)."""
    if base is not None:
        diff = {k: v for k, v in point.items() if base.get(k) != v}
        return label_of(diff) if diff else "base"
    parts = []
    for k, v in point.items():
        if k in SHORT:
            parts.append(SHORT[k].get(v, str(v)))
        else:
            pre = LABEL_KEY.get(k, k)
            parts.append(f"{pre}{v:g}" if isinstance(v, float) else f"{pre}{v}")
    return " ".join(parts) or "base"


def base_value(base_opts, flag, conv, default):
    """Last value of `flag` in the base options (rt's own), else default."""
    val = default
    for i, a in enumerate(base_opts):
        if a == flag and i + 1 < len(base_opts):
            val = conv(base_opts[i + 1])
    return val


def strip_flags(opts, flags):
    """opts without the given flags and their values (flags all take one value here)."""
    out, i = [], 0
    while i < len(opts):
        if opts[i] in flags:
            i += 2
            continue
        out.append(opts[i])
        i += 1
    return out


# ---------------------------------------------------------------------------
# error metrics


def luminance(img):
    return img[..., 0] * 0.2126 + img[..., 1] * 0.7152 + img[..., 2] * 0.0722


def speckles(test8, ref):
    """Isolated black pixels: 8-bit 0 in every channel, reference luminance >= 8/255 there,
    and at least 6 of the 8 neighbours not black (an edge of a real dark region is not one)."""
    black = np.all(test8 == 0, axis=-1)
    lit = luminance(np.nan_to_num(ref, nan=0.0)) >= 8.0 / 255
    cand = black & lit
    if not cand.any():
        return 0
    pad = np.pad(~black, 1, constant_values=True)
    h, w = black.shape
    nb = sum(pad[1 + dy:1 + dy + h, 1 + dx:1 + dx + w].astype(int)
             for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx)
    return int(np.count_nonzero(cand & (nb >= 6)))


def flip_of(test, ref):
    """Mean FLIP of the 8-bit images (as rt writes them; shown as sRGB, flip's LDR mode)."""
    import flip_evaluator

    r8 = to_8bit(ref).astype(np.float32) / 255
    t8 = to_8bit(test).astype(np.float32) / 255
    _, mean, _ = flip_evaluator.evaluate(r8, t8, "LDR", applyMagma=False)
    return float(mean)


def errors(test, ref, with_flip=True):
    """Error figures of a float image against the reference (both (H, W, 3) linear radiance)."""
    test = np.asarray(test, np.float32)
    ref = np.asarray(ref, np.float64)
    finite = np.isfinite(test)
    nonfinite = int(np.count_nonzero(~np.all(finite, axis=-1)))
    clamped = int(np.count_nonzero(np.any(np.abs(np.nan_to_num(test)) >= FIX_LIMIT, axis=-1)))
    t = np.nan_to_num(test.astype(np.float64), nan=0.0, posinf=FIX_LIMIT, neginf=-FIX_LIMIT)
    d = t - ref
    out = {
        "rmse": float(np.sqrt(np.mean(d * d))),
        "max": float(np.max(np.abs(d))) if d.size else 0.0,
        "nonfinite": nonfinite,
        "inf": clamped,
        "speckles": speckles(to_8bit(test), ref),
    }
    out["flip"] = flip_of(test, ref) if with_flip else float("nan")
    return out


def pareto(points, xkey="time", ykey="rmse"):
    """Indices of the non-dominated points (no other point is at least as good in both and better
    in one), sorted by x."""
    idx = [i for i, p in enumerate(points) if math.isfinite(p[xkey]) and math.isfinite(p[ykey])]
    front = []
    for i in idx:
        pi = points[i]
        dominated = any(
            points[j][xkey] <= pi[xkey] and points[j][ykey] <= pi[ykey]
            and (points[j][xkey] < pi[xkey] or points[j][ykey] < pi[ykey])
            for j in idx if j != i)
        if not dominated:
            front.append(i)
    return sorted(front, key=lambda i: (points[i][xkey], points[i][ykey]))


def fastest_below(points, max_error, metric="rmse"):
    ok = [p for p in points if p[metric] <= max_error]
    return min(ok, key=lambda p: (p["time"], p[metric])) if ok else None


def best_within(points, max_time, metric="rmse"):
    ok = [p for p in points if p["time"] <= max_time]
    return min(ok, key=lambda p: (p[metric], p["time"])) if ok else None


# ---------------------------------------------------------------------------
# rendering


class LocalRenderer:
    """Renders through librt's own OpenCL path (Session.render_native), one Session per point,
    kept for the repeats (warm binary cache, kernel built once)."""

    def __init__(self, scene):
        self.scene = str(scene)
        self.sessions = {}

    def render(self, options):
        key = tuple(options)
        s = self.sessions.get(key)
        if s is None:
            s = self.sessions[key] = Session(self.scene, *options)
        img, st = s.render_native()
        return img, {"render_seconds": st.render_seconds, "build_seconds": st.build_seconds,
                     "build_cached": bool(st.build_cached), "rays": st.rays, "camera_rays": st.camera_rays,
                     "loop_limits": st.loop_limits, "stack_overflows": st.stack_overflows}

    def render_many(self, option_lists):
        return [self.render(o) for o in option_lists]

    def forget(self, options):
        s = self.sessions.pop(tuple(options), None)
        if s is not None:
            s.close()

    def close(self):
        for s in self.sessions.values():
            s.close()
        self.sessions.clear()


class FarmRenderer:
    """Renders through rtcl.farm.map_renders: one task per point (needs dask.distributed)."""

    def __init__(self, scene, client):
        self.scene = str(scene)
        self.client = client

    def render_many(self, option_lists):
        from . import farm

        res = farm.map_renders(self.client, [(self.scene, list(o)) for o in option_lists], return_info=True)
        out = []
        for img, info in res:
            out.append((img, {"render_seconds": float(info.get("render_seconds", float("nan"))),
                              "build_seconds": float(info.get("build_seconds", float("nan"))),
                              "build_cached": info.get("build_seconds", 1) == 0, "rays": float("nan"),
                              "camera_rays": float("nan"), "loop_limits": float("nan"),
                              "stack_overflows": float("nan"), "host": info.get("host")}))
        return out

    def render(self, options):
        return self.render_many([options])[0]

    def forget(self, options):
        pass

    def close(self):
        pass


# ---------------------------------------------------------------------------
# the reference


def reference_options(base_opts, sweep, points, jitter):
    """Options of the reference render for a jitter count (see the module doc)."""
    def largest(key, flag, conv, default):
        vals = [p[key] for p in points if key in p] + [base_value(base_opts, flag, conv, default)]
        return max(vals)

    h = largest("h", "-h", int, 1)
    f = largest("f", "-f", int, 1)
    r = largest("r", "-r", int, 0)
    opts = strip_flags(base_opts, {"-j", "-h", "-f", "-r", "-c", "--precision", "--kernel", "--sampler", "--seed",
                                   "--target-error"})
    opts += ["-j", str(jitter), "-h", str(h), "-f", str(f), "-r", str(r), "-c", "0", "--precision", "double",
             "--kernel", "specialised", "--sampler", "stratified"]
    return opts


def make_reference(renderer, opts):
    """Two renders with different seeds; returns (mean image, sigma_ref, seconds of one render)."""
    imgs, secs = [], []
    for seed in REF_SEEDS:
        o = list(opts) + ["--seed", str(seed)]
        t = time.perf_counter()
        img, st = renderer.render(o)
        secs.append(time.perf_counter() - t)
        imgs.append(img.astype(np.float64))
        renderer.forget(o)
    a, b = imgs
    sigma_ref = float(np.sqrt(np.mean((a - b) ** 2)) / 2)
    return (a + b) / 2, sigma_ref, max(secs)


# ---------------------------------------------------------------------------
# the sweep


def run(scene, sweep, base_opts=(), repeats=3, axes=False, ref_j=None, ref_frac=0.2, ref_budget=120.0,
        renderer=None, with_flip=True, log=print):
    """Renders the grid and the reference; returns (points, info). Each point: the swept
    settings, label, options, time (median render seconds), time_min, build_seconds, the
    error figures of errors(), and pareto (on rmse)."""
    base_opts = [str(a) for a in base_opts]
    settings = grid(sweep, axes)
    own = renderer is None
    renderer = renderer or LocalRenderer(scene)
    try:
        opt_lists = [base_opts + options_of(p) for p in settings]
        times = [[] for _ in settings]
        images = [None] * len(settings)
        stats = [None] * len(settings)
        for rnd in range(max(1, repeats)):
            # rounds: every point once per round, so a change of load hits all points alike
            res = renderer.render_many(opt_lists)
            for i, (img, st) in enumerate(res):
                times[i].append(st["render_seconds"])
                if images[i] is None:
                    images[i], stats[i] = img, st
            log(f"tradeoff: round {rnd + 1}/{repeats}: {len(settings)} points")
        for o in opt_lists:
            renderer.forget(o)

        jmax = max([p.get("j", 1) for p in settings] + [base_value(base_opts, "-j", int, 1)])
        jref = ref_j or max(64, 4 * jmax)
        history = []
        while True:
            ropts = reference_options(base_opts, sweep, settings, jref)
            t0 = time.perf_counter()
            ref, sigma_ref, one = make_reference(renderer, ropts)
            points = []
            for i, p in enumerate(settings):
                e = errors(images[i], ref, with_flip=with_flip)
                st = stats[i]
                row = dict(p)
                row.update(label=label_of(p, settings[0] if axes else None), options=" ".join(opt_lists[i]),
                           time=statistics.median(times[i]),
                           time_min=min(times[i]), repeats=len(times[i]), build_seconds=st["build_seconds"],
                           rays=st["rays"], loop_limits=st["loop_limits"], stack_overflows=st["stack_overflows"])
                row.update(e)
                points.append(row)
            resolved = [q["rmse"] for q in points if q["rmse"] > 0]
            min_err = min(resolved) if resolved else 0.0
            ratio = sigma_ref / min_err if min_err > 0 else 0.0
            history.append({"jitter": jref, "sigma_ref": sigma_ref, "min_rmse": min_err, "ratio": ratio,
                            "seconds": time.perf_counter() - t0})
            log(f"tradeoff: reference -j {jref}: sigma_ref {sigma_ref:.3g}, smallest error {min_err:.3g} "
                f"(ratio {ratio:.2f}, {one:.1f} s a render)")
            if ratio <= ref_frac or one * 4 > ref_budget or jref * 4 > 4096:
                break
            jref *= 4
        front = set(pareto(points, "time", "rmse"))
        for i, q in enumerate(points):
            q["pareto"] = i in front
        info = {"scene": str(scene), "base": base_opts, "sweep": sweep, "axes": axes, "repeats": repeats,
                "reference": {"options": " ".join(ropts), "seeds": list(REF_SEEDS), "sigma_ref": sigma_ref,
                              "ratio_to_smallest_error": ratio, "ref_frac": ref_frac, "history": history},
                "size": list(ref.shape[1::-1])}
        return points, info
    finally:
        if own:
            renderer.close()


# ---------------------------------------------------------------------------
# outputs

CSV_FIRST = ["label", "time", "time_min", "repeats", "rmse", "flip", "max", "nonfinite", "inf", "speckles",
             "pareto", "build_seconds", "rays", "loop_limits", "stack_overflows", "options"]


def write_csv(path, points):
    keys = []
    for p in points:
        for k in p:
            if k not in CSV_FIRST and k not in keys:
                keys.append(k)
    cols = keys + CSV_FIRST
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for p in points:
            w.writerow({k: p.get(k, "") for k in cols})


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in ("time", "time_min", "rmse", "flip", "max", "build_seconds"):
            if r.get(k, "") != "":
                r[k] = float(r[k])
        for k in ("nonfinite", "inf", "speckles", "repeats"):
            if r.get(k, "") != "":
                r[k] = int(r[k])
        r["pareto"] = r.get("pareto") == "True"
    return rows


def plot(path, points, info, metric="rmse", title=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=110)
    xs = np.array([p["time"] for p in points])
    ys = np.array([max(p[metric], 1e-12) for p in points])
    front = pareto(points, "time", metric)
    others = [i for i in range(len(points)) if i not in front]
    ax.scatter(xs[others], ys[others], s=18, c="#7a8fa6", label="settings", zorder=2)
    ax.plot(xs[front], ys[front], "-", c="#d62728", lw=1.2, zorder=1)
    ax.scatter(xs[front], ys[front], s=46, facecolors="none", edgecolors="#d62728", lw=1.5,
               label="Pareto front", zorder=3)
    # labels: the first of a few offsets that keeps clear of the labels already placed
    # (points of equal time and error, e.g. float and double, would otherwise print on top of each other)
    lx, ly = np.log10(xs), np.log10(ys)
    sx = max(lx.max() - lx.min(), 1e-9) / 7.5  # about the width of a label, in decades
    sy = max(ly.max() - ly.min(), 1e-9) / 40.0  # about the height of a line
    placed = []
    for i in np.lexsort((ly, lx)):
        for k, (dx, dy) in enumerate(((4, 3), (4, -9), (4, 13), (4, -19), (4, 23), (4, -29), (4, 33))):
            cx, cy = lx[i], ly[i] + dy / 10.0 * sy
            if all(abs(cx - px) > sx or abs(cy - py) > 0.9 * sy for px, py in placed) or k == 6:
                break
        placed.append((cx, cy))
        ax.annotate(points[i]["label"], (xs[i], ys[i]), xytext=(dx, dy), textcoords="offset points",
                    fontsize=6.5, color="#b22222" if i in front else "#333333")
    if metric == "rmse":
        s = info["reference"]["sigma_ref"]
        if s > 0:
            ax.axhline(s, ls=":", c="#888888", lw=1)
            ax.annotate("reference noise", (xs.min(), s), xytext=(0, 3), textcoords="offset points", fontsize=7,
                        color="#666666")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("render time, s (median of %d, warm kernel cache)" % info.get("repeats", 1))
    ax.set_ylabel({"rmse": "RMSE of linear radiance", "flip": "mean FLIP (8-bit)", "max": "max |error|"}[metric])
    w, h = info.get("size", ("?", "?"))
    ax.set_title(title or f"{pathlib.Path(info['scene']).name} ({w}x{h}): error against time", fontsize=10)
    ax.grid(True, which="both", ls=":", lw=0.5, alpha=0.6)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def describe(p, metric):
    return f"{p['label']} ({p['options']}): {p['time']:.4g} s, {metric} {p[metric]:.4g}"


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m rtcl.tradeoff", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2",
                    help="a swept setting (repeatable); default j=1,4,16 h=1,4,16")
    ap.add_argument("--base", default="-z 160 120", help="rt options for every point (one string)")
    ap.add_argument("--axes", action="store_true", help="vary one key at a time around the first values")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="out/tradeoff")
    ap.add_argument("--name", help="output file stem (default: the scene's)")
    ap.add_argument("--metric", choices=METRICS, default="rmse")
    ap.add_argument("--max-error", type=float, help="print the fastest settings with error <= E")
    ap.add_argument("--max-time", type=float, help="print the lowest-error settings within T seconds")
    ap.add_argument("--ref-j", type=int, help="first reference jitter count")
    ap.add_argument("--ref-frac", type=float, default=0.2, help="wanted sigma_ref / smallest error")
    ap.add_argument("--ref-budget", type=float, default=120.0, help="seconds one reference render may take")
    ap.add_argument("--no-flip", action="store_true", help="skip FLIP (faster)")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--scheduler", help="dask scheduler address: render the points with rtcl.farm")
    ap.add_argument("--workers", type=int, help="a LocalCluster of N workers for rtcl.farm")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)

    try:
        sweep = parse_sweep(a.sweep or ["j=1,4,16", "h=1,4,16"])
    except ValueError as e:
        ap.error(str(e))
    base = shlex.split(a.base)
    log = (lambda *x, **k: None) if a.quiet else (lambda m: print(m, file=sys.stderr))
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    name = a.name or pathlib.Path(a.scene).stem

    if a.scheduler or a.workers:
        from . import farm

        with farm.connect(scheduler=a.scheduler, workers=a.workers) as client:
            points, info = run(a.scene, sweep, base, a.repeats, a.axes, a.ref_j, a.ref_frac, a.ref_budget,
                               renderer=FarmRenderer(a.scene, client), with_flip=not a.no_flip, log=log)
    else:
        points, info = run(a.scene, sweep, base, a.repeats, a.axes, a.ref_j, a.ref_frac, a.ref_budget,
                           with_flip=not a.no_flip, log=log)

    write_csv(out / f"{name}.csv", points)
    answers = {}
    if a.max_error is not None:
        p = fastest_below(points, a.max_error, a.metric)
        answers["max_error"] = {"E": a.max_error, "metric": a.metric, "point": p}
        print(f"fastest with {a.metric} <= {a.max_error:g}: " + (describe(p, a.metric) if p else "none"))
    if a.max_time is not None:
        p = best_within(points, a.max_time, a.metric)
        answers["max_time"] = {"T": a.max_time, "metric": a.metric, "point": p}
        print(f"lowest {a.metric} within {a.max_time:g} s: " + (describe(p, a.metric) if p else "none"))
    info["answers"] = answers
    info["pareto"] = [points[i]["label"] for i in pareto(points, "time", a.metric)]
    (out / f"{name}.json").write_text(json.dumps(info, indent=1, default=str) + "\n")
    if not a.no_plot:
        plot(out / f"{name}.png", points, info, a.metric)
    if not a.quiet:
        print(f"{'label':<28} {'time s':>9} {'rmse':>10} {'flip':>7} {'max':>8} nan inf speck pareto")
        for p in points:
            print(f"{p['label']:<28} {p['time']:9.4f} {p['rmse']:10.3e} {p['flip']:7.4f} {p['max']:8.3f} "
                  f"{p['nonfinite']:3d} {p['inf']:3d} {p['speckles']:5d} {'*' if p['pareto'] else ''}")
        print(f"reference: {info['reference']['options']} (seeds {REF_SEEDS}); sigma_ref "
              f"{info['reference']['sigma_ref']:.3g} = {info['reference']['ratio_to_smallest_error']:.2f} x the "
              f"smallest error")
        print(f"wrote {out / (name + '.csv')}" + ("" if a.no_plot else f", {out / (name + '.png')}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""rtcl.to_pov: a RAY scene as POV-Ray 3.7 scene language, for the shared subset.

    python -m rtcl.to_pov SCENE.ray OUT.pov [rt options: -z W H -r DEPTH ...]
    from rtcl.to_pov import convert; text, notes = convert("scene.ray", "-z", 640, 480)

The scene is read as librt packs it (Session.buffer: the flattened primitives with their
world-to-object transforms, materials, lights and the camera frame), so groups, macros,
included rayfiles and transforms are already resolved; the output has one POV object per
primitive (triangles of one material in one mesh), each with its object-to-world matrix.

Mapping (rt's model: extensions.md 8.1; the differences are POV-Ray's, and listed):

camera   perspective, location = eye, direction = D x dir, right = W x right,
         up = H x up (D: rt's image-plane distance in pixels), so a pixel's centre ray is
         rt's: eye + D dir + (i + 1/2 - W/2) right + (H/2 - j - 1/2) up. Explicit vectors,
         no look_at (which would apply POV-Ray's left-handed convention).
sphere, box, cylinder (open unless -c), cone (base radius r, apex radius 0, open
         unless -c), torus (POV-Ray's is about y: rotate x*90 first), triangle (mesh).
light    point: fade_distance / fade_power for rt's 1 / (c + l d + q d^2). POV-Ray's
         factor is 2 / (1 + (d / fd)^fp): with l = 0 it is exact (fp = 2, fd = sqrt(c/q),
         colour x 1/(2c)), with q = 0 too (fp = 1, fd = c/l); with all three non-zero
         (or c = 0) fp, fd and the colour are fitted by least squares of the log over
         the distances from the light to the scene's bounds, and the largest relative
         error there is reported in the notes. No attenuation: colour / c, no fade.
         spot: spotlight, radius = falloff = the cutoff angle (a hard edge, as rt),
         tightness = rt's exponent 128 x dropoff (POV-Ray multiplies by cos^tightness:
         the same factor), fade as for the point light. directional: a parallel light
         from 100 scene extents away.
material pigment rgb CD (rgbf <CD, kt> when kt > 0: POV-Ray's filter tints the
         transmitted light by the pigment, rt's ET = CD kt T); finish: ambient CA / CD and
         emission EE / CD per channel (POV-Ray multiplies both by the pigment; a channel
         with CD = 0 keeps 0), diffuse 1, brilliance 1, phong = mean of CS (one number in
         POV-Ray) with phong_size = rt's exponent, reflection CS (a colour), no
         conserve_energy; interior ior = refind. Not reproduced: rt's light through the
         back of transparent surfaces (kt x ED behind), POV-Ray's (1 - filter) on
         ambient, POV-Ray's Fresnel-free but still different handling of total
         internal reflection (it reflects; rt drops ET), and its shadow rays, which
         pass through transparent surfaces filtered (as rt -k; rt's default stops).
global   ambient_light = #ambient, background = #background, max_trace_level = depth + 1
         (POV-Ray counts the camera ray as level 1), adc_bailout = rt's -c (0: 1/255, POV's
         default, as 0 is not allowed), assumed_gamma 1 (linear, as rt; write the image
         with File_Gamma=1).
csg      each CSG object (rt_csg_node tree) as POV-Ray CSG of its members, each member with
         its own material and matrix (POV-Ray, like rt, shades a CSG surface with the member
         that made it): union -> merge (rt's union is one solid: no inner surfaces),
         intersection, difference, xor -> merge of the two differences (POV-Ray has no xor;
         A xor B = (A - B) u (B - A), whose surfaces are exactly xor's), inv -> the operand
         with `inverse`; an empty operand is folded away (A u 0 = A - 0 = A, A n 0 = 0 - A = 0).
         Differences POV-Ray's: a triangle member has no inside there (rt: the side behind
         its normal), an open cylinder or cone is POV-Ray's open one (rt: closed solids for
         the inside tests); the notes say when such members occur.
Not converted (notes say so): maps and procedural textures, focal blur, fisheye,
soft-shadow light radii (rt -h 1 is compared).
"""
import math
import sys

import numpy as np

from .session import Session

PRIM = np.dtype([("type", "<i4"), ("material", "<i4"), ("flags", "<i4"), ("xform", "<i4"), ("bump", "<f4"),
                 ("csg", "<i4"), ("pattern_xform", "<i4"), ("pad0", "<i4"), ("d", "<f4", 16)])
XFORM = np.dtype([("m", "<f4", 12), ("pad", "<f4", 4)])
MATERIAL = np.dtype([("ambient", "<f4", 4), ("diffuse", "<f4", 4), ("specular", "<f4", 4), ("emissive", "<f4", 4),
                     ("shine", "<f4"), ("ktrans", "<f4"), ("refind", "<f4"), ("pattern", "<i4"),
                     ("maps", "<i4", 4)])
LIGHT = np.dtype([("type", "<i4"), ("pad0", "<i4", 3), ("color", "<f4", 4), ("pos", "<f4", 4), ("dir", "<f4", 4),
                  ("atten", "<f4", 4), ("spot", "<f4", 4)])
FRAME = np.dtype([("eye", "<f4", 4), ("dir", "<f4", 4), ("right", "<f4", 4), ("up", "<f4", 4),
                  ("background", "<f4", 4), ("ambient", "<f4", 4), ("dist", "<f4"), ("contribution", "<f4"),
                  ("focus", "<f4"), ("aperture", "<f4"), ("fisheye", "<f4"), ("eps", "<f4"), ("csg_loop", "<i4"), ("pad0", "<f4"),
                  ("width", "<i4"), ("height", "<i4"), ("depth", "<i4"), ("seed", "<i4"), ("jitter", "<i4"),
                  ("shadow_rays", "<i4"), ("blur_rays", "<i4"), ("nprims", "<i4"), ("nlights", "<i4"),
                  ("nnodes", "<i4"), ("flags", "<i4"), ("round", "<i4")])
CSG_NODE = np.dtype([("op", "<i4"), ("child", "<i4", 2), ("first_node", "<i4"), ("first_prim", "<i4"),
                     ("nprims", "<i4"), ("loop", "<i4"), ("pad", "<i4")])
assert CSG_NODE.itemsize == 32
assert PRIM.itemsize == 96 and XFORM.itemsize == 64 and MATERIAL.itemsize == 96 and LIGHT.itemsize == 96
assert FRAME.itemsize == 176
SPHERE, TRIANGLE, BOX, CYLINDER, CONE, TORUS, CSG = range(7)
PF_CLOSED = 1
CSG_UNION, CSG_INTERSECTION, CSG_DIFFERENCE, CSG_XOR, CSG_INV = range(5)
CSG_OP_MASK = 7
CSG_EMPTY = -1


def v(x):
    return "<" + ", ".join(f"{float(c):.9g}" for c in x[:3]) + ">"


def read(session):
    """The packed scene as numpy record arrays."""
    def arr(name, dt):
        b = session.buffer(name)
        return np.frombuffer(b[:len(b) // dt.itemsize * dt.itemsize], dt)

    frame = arr("frame", FRAME)[0]
    prims = arr("prims", PRIM)
    csg = arr("csg_nodes", CSG_NODE) if np.any(prims["type"] == CSG) else np.zeros(0, CSG_NODE)
    return {"frame": frame, "prims": prims, "xforms": arr("xforms", XFORM), "csg_nodes": csg,
            "materials": arr("materials", MATERIAL), "lights": arr("lights", LIGHT)[:int(frame["nlights"])]}


def object_to_world(xf):
    """POV-Ray `matrix` (row-vector convention) of the inverse of a world-to-object 3x4."""
    M = np.array(xf["m"], np.float64).reshape(3, 4)
    A = np.linalg.inv(M[:, :3])
    t = -A @ M[:, 3]
    rows = [A[:, 0], A[:, 1], A[:, 2], t]  # POV: p' = p * [A^T; t]
    return "matrix <" + ", ".join(f"{x:.9g}" for r in rows for x in r) + ">"


def fit_fade(c, l, q, dmin, dmax):
    """(fade_distance, fade_power, colour scale, max relative error) so that
    scale * 2 / (1 + (d / fd)^fp) ~ 1 / (c + l d + q d^2) for d in [dmin, dmax]."""
    if l == 0 and q == 0:
        return None, None, 1.0 / c, 0.0
    if l == 0 and c > 0:
        return math.sqrt(c / q), 2.0, 1.0 / (2 * c), 0.0
    if q == 0 and c > 0:
        return c / l, 1.0, 1.0 / (2 * c), 0.0
    dmin = max(dmin, 1e-6 * dmax)
    d = np.geomspace(dmin, dmax, 64)
    target = -np.log(c + l * d + q * d * d)
    best = None
    for fp in np.linspace(0.5, 3.0, 51):
        for fd in np.geomspace(dmin / 10, dmax * 10, 200):
            model = np.log(2.0) - np.log1p((d / fd) ** fp)
            s = np.mean(target - model)
            err = np.max(np.abs(np.expm1(model + s - target)))
            if best is None or err < best[3]:
                best = (float(fd), float(fp), float(math.exp(s)), float(err))
    return best


def scene_bounds(P):
    pts = []
    for p in P["prims"]:
        d = p["d"]
        t = int(p["type"])
        if t == TRIANGLE:
            pts += [d[0:3], d[3:6], d[6:9]]
        elif t == BOX:
            pts += [d[0:3], d[3:6]]
        else:
            r = float(d[3]) + (float(d[4]) if t in (CYLINDER, CONE, TORUS) else 0)
            c = np.array(d[0:3], np.float64)
            local = [c - r, c + r]
            if p["xform"] >= 0:
                M = np.array(P["xforms"][p["xform"]]["m"], np.float64).reshape(3, 4)
                A = np.linalg.inv(M[:, :3])
                t0 = -A @ M[:, 3]
                corners = [np.array([x, y, z]) for x in (local[0][0], local[1][0]) for y in (local[0][1], local[1][1])
                           for z in (local[0][2], local[1][2])]
                local = [A @ k + t0 for k in corners]
            pts += local
    if not pts:
        return np.zeros(3), np.ones(3)
    a = np.array(pts, np.float64)
    return a.min(0), a.max(0)


def material_text(m):
    CD = np.array(m["diffuse"][:3], np.float64)
    CA = np.array(m["ambient"][:3], np.float64)
    CS = np.array(m["specular"][:3], np.float64)
    EE = np.array(m["emissive"][:3], np.float64)
    kt = float(m["ktrans"])
    div = lambda a: np.where(CD > 0, a / np.where(CD > 0, CD, 1), 0.0)  # noqa: E731
    pig = f"rgbf <{CD[0]:.6g}, {CD[1]:.6g}, {CD[2]:.6g}, {kt:.6g}>" if kt > 0 else f"rgb {v(CD)}"
    fin = [f"ambient rgb {v(div(CA))}", f"emission rgb {v(div(EE))}", "diffuse 1", "brilliance 1"]
    ph = float(CS.mean())
    if ph > 0:
        fin += [f"phong {ph:.6g}", f"phong_size {max(float(m['shine']), 0.0):.6g}"]
    if CS.max() > 0:
        fin.append(f"reflection {{ rgb {v(CS)} }}")
    tex = f"texture {{ pigment {{ {pig} }} finish {{ {' '.join(fin)} }} }}"
    inter = f" interior {{ ior {float(m['refind']):.6g} }}" if kt > 0 else ""
    return tex + inter


def prim_text(P, p):
    """One primitive as a POV-Ray object with its material and matrix (None: a type not converted)."""
    t = int(p["type"])
    d = p["d"]
    closed = bool(int(p["flags"]) & PF_CLOSED)
    if t == SPHERE:
        obj = f"sphere {{ {v(d[0:3])}, {abs(float(d[3])):.9g}"
    elif t == BOX:
        obj = f"box {{ {v(d[0:3])}, {v(d[3:6])}"
    elif t == CYLINDER:
        b = np.array(d[0:3], np.float64)
        obj = f"cylinder {{ {v(b)}, {v(b + [0, 0, float(d[4])])}, {float(d[3]):.9g}{'' if closed else ' open'}"
    elif t == CONE:
        b = np.array(d[0:3], np.float64)
        obj = (f"cone {{ {v(b)}, {float(d[3]):.9g}, {v(b + [0, 0, float(d[4])])}, 0"
               f"{'' if closed else ' open'}")
    elif t == TORUS:
        obj = (f"torus {{ {float(d[3]):.9g}, {float(d[4]):.9g} rotate x*90 translate {v(d[0:3])}")
    elif t == TRIANGLE:
        obj = f"triangle {{ {v(d[0:3])}, {v(d[3:6])}, {v(d[6:9])}"
    else:
        return None
    xf = f" {object_to_world(P['xforms'][int(p['xform'])])}" if int(p["xform"]) >= 0 else ""
    return f"{obj} {material_text(P['materials'][int(p['material'])])}{xf} }}"


def csg_text(P, node, notes):
    """The CSG tree under csg_nodes[node] as POV-Ray CSG (None: the empty set)."""
    def child(c):
        if c >= 0:
            return csg_text(P, c, notes)
        if c == CSG_EMPTY:
            return None
        p = P["prims"][-2 - c]
        t = int(p["type"])
        if t == TRIANGLE:
            notes.add("CSG: a triangle member has no inside in POV-Ray (rt: the side behind its normal)")
        elif t in (CYLINDER, CONE) and not int(p["flags"]) & PF_CLOSED:
            notes.add("CSG: open cylinders and cones are open in POV-Ray (rt: closed solids inside the tree)")
        obj = prim_text(P, p)
        if obj is None:
            notes.add(f"CSG: member primitive type {t} not converted")
        return obj

    nd = P["csg_nodes"][node]
    op = int(nd["op"]) & CSG_OP_MASK
    a, b = child(int(nd["child"][0])), child(int(nd["child"][1]))
    if op == CSG_INV:
        return None if a is None else f"object {{ {a} inverse }}"
    if op == CSG_INTERSECTION:
        return None if a is None or b is None else f"intersection {{ {a} {b} }}"
    if op == CSG_DIFFERENCE:
        return a if a is None or b is None else f"difference {{ {a} {b} }}"
    if a is None or b is None:  # union, xor with the empty set
        return a if b is None else b
    if op == CSG_XOR:
        return f"merge {{ difference {{ {a} {b} }} difference {{ {b} {a} }} }}"
    return f"merge {{ {a} {b} }}"


def convert(scene, *options):
    """(POV-Ray SDL text, notes) for a RAY scene and rt options (size, depth, -c)."""
    with Session(str(scene), *[str(o) for o in options]) as s:
        P = read(s)
        warnings = s.warnings
    F = P["frame"]
    W, H = int(F["width"]), int(F["height"])
    notes = []
    out = ["// converted by rtcl.to_pov from " + str(scene), "#version 3.7;"]
    bail = float(F["contribution"]) if float(F["contribution"]) > 0 else 1.0 / 255
    out.append(f"global_settings {{ assumed_gamma 1.0 ambient_light rgb {v(F['ambient'])} "
               f"max_trace_level {int(F['depth']) + 1} adc_bailout {bail:.6g} }}")
    out.append(f"background {{ rgb {v(F['background'])} }}")
    D = float(F["dist"])
    out.append(f"camera {{ perspective location {v(F['eye'])} direction {v(D * F['dir'][:3])} "
               f"right {v(W * F['right'][:3])} up {v(H * F['up'][:3])} }}")
    if float(F["aperture"]) > 0:
        notes.append("focal blur not converted (pinhole camera)")
    if float(F["fisheye"]) > 0:
        notes.append("fisheye not converted")
    lo, hi = scene_bounds(P)
    extent = float(np.max(hi - lo)) or 1.0
    centre = (lo + hi) / 2
    for i, L in enumerate(P["lights"]):
        col = np.array(L["color"][:3], np.float64)
        t = int(L["type"])
        if t == 0:
            d = np.array(L["dir"][:3], np.float64)
            d /= np.linalg.norm(d)
            src = centre - d * 100 * extent
            out.append(f"light_source {{ {v(src)} rgb {v(col)} parallel point_at {v(centre)} }}")
            continue
        pos = np.array(L["pos"][:3], np.float64)
        c, l, q = (float(x) for x in L["atten"][:3])
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        dmax = float(np.max(np.linalg.norm(corners - pos, axis=1)))
        inside = np.all(pos >= lo) and np.all(pos <= hi)
        dmin = 0.01 * extent if inside else float(np.linalg.norm(np.maximum(0, np.maximum(lo - pos, pos - hi))))
        fd, fp, scale, err = fit_fade(c, l, q, max(dmin, 1e-3 * extent), dmax)
        fade = "" if fd is None else f" fade_distance {fd:.6g} fade_power {fp:.6g}"
        if err > 0:
            notes.append(f"light {i}: attenuation {c:g} {l:g} {q:g} fitted (fade_distance {fd:.4g}, "
                         f"fade_power {fp:.3g}): within {100 * err:.1f}% over distances {dmin:.3g}..{dmax:.3g}")
        text = f"light_source {{ {v(pos)} rgb {v(col * scale)}{fade}"
        if t == 2:
            axis = np.array(L["dir"][:3], np.float64)
            cut = math.degrees(math.acos(max(-1.0, min(1.0, float(L["spot"][0])))))
            text += (f" spotlight point_at {v(pos + axis)} radius {cut:.6g} falloff {cut:.6g} "
                     f"tightness {float(L['spot'][1]):.6g}")
        out.append(text + " }")
        if float(L["pos"][3]) > 0 and int(F["shadow_rays"]) > 1:
            notes.append(f"light {i}: soft shadows (radius {float(L['pos'][3]):g}) not converted")
    mats = P["materials"]
    tris = {}
    csg_notes = set()
    for p in P["prims"]:
        if int(p["csg"]) >= 0:
            continue  # a CSG member: written inside its object (csg_text)
        t = int(p["type"])
        if t == TRIANGLE:
            tris.setdefault(int(p["material"]), []).append(p["d"][:9])
            continue
        if t == CSG:
            obj = csg_text(P, int(p["d"].view("<i4")[0]), csg_notes)
            if obj is not None:
                out.append(obj)
            continue
        obj = prim_text(P, p)
        if obj is None:
            notes.append(f"primitive type {t} not converted")
            continue
        out.append(obj)
    for mat, ts in tris.items():
        body = " ".join(f"triangle {{ {v(t[0:3])}, {v(t[3:6])}, {v(t[6:9])} }}" for t in ts)
        out.append(f"mesh {{ {body} {material_text(mats[mat])} }}")
    notes += sorted(csg_notes)
    if any(int(m["maps"][0]) >= 0 or int(m["pattern"]) >= 0 for m in mats):
        notes.append("texture maps / procedural patterns not converted")
    notes += [f"rt: {w}" for w in warnings]
    return "\n".join(out) + "\n", notes


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) < 2:
        print(__doc__.split("\n\n")[0], file=sys.stderr)
        return 2
    text, notes = convert(argv[0], *argv[2:])
    with open(argv[1], "w") as f:
        f.write(text)
    for n in notes:
        print(f"to_pov: note: {n}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Scenes built in Python: camera, lights, materials, gradients, every
primitive, groups with transforms and CSG. A :class:`Scene` writes RAY text
(the format of ray-format.md, as host/scene/write.c writes it) and loads it
through librt's parser, so a scene built here renders exactly as the same
scene written by hand::

    s = rtcl.Scene(ambient=(0.1, 0.1, 0.1))
    s.camera((0, 0, 5), (0, 0, -1), (0, 1, 0), 30)
    s.light_point((1, 1, 1), (5, 5, 5))
    s.material("red", diffuse=(1, 0, 0))
    with s.group(rtcl.translate(0, 1, 0)) as g:
        g.sphere((0, 0, 0), 1, "red")
    img = s.load(size=(64, 48)).render().image
"""
from __future__ import annotations

import math
import os
from typing import Any, Iterable, List, Optional, Sequence, Tuple, Union

Vec = Sequence[float]
Matrix = Sequence[Sequence[float]]
PathLike = Union[str, "os.PathLike[str]"]
CSG_OPS = ("union", "intersection", "difference", "xor", "inv")


def _num(x: float) -> str:
    """The shortest text that reads back as the same double."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{x} is not a finite number")
    return repr(x) if x != int(x) or abs(x) >= 1e16 else str(int(x))


def _nums(v: Iterable[float], n: Optional[int] = None) -> str:
    vals = [float(a) for a in v]
    if n is not None and len(vals) != n:
        raise ValueError(f"expected {n} numbers, got {len(vals)}")
    return " ".join(_num(a) for a in vals)


def _name(kind: str, name: Optional[str]) -> str:
    if name is None:
        return ""
    if not name or any(c.isspace() for c in name) or name.startswith("-") or name.startswith("#"):
        raise ValueError(f"bad {kind} name {name!r}: one word, not starting with - or #")
    return f" -n {name}"


def _matmul(a: Matrix, b: Matrix) -> List[List[float]]:
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def identity() -> List[List[float]]:
    """The 4 x 4 identity matrix."""
    return [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]


def translate(dx: float, dy: float, dz: float) -> List[List[float]]:
    """A 4 x 4 translation (points transform as M p)."""
    m = identity()
    m[0][3], m[1][3], m[2][3] = float(dx), float(dy), float(dz)
    return m


def scale(sx: float, sy: float, sz: float) -> List[List[float]]:
    """A 4 x 4 scale."""
    m = identity()
    m[0][0], m[1][1], m[2][2] = float(sx), float(sy), float(sz)
    return m


def rotate(angle_deg: float, ax: float, ay: float, az: float) -> List[List[float]]:
    """A right-handed rotation by angle_deg about the axis (normalised), as #rotate."""
    n = math.sqrt(ax * ax + ay * ay + az * az)
    if not n > 0:
        raise ValueError("rotation axis is zero")
    x, y, z = ax / n, ay / n, az / n
    a = math.radians(angle_deg)
    c, s, t = math.cos(a), math.sin(a), 1 - math.cos(a)
    return [[t * x * x + c, t * x * y - s * z, t * x * z + s * y, 0.0],
            [t * x * y + s * z, t * y * y + c, t * y * z - s * x, 0.0],
            [t * x * z - s * y, t * y * z + s * x, t * z * z + c, 0.0],
            [0.0, 0.0, 0.0, 1.0]]


def compose(*matrices: Matrix) -> List[List[float]]:
    """M1 M2 ... Mn: the last applies first (as #translate, #rotate, #scale in a group)."""
    m = identity()
    for x in matrices:
        m = _matmul(m, x)
    return m


class _Shapes:
    """What can hold shapes: the scene, a group, a CSG node."""

    def __init__(self) -> None:
        self._items: List[Union[str, "_Shapes"]] = []

    def _shape(self, word: str, material: str, data: str, name: Optional[str], texture: bool, bump: Optional[float],
               alpha: bool, cutout: bool, closed: bool = False) -> None:
        flags = _name("shape", name) + _name("material", material).replace(" -n ", " -m ", 1)
        flags += " -t" if texture else ""
        flags += f" -u {_num(bump)}" if bump else ""
        flags += " -a" if alpha else ""
        flags += " -x" if cutout else ""
        flags += " -c" if closed else ""
        self._items.append(f"{word}{flags} -- {data}")

    def sphere(self, center: Vec, radius: float, material: str, *, name: Optional[str] = None,
               texture: bool = False, bump: Optional[float] = None, alpha: bool = False, cutout: bool = False) -> None:
        """#sphere: center and radius."""
        self._shape("#sphere", material, f"{_nums(center, 3)} {_num(radius)}", name, texture, bump, alpha, cutout)

    def triangle(self, v0: Vec, v1: Vec, v2: Vec, material: str, *, uv: Optional[Sequence[Vec]] = None,
                 name: Optional[str] = None, texture: bool = False, bump: Optional[float] = None,
                 alpha: bool = False, cutout: bool = False) -> None:
        """#triangle: three vertices; uv (three (u, v) pairs) is required exactly when
        texture or bump is given, as the parser reads it."""
        mapped = bool(texture or bump)
        if mapped != (uv is not None):
            raise ValueError("a triangle has uv exactly when texture or bump is given")
        parts = []
        for i, v in enumerate((v0, v1, v2)):
            parts.append(_nums(v, 3) + (" " + _nums(uv[i], 2) if uv is not None else ""))
        self._shape("#triangle", material, "  ".join(parts), name, texture, bump, alpha, cutout)

    def box(self, center: Vec, size: Vec, material: str, *, name: Optional[str] = None, texture: bool = False,
            bump: Optional[float] = None, alpha: bool = False, cutout: bool = False) -> None:
        """#box: center and side lengths."""
        self._shape("#box", material, f"{_nums(center, 3)} {_nums(size, 3)}", name, texture, bump, alpha, cutout)

    def cylinder(self, base: Vec, radius: float, length: float, material: str, *, closed: bool = False,
                 name: Optional[str] = None, texture: bool = False, bump: Optional[float] = None,
                 alpha: bool = False, cutout: bool = False) -> None:
        """#cylinder: base center, radius, length along +y; closed: with end caps (-c)."""
        self._shape("#cylinder", material, f"{_nums(base, 3)} {_num(radius)} {_num(length)}", name, texture, bump,
                    alpha, cutout, closed)

    def cone(self, base: Vec, radius: float, height: float, material: str, *, closed: bool = False,
             name: Optional[str] = None, texture: bool = False, bump: Optional[float] = None,
             alpha: bool = False, cutout: bool = False) -> None:
        """#cone: base center, base radius, height along +y; closed: with the base cap (-c)."""
        self._shape("#cone", material, f"{_nums(base, 3)} {_num(radius)} {_num(height)}", name, texture, bump,
                    alpha, cutout, closed)

    def torus(self, center: Vec, major: float, minor: float, material: str, *, name: Optional[str] = None,
              texture: bool = False, bump: Optional[float] = None, alpha: bool = False, cutout: bool = False) -> None:
        """#torus: center, major and minor radius (about the y axis)."""
        self._shape("#torus", material, f"{_nums(center, 3)} {_num(major)} {_num(minor)}", name, texture, bump,
                    alpha, cutout)

    def group(self, *transforms: Matrix, name: Optional[str] = None) -> "Group":
        """A #group_begin with the product of the transforms (4 x 4, the last applying
        first); use it as ``with scene.group(rtcl.translate(1, 0, 0)) as g: g.sphere(...)``."""
        g = Group(compose(*transforms), name)
        self._items.append(g)
        return g

    def csg(self, op: str, *, name: Optional[str] = None) -> "Csg":
        """A #csg_begin node: op is union, intersection, difference, xor (two operands)
        or inv (one); add the operands to it."""
        c = Csg(op, name)
        self._items.append(c)
        return c

    def macro_instance(self, name: str) -> None:
        """#macro_instance of a macro defined with :meth:`Scene.macro`."""
        self._items.append(f"#macro_instance {name}")

    def rayfile_instance(self, name: str) -> None:
        """#rayfile_instance of a file named by :meth:`Scene.include`."""
        self._items.append(f"#rayfile_instance {name}")

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: Any) -> None:
        pass

    def _lines(self, depth: int) -> List[str]:
        out = []
        for it in self._items:
            out += it._text(depth) if isinstance(it, _Shapes) else [" " * depth + it]
        return out


class Group(_Shapes):
    """A #group_begin ... #group_end: children under a 4 x 4 transform."""

    def __init__(self, matrix: Matrix, name: Optional[str] = None):
        super().__init__()
        self.matrix = [list(map(float, r)) for r in matrix]
        if len(self.matrix) != 4 or any(len(r) != 4 for r in self.matrix):
            raise ValueError("a group transform is 4 x 4")
        self.name = name

    def _text(self, depth: int) -> List[str]:
        pad = " " * depth
        return ([f"{pad}#group_begin{_name('group', self.name)} --"] +
                [pad + " " + _nums(r, 4) for r in self.matrix] + self._lines(depth + 1) + [f"{pad}#group_end"])


class Csg(_Shapes):
    """A #csg_begin ... #csg_end node and its operands."""

    def __init__(self, op: str, name: Optional[str] = None):
        super().__init__()
        if op not in CSG_OPS:
            raise ValueError(f"unknown CSG operation {op!r} (one of {', '.join(CSG_OPS)})")
        self.op, self.name = op, name

    def _text(self, depth: int) -> List[str]:
        need = 1 if self.op == "inv" else 2
        if len(self._items) != need:
            raise ValueError(f"CSG {self.op} takes {need} operand(s), has {len(self._items)}")
        pad = " " * depth
        return [f"{pad}#csg_begin{_name('CSG', self.name)} -o {self.op} --"] + self._lines(depth + 1) + \
            [f"{pad}#csg_end"]


class _Macro(_Shapes):
    def __init__(self, name: str):
        super().__init__()
        self.name = name

    def _text(self, depth: int) -> List[str]:
        return [f"#macro_begin{_name('macro', self.name)} --"] + self._lines(1) + ["#macro_end"]


class Scene(_Shapes):
    """A scene under construction; :meth:`ray` is its RAY text, :meth:`load` a
    :class:`rtcl.Session` of it. Relative map and include paths resolve in base_dir
    (by default the current directory)."""

    def __init__(self, background: Vec = (0, 0, 0), ambient: Vec = (0, 0, 0),
                 base_dir: Optional[PathLike] = None):
        super().__init__()
        self.background, self.ambient = tuple(background), tuple(ambient)
        self.base_dir = os.fspath(base_dir) if base_dir is not None else None
        self._head: List[str] = []
        self._camera: Optional[str] = None
        self._defs: List[Union[str, _Shapes]] = []

    def camera(self, eye: Vec, dir: Vec, up: Vec, half_angle: float) -> None:
        """#camera: eye, viewing direction, up vector, half-height angle in degrees."""
        self._camera = f"#camera {_nums(eye, 3)}  {_nums(dir, 3)}  {_nums(up, 3)}  {_num(half_angle)}"

    def focal_blur(self, focus: float, aperture: float) -> None:
        """#focal_blur: focus distance and aperture (rendered with blur_rays > 1)."""
        self._head.append(f"#focal_blur {_num(focus)} {_num(aperture)}")

    def light_dir(self, color: Vec, direction: Vec, *, name: Optional[str] = None) -> None:
        """#light_dir: colour and the direction the light travels."""
        self._head.append(f"#light_dir{_name('light', name)} -- {_nums(color, 3)}  {_nums(direction, 3)}")

    def light_point(self, color: Vec, position: Vec, attenuation: Vec = (1, 0, 0), *, radius: Optional[float] = None,
                    name: Optional[str] = None) -> None:
        """#light_point: colour, position, attenuation (constant, linear, quadratic);
        radius: soft-shadow radius (-r)."""
        r = f" -r {_num(radius)}" if radius is not None else ""
        self._head.append(f"#light_point{_name('light', name)}{r} -- {_nums(color, 3)}  {_nums(position, 3)}  "
                          f"{_nums(attenuation, 3)}")

    def light_spot(self, color: Vec, position: Vec, direction: Vec, attenuation: Vec = (1, 0, 0),
                   cutoff: float = 45, dropoff: float = 1, *, radius: Optional[float] = None,
                   name: Optional[str] = None) -> None:
        """#light_spot: colour, position, direction, attenuation, cutoff angle (degrees), dropoff."""
        r = f" -r {_num(radius)}" if radius is not None else ""
        self._head.append(f"#light_spot{_name('light', name)}{r} -- {_nums(color, 3)}  {_nums(position, 3)}  "
                          f"{_nums(direction, 3)}  {_nums(attenuation, 3)}  {_num(cutoff)} {_num(dropoff)}")

    def gradient(self, name: str, keys: Sequence[Tuple[float, Vec]]) -> None:
        """#grad_begin: (t, (r, g, b)) keys of a colour gradient for procedural materials."""
        body = [f"{_num(t)} {_nums(rgb, 3)}" for t, rgb in keys]
        self._head += [f"#grad_begin{_name('gradient', name)} --"] + body + ["#grad_end"]

    def material(self, name: str, ambient: Vec = (0, 0, 0), diffuse: Vec = (0, 0, 0), specular: Vec = (0, 0, 0),
                 emissive: Vec = (0, 0, 0), kshine: float = 0, ktrans: float = 0, refind: float = 1, *,
                 texture: Optional[PathLike] = None, bump: Optional[PathLike] = None,
                 alpha: Optional[PathLike] = None, cutout: Optional[PathLike] = None, procedural: bool = False,
                 octaves: Optional[int] = None, persistence: Optional[float] = None,
                 gradient: Optional[str] = None, expr: Optional[str] = None, pscale: Optional[float] = None,
                 poffset: Optional[float] = None) -> None:
        """#material: colours, shininess in [0, 1], transparency, index of refraction;
        maps (texture -t, bump -u, alpha -a, cutout -x: image files) and the procedural
        pattern flags (-p, -po, -pp, -pg, -pf, -ps, -pa)."""
        flags = _name("material", name)
        for flag, path in (("-t", texture), ("-u", bump), ("-a", alpha), ("-x", cutout)):
            if path is not None:
                p = os.fspath(path)
                if not p or any(c.isspace() for c in p):
                    raise ValueError(f"map path {p!r}: one word")
                flags += f" {flag} {p}"
        flags += " -p" if procedural else ""
        flags += f" -po {int(octaves)}" if octaves is not None else ""
        flags += f" -pp {_num(persistence)}" if persistence is not None else ""
        flags += f" -pg {gradient}" if gradient is not None else ""
        if expr is not None:
            if any(c.isspace() for c in expr):
                raise ValueError("a -pf expression is one word (no spaces)")
            flags += f" -pf {expr}"
        flags += f" -ps {_num(pscale)}" if pscale is not None else ""
        flags += f" -pa {_num(poffset)}" if poffset is not None else ""
        self._defs.append(f"#material{flags} --  {_nums(ambient, 3)}  {_nums(diffuse, 3)}  {_nums(specular, 3)}  "
                          f"{_nums(emissive, 3)}  {_num(kshine)} {_num(ktrans)} {_num(refind)}")

    def include(self, name: str, path: PathLike) -> None:
        """#rayfile_include: another .ray file, placed with :meth:`rayfile_instance`."""
        self._defs.append(f"#rayfile_include{_name('include', name)} -f {os.fspath(path)} --")

    def macro(self, name: str) -> _Shapes:
        """#macro_begin: add shapes to the returned holder; place it with :meth:`macro_instance`."""
        m = _Macro(name)
        self._defs.append(m)
        return m

    def ray(self) -> str:
        """The scene as RAY text."""
        if self._camera is None:
            raise ValueError("the scene has no camera (Scene.camera)")
        lines = ["#version HMCCS155FALL2002", f"#background {_nums(self.background, 3)}",
                 f"#ambient {_nums(self.ambient, 3)}", self._camera] + self._head
        for d in self._defs:
            lines += d._text(0) if isinstance(d, _Shapes) else [d]
        return "\n".join(lines + self._lines(0) + ["#rayfile_end", ""])

    def write(self, path: PathLike) -> None:
        """Writes the RAY text to path."""
        with open(path, "w") as f:
            f.write(self.ray())

    def load(self, **options: Any) -> Any:
        """A :class:`rtcl.Session` of this scene (keyword options as :func:`rtcl.load`)."""
        from . import load

        return load(self.ray(), base_dir=self.base_dir, **options)

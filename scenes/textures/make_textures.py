"""Writes the small map images of scenes/maps.ray (run from anywhere):
checker.ppm (a 16x8 chequer of single texels: with bilinear lookup its
I = 0.5 contour is exactly the texel squares, so as a cutout map it cuts
16 x 8 square holes around a sphere),
glass_color.ppm and glass_alpha.ppm (a stained-glass window: coloured
panes between lead; the alpha map is white = opaque on the lead and dark
grey = 85% transparent on the glass)."""
import pathlib

HERE = pathlib.Path(__file__).resolve().parent


def write_ppm(name, w, h, pix):
    data = bytearray()
    for y in range(h):
        for x in range(w):
            data += bytes(max(0, min(255, round(255 * c))) for c in pix(x, y))
    (HERE / name).write_bytes(b"P6\n%d %d\n255\n" % (w, h) + bytes(data))


write_ppm("checker.ppm", 16, 8, lambda x, y: (1, 1, 1) if (x + y) % 2 == 0 else (0, 0, 0))

N = 48
PANES = [(0.9, 0.15, 0.1), (0.1, 0.35, 0.95), (0.95, 0.8, 0.1), (0.15, 0.75, 0.25), (0.6, 0.2, 0.8)]


def lead(x, y):
    """Lead lines: the frame, a cross, and a diamond."""
    u, v = (x + 0.5) / N, (y + 0.5) / N
    if min(u, v, 1 - u, 1 - v) < 0.06:
        return True
    if abs(u - 0.5) < 0.03 or abs(v - 0.5) < 0.03:
        return True
    return abs(abs(u - 0.5) + abs(v - 0.5) - 0.3) < 0.03


def pane(x, y):
    u, v = (x + 0.5) / N, (y + 0.5) / N
    inner = abs(u - 0.5) + abs(v - 0.5) < 0.3
    quad = (u > 0.5) + 2 * (v > 0.5)
    return PANES[4] if inner else PANES[quad]


write_ppm("glass_color.ppm", N, N, lambda x, y: (0.05, 0.05, 0.05) if lead(x, y) else pane(x, y))
write_ppm("glass_alpha.ppm", N, N, lambda x, y: (1, 1, 1) if lead(x, y) else (0.15, 0.15, 0.15))

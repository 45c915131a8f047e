"""A deterministic procedural human head in one fixed topology, for the sample take.

The head surface is a grid of rows (neck base to crown) by columns (around the head, dense at the
face), each vertex cast from an axis onto a smooth signed-distance head (cranium, face, nose, brow,
cheeks, lips, chin, ears, neck). The eyes and the mouth are slits cut along a grid row: the vertices
of the slit are doubled, so the lids can open and close and the lips can part. Eyeballs and a mouth
cavity are separate closed parts of the same mesh. Axes: metres, +Z up, the face looking down -Y,
the subject's left at +X.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Landmark heights and places (metres, rest pose).
Z_NECK, Z_BROW_SPLIT = -0.20, 0.045
Z_EYE, Z_MOUTH, Z_BROW = 0.010, -0.062, 0.034
EYE_X, EYE_HALF_WIDTH = 0.031, 0.0125
EYE_CENTRE_Y, EYE_RADIUS = -0.0585, 0.0120
MOUTH_HALF_WIDTH = 0.024
CRANIUM_CENTRE = np.array([0.0, 0.012, Z_BROW_SPLIT])


# ----------------------------------------------------------------------------- signed distance


def _ellipsoid(p, centre, radii):
    q = (p - centre) / radii
    k0 = np.linalg.norm(q, axis=-1)
    k1 = np.linalg.norm(q / radii, axis=-1)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)


def _smin(a, b, k):
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b * (1 - h) + a * h - k * h * (1 - h)


def head_sdf(p: np.ndarray) -> np.ndarray:
    """Signed distance (approximate, metres) of points (..., 3) to the head; negative inside."""
    d = _ellipsoid(p, np.array([0.0, 0.012, 0.028]), np.array([0.076, 0.097, 0.100]))  # cranium
    d = _smin(d, _ellipsoid(p, np.array([0.0, -0.022, -0.045]), np.array([0.062, 0.074, 0.078])), 0.02)
    neck_r = np.hypot(p[..., 0] / 0.047, (p[..., 1] - 0.022) / 0.052)
    neck = (neck_r - 1.0) * 0.05
    neck = np.maximum(neck, p[..., 2] - (-0.07))
    d = _smin(d, neck, 0.022)
    d = _smin(d, _ellipsoid(p, np.array([0.0, -0.076, 0.034]), np.array([0.05, 0.015, 0.011])), 0.014)
    for sx in (-1.0, 1.0):
        d = _smin(
            d, _ellipsoid(p, np.array([sx * 0.038, -0.062, -0.022]), np.array([0.022, 0.018, 0.020])), 0.012
        )  # cheeks
        d = _smin(
            d,
            _ellipsoid(p, np.array([sx * EYE_X, EYE_CENTRE_Y, Z_EYE]), np.full(3, EYE_RADIUS + 0.0016)),
            0.004,
        )  # lids over eyes
        ear = _ellipsoid(p, np.array([sx * 0.079, 0.014, -0.004]), np.array([0.016, 0.016, 0.030]))
        d = _smin(d, ear, 0.006)
    # Nose: bridge, tip and wings.
    d = _smin(d, _ellipsoid(p, np.array([0.0, -0.094, -0.010]), np.array([0.0095, 0.016, 0.030])), 0.008)
    d = _smin(d, _ellipsoid(p, np.array([0.0, -0.104, -0.034]), np.array([0.011, 0.010, 0.010])), 0.006)
    for sx in (-1.0, 1.0):
        d = _smin(
            d,
            _ellipsoid(p, np.array([sx * 0.0125, -0.091, -0.038]), np.array([0.0075, 0.008, 0.0065])),
            0.005,
        )
    # Lips and chin.
    d = _smin(
        d, _ellipsoid(p, np.array([0.0, -0.082, Z_MOUTH + 0.0055]), np.array([0.026, 0.011, 0.0065])), 0.006
    )
    d = _smin(
        d, _ellipsoid(p, np.array([0.0, -0.080, Z_MOUTH - 0.0065]), np.array([0.023, 0.011, 0.0070])), 0.006
    )
    d = _smin(d, _ellipsoid(p, np.array([0.0, -0.064, -0.104]), np.array([0.024, 0.020, 0.018])), 0.014)
    return d


def cast(origins: np.ndarray, directions: np.ndarray, far: float = 0.25, steps: int = 48) -> np.ndarray:
    """Points where rays (origins inside the head, unit directions) leave the head surface, (n, 3)."""
    lo = np.zeros(len(origins))
    hi = np.full(len(origins), far)
    for _ in range(steps):  # bisection: inside at lo, outside at hi
        mid = 0.5 * (lo + hi)
        inside = head_sdf(origins + directions * mid[:, None]) < 0
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    return origins + directions * (0.5 * (lo + hi))[:, None]


# ----------------------------------------------------------------------------- the grid


@dataclass
class Slit:
    """A cut along grid row `row` between columns `first` and `last` (shared end vertices)."""

    name: str
    row: int
    first: int
    last: int
    duplicates: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))  # lower-side vertex ids


@dataclass
class Head:
    """The rest head. Vertex ids: grid (rows x cols), crown, slit duplicates, eyeballs, mouth cavity."""

    vertices: np.ndarray  # (N, 3) float64 rest positions
    faces: np.ndarray  # (F, 3) int32
    uvs: np.ndarray  # (F, 3, 2) float32 per-corner
    rows: int
    cols: int
    grid_z: np.ndarray  # (rows,) row heights on the face (neck and face rows) or nan (cranium)
    slits: dict  # name -> Slit
    parts: dict  # name -> (N_part,) vertex ids: "skin", "left_eyeball", ...
    lower_side: np.ndarray  # (N,) bool: vertex lies below a slit's cut (lower lid, lower lip side)
    uv_grid: tuple  # (u of columns (cols + 1,), v of rows (rows,)) of the skin chart

    def grid_id(self, row, col):
        return row * self.cols + (col % self.cols)


def _column_angles(cols: int, beta: float = 0.55) -> np.ndarray:
    """Azimuth of each column, 0 at the face (-Y), denser at the front by (1 - beta)."""
    u = np.arange(cols) / cols * 2.0 - 1.0 + 1.0 / cols  # (-1, 1), symmetric about 0
    return np.pi * (u - beta * np.sin(np.pi * u) / np.pi)


def _row_levels(rows: int):
    """Per row: a height for the horizontal rows (neck, face) and an elevation for the cranium rows."""
    n_lower = int(round(rows * 0.62))
    n_upper = rows - n_lower
    # Face rows twice as dense as neck rows: piecewise-linear density in z.
    z_face = -0.125
    neck_len, face_len = z_face - Z_NECK, Z_BROW_SPLIT - z_face
    weight = neck_len / 2.0 + face_len
    n_neck = max(2, int(round(n_lower * (neck_len / 2.0) / weight)))
    n_face = n_lower - n_neck
    z = np.concatenate(
        [
            np.linspace(Z_NECK, z_face, n_neck, endpoint=False),
            np.linspace(z_face, Z_BROW_SPLIT, n_face, endpoint=False),
        ]
    )
    for target in (Z_EYE, Z_MOUTH):  # a row exactly on each slit
        z[np.argmin(np.abs(z - target))] = target
    elevation = np.linspace(0.0, np.radians(86.0), n_upper + 1)[:n_upper] + np.radians(86.0) / n_upper * 0.5
    return z, elevation


def _grid_rays(rows: int, cols: int):
    z, elev = _row_levels(rows)
    az = _column_angles(cols)
    dx, dy = np.sin(az), -np.cos(az)
    origins, dirs = [], []
    for zr in z:
        o = np.zeros((cols, 3))
        o[:, 1] = 0.012
        o[:, 2] = zr
        origins.append(o)
        dirs.append(np.stack([dx, dy, np.zeros(cols)], 1))
    for e in elev:
        o = np.tile(CRANIUM_CENTRE, (cols, 1))
        origins.append(o)
        dirs.append(np.stack([dx * np.cos(e), dy * np.cos(e), np.full(cols, np.sin(e))], 1))
    return np.concatenate(origins), np.concatenate(dirs), z, az


def _slit_columns(points_row: np.ndarray, x_centre: float, half: float):
    """First and last column (inclusive) of a slit spanning |x - x_centre| <= half on the front."""
    x, y = points_row[:, 0], points_row[:, 1]
    inside = np.flatnonzero((np.abs(x - x_centre) <= half) & (y < -0.03))
    return int(inside.min()), int(inside.max())


def _uv_sphere(centre, radius, rings, segs, axis_front=True):
    """Lat-long sphere with its first pole facing -Y. Returns verts (n, 3), faces (f, 3), uv (n, 2)."""
    theta = np.linspace(0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0, 2 * np.pi, segs, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    # local frame: pole along -Y
    local = np.stack([np.sin(th) * np.cos(ph), -np.cos(th), np.sin(th) * np.sin(ph)], -1).reshape(-1, 3)
    verts = np.concatenate([[[0, -1, 0]], local, [[0, 1, 0]]]) * radius + centre
    faces, uvs = [], []
    n_ring = rings - 1

    def vid(r, s):
        return 1 + r * segs + (s % segs)

    def uv_of(r, s):
        return (s / segs, (r + 1) / rings)

    last = 1 + n_ring * segs
    for s in range(segs):
        faces.append((0, vid(0, s + 1), vid(0, s)))
        uvs.append((((s + 0.5) / segs, 0.0), uv_of(0, s + 1), uv_of(0, s)))
        faces.append((last, vid(n_ring - 1, s), vid(n_ring - 1, s + 1)))
        uvs.append((((s + 0.5) / segs, 1.0), uv_of(n_ring - 1, s), uv_of(n_ring - 1, s + 1)))
        for r in range(n_ring - 1):
            a, b, c, d = vid(r, s), vid(r, s + 1), vid(r + 1, s + 1), vid(r + 1, s)
            faces += [(a, b, c), (a, c, d)]
            uvs += [
                (uv_of(r, s), uv_of(r, s + 1), uv_of(r + 1, s + 1)),
                (uv_of(r, s), uv_of(r + 1, s + 1), uv_of(r + 1, s)),
            ]
    return verts, np.array(faces), np.array(uvs, dtype=np.float64)


# UV charts (u0, v0, u1, v1): the skin takes the top, the small parts share the bottom strip.
SKIN_CHART = (0.0, 0.2, 1.0, 1.0)
PART_CHARTS = {
    "left_eyeball": (0.01, 0.01, 0.18, 0.18),
    "right_eyeball": (0.20, 0.01, 0.37, 0.18),
    "mouth_cavity": (0.40, 0.01, 0.70, 0.18),
}


def _sizes(rows, cols):
    return rows * cols + 1


def _choose_resolution(vertex_count: int):
    """Grid rows, columns and part resolutions giving exactly `vertex_count` vertices."""
    aspect = 1.28  # rows / cols
    best = None
    c0 = int(round(np.sqrt(vertex_count * 0.94 / aspect)))
    for cols in sorted(range(max(24, c0 - 30), c0 + 31), key=lambda c: abs(c - c0)):
        origins, dirs, z, az = _grid_rays(int(round(cols * aspect)), cols)
        # slit duplicate counts depend on the columns only (the slit rows sit at fixed heights)
        row_pts = {}
        for name, zr in (("eye", Z_EYE), ("mouth", Z_MOUTH)):
            o = np.zeros((cols, 3))
            o[:, 1] = 0.012
            o[:, 2] = zr
            row_pts[name] = cast(o, np.stack([np.sin(az), -np.cos(az), np.zeros(cols)], 1), steps=30)
        dup = 0
        for xc, half, key in (
            (EYE_X, EYE_HALF_WIDTH, "eye"),
            (-EYE_X, EYE_HALF_WIDTH, "eye"),
            (0.0, MOUTH_HALF_WIDTH, "mouth"),
        ):
            a, b = _slit_columns(row_pts[key], xc, half)
            dup += b - a - 1
        for eye_rings, eye_segs in ((r, s) for r in range(8, 17) for s in range(12, 29, 2)):
            eyes = 2 * (2 + (eye_rings - 1) * eye_segs)
            for cav_rings in range(6, 13):
                for cav_segs in range(10, 25):
                    rest = vertex_count - 1 - dup - eyes - (2 + (cav_rings - 1) * cav_segs)
                    if rest > 0 and rest % cols == 0:
                        rows = rest // cols
                        score = abs(rows / cols - aspect)
                        if score < 0.12:
                            return rows, cols, (eye_rings, eye_segs), (cav_rings, cav_segs)
                        if best is None or score < best[0]:
                            best = (score, (rows, cols, (eye_rings, eye_segs), (cav_rings, cav_segs)))
    if best is None:
        raise ValueError(f"no head resolution gives exactly {vertex_count} vertices")
    return best[1]


def build_head(vertex_count: int = 10000) -> Head:
    """The rest head with exactly `vertex_count` vertices (at least about 2,000)."""
    rows, cols, (eye_rings, eye_segs), (cav_rings, cav_segs) = _choose_resolution(vertex_count)
    origins, dirs, z_rows, az = _grid_rays(rows, cols)
    grid = cast(origins, dirs).reshape(rows, cols, 3)
    crown = cast(CRANIUM_CENTRE[None], np.array([[0.0, 0.0, 1.0]]))[0]
    verts = [grid.reshape(-1, 3), crown[None]]
    n = rows * cols + 1

    def gid(r, c):
        return r * cols + (c % cols)

    # Slits: the row's vertices strictly between the end columns get a twin for the lower side.
    slits = {}
    eye_row = int(np.argmin(np.abs(z_rows - Z_EYE)))
    mouth_row = int(np.argmin(np.abs(z_rows - Z_MOUTH)))
    for name, row, xc, half in (
        ("left_eye", eye_row, EYE_X, EYE_HALF_WIDTH),
        ("right_eye", eye_row, -EYE_X, EYE_HALF_WIDTH),
        ("mouth", mouth_row, 0.0, MOUTH_HALF_WIDTH),
    ):
        a, b = _slit_columns(grid[row], xc, half)
        cols_inside = np.arange(a + 1, b)
        dup_ids = np.arange(n, n + len(cols_inside))
        verts.append(grid[row, cols_inside])
        n += len(cols_inside)
        slits[name] = Slit(name, row, a, b, dup_ids)
    twin = {}  # grid id on a slit row -> its lower-side twin
    for s in slits.values():
        for k, c in enumerate(range(s.first + 1, s.last)):
            twin[gid(s.row, c)] = int(s.duplicates[k])

    # Skin faces: quads split in two; faces below a slit row take the twins on that row.
    u_cols = np.linspace(0.0, 1.0, cols + 1)
    v_rows = np.linspace(SKIN_CHART[1] + 0.004, SKIN_CHART[3] - 0.02, rows)
    uv_pole = SKIN_CHART[3] - 0.004
    faces, uvs = [], []
    for r in range(rows - 1):
        for c in range(cols):
            a, b, cc, d = gid(r, c), gid(r, c + 1), gid(r + 1, c + 1), gid(r + 1, c)
            # this quad lies above row r: if row r is a slit row, its bottom edge uses nothing special;
            # the quad below a slit row (r + 1 is the slit row) uses the twins on its top edge.
            cc, d = twin.get(cc, cc), twin.get(d, d)
            ua, ub = (u_cols[c], v_rows[r]), (u_cols[c + 1], v_rows[r])
            uc, ud = (u_cols[c + 1], v_rows[r + 1]), (u_cols[c], v_rows[r + 1])
            faces += [(a, b, cc), (a, cc, d)]
            uvs += [(ua, ub, uc), (ua, uc, ud)]
    top = rows - 1
    for c in range(cols):
        faces.append((gid(top, c), gid(top, c + 1), rows * cols))
        uvs.append(
            (
                (u_cols[c], v_rows[top]),
                (u_cols[c + 1], v_rows[top]),
                ((u_cols[c] + u_cols[c + 1]) / 2, uv_pole),
            )
        )
    # The neck's open bottom ring is closed by a fan-free cap: leave it open, as tracked meshes are.

    parts = {"skin": np.arange(n)}
    lower_side = np.zeros(n, bool)
    for s in slits.values():
        lower_side[s.duplicates] = True

    def add_part(name, pv, pf, puv):
        nonlocal n
        u0, v0, u1, v1 = PART_CHARTS[name]
        verts.append(pv)
        faces.extend((pf + n).tolist())
        uvs.extend((np.stack([u0 + puv[..., 0] * (u1 - u0), v0 + puv[..., 1] * (v1 - v0)], -1)).tolist())
        parts[name] = np.arange(n, n + len(pv))
        n += len(pv)

    for name, sx in (("left_eyeball", 1.0), ("right_eyeball", -1.0)):
        pv, pf, puv = _uv_sphere(np.array([sx * EYE_X, EYE_CENTRE_Y, Z_EYE]), EYE_RADIUS, eye_rings, eye_segs)
        add_part(name, pv, pf, puv)
    pv, pf, puv = _uv_sphere(np.zeros(3), 1.0, cav_rings, cav_segs)
    pv = pv * np.array([0.021, 0.016, 0.011]) + np.array([0.0, -0.062, Z_MOUTH - 0.003])
    pf = pf[:, ::-1]  # the cavity is seen from inside: faces point inward
    puv = puv[:, ::-1]
    add_part("mouth_cavity", pv, pf, puv)

    vertices = np.concatenate(verts)
    lower = np.zeros(len(vertices), bool)
    lower[: len(lower_side)] = lower_side
    assert len(vertices) == vertex_count, (len(vertices), vertex_count)
    return Head(
        vertices=vertices,
        faces=np.asarray(faces, np.int32),
        uvs=np.asarray(uvs, np.float32),
        rows=rows,
        cols=cols,
        grid_z=np.concatenate([z_rows, np.full(rows - len(z_rows), np.nan)]),
        slits=slits,
        parts=parts,
        lower_side=lower,
        uv_grid=(u_cols, v_rows),
    )


def face_mask(head: Head, vertex_count: int | None = None):
    """An open face-mask mesh cut from the head's skin: the faces in front of the ears, from the
    chin to the forehead, as one connected piece (its eyes and mouth stay slits). Returns vertices
    (n, 3) float64 and faces (f, 3) int32 renumbered onto them."""
    skin = np.isin(head.faces, head.parts["skin"]).all(1)
    c = head.vertices[head.faces].mean(1)
    keep = skin & (c[:, 1] < -0.035) & (c[:, 2] > -0.115) & (c[:, 2] < 0.075) & (np.abs(c[:, 0]) < 0.065)
    faces = head.faces[keep]
    used, inverse = np.unique(faces, return_inverse=True)
    return head.vertices[used], inverse.reshape(-1, 3).astype(np.int32)

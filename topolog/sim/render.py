"""Vectorised renderer: column ray casting for walls, analytic floor and ceiling, one texel gather.

For a level camera every image column is one horizontal ray, so walls are found by intersecting all
columns with all wall segments at once (a ``(W, N)`` problem). Within a column, a pixel whose ray
rises by ``tan(elevation) = a_i * b_j`` sees the wall at height ``z = h + d_j * a_i * b_j`` when
``0 <= z < wall height``, and otherwise the floor (or ceiling) at the horizontal distance where the
ray meets that plane, which depends on the row and column only through an outer product. Every pixel
thus reduces to an index into one flat table of texels (all wall tiles, the floor and ceiling maps),
and the image is a single gather. Depth comes from the same distances.

Panoramas are equirectangular: column ``j`` looks at azimuth ``yaw + pi - 2 pi (j + 0.5) / W`` (the
centre column looks forward, the left half to the robot's left), row ``i`` at elevation
``pi / 2 - pi (i + 0.5) / H``; their depth is the range along the ray. Perspective depth is the
distance along the optical axis (as a Kinect reports it).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from topolog.errors import ParameterError
from topolog.sim.textures import TEX_H, TEX_W, TextureSpec, make_texture, mip_levels, to_uint8
from topolog.sim.world import World

#: Number of blurred copies per texture (see :func:`topolog.sim.textures.mip_levels`).
MIP_LEVELS = 3
_LOG2_TEX_W = int(np.log2(TEX_W))
#: Largest world map edge in texels: big outdoor worlds get coarser maps instead of more memory.
_MAP_MAX_TEXELS = 2.5e6


@dataclass(frozen=True)
class CameraSpec:
    """The simulated camera.

    Attributes
    ----------
    kind : str
        ``panoramic`` (equirectangular) or ``rgbd`` (perspective).
    width, height : int
    fx, fy, cx, cy : float
        Perspective intrinsics in pixels (ignored for ``panoramic``).
    max_depth : float
        Depth beyond this (metres) is reported invalid (0 in the 16UC1 image).
    min_depth : float
        Depth closer than this is reported invalid (a Kinect sees nothing below ~0.5 m).
    """

    kind: str = "panoramic"
    width: int = 512
    height: int = 256
    fx: float = 525.0
    fy: float = 525.0
    cx: float = 319.5
    cy: float = 239.5
    max_depth: float = 60.0
    min_depth: float = 0.0

    @staticmethod
    def panoramic(width: int = 512, height: int = 256) -> CameraSpec:
        """Equirectangular panorama, default 256x512 (rows x columns)."""
        return CameraSpec("panoramic", width, height, max_depth=60.0)

    @staticmethod
    def rgbd(width: int = 640, height: int = 480) -> CameraSpec:
        """Build a Kinect-like perspective RGB-D camera.

        Parameters
        ----------
        width, height : int
            Image size in pixels; fx = fy = 525 at 640x480, scaled with ``width`` for other sizes,
            and the principal point is the image centre.

        Returns
        -------
        CameraSpec
            A ``rgbd`` camera seeing depth from 0.45 m to 8 m.
        """
        f = 525.0 * width / 640.0
        return CameraSpec("rgbd", width, height, f, f, width / 2 - 0.5, height / 2 - 0.5, 8.0, 0.45)

    @property
    def K(self) -> np.ndarray:
        """``(3, 3) float64`` intrinsics; for a panorama, pixels per radian and the image centre."""
        if self.kind == "panoramic":
            f = self.width / (2 * np.pi)
            return np.array([[f, 0, self.width / 2], [0, f, self.height / 2], [0, 0, 1.0]])
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


class Renderer:
    """Render RGB and depth views of a :class:`World` from a camera on a level robot.

    Parameters
    ----------
    world : World
    camera : CameraSpec
    seed : int
        Seeds the procedural textures (same seed, same texels).
    """

    def __init__(self, world: World, camera: CameraSpec, *, seed: int = 0) -> None:
        if camera.kind not in ("panoramic", "rgbd"):
            raise ParameterError(f"unknown camera {camera.kind!r}; use panoramic or rgbd")
        if not (8 <= camera.width <= 4096 and 8 <= camera.height <= 4096):
            raise ParameterError(f"camera size {camera.width}x{camera.height} is outside 8..4096")
        self.world = world
        self.camera = camera
        self._cam_h = world.camera_height
        self._setup_rays()
        self._setup_walls(seed)
        self._setup_maps(seed)

    # ------------------------------------------------------------------------------ set-up
    def _setup_rays(self) -> None:
        cam = self.camera
        w, h = cam.width, cam.height
        j = np.arange(w) + 0.5
        i = np.arange(h) + 0.5
        if cam.kind == "panoramic":
            self._az = np.pi - 2 * np.pi * j / w
            self._b = np.ones(w)
            a = np.tan(np.pi / 2 - np.pi * i / h)
            self._step = np.full(w, 2 * np.pi / w)
            # Range along the ray = horizontal distance / cos(elevation).
            self._row_depth = np.sqrt(1 + a**2)
            self._col_depth = np.ones(w)
        else:
            xn = (j - cam.cx) / cam.fx
            self._az = -np.arctan(xn)
            self._b = 1 / np.sqrt(1 + xn**2)
            a = -(i - cam.cy) / cam.fy
            self._step = self._b**2 / cam.fx
            # Optical-axis depth = horizontal distance * cos(horizontal angle).
            self._row_depth = np.ones(h)
            self._col_depth = self._b.copy()
        # Keep rays off the exact horizon so floor distances stay finite.
        a = np.where(np.abs(a) < 1e-4, np.where(a < 0, -1e-4, 1e-4), a)
        self._a = a
        self._split = int(np.searchsorted(-a, 0.0))  # rows < split look up, rows >= split look down

    def _setup_walls(self, seed: int) -> None:
        walls = self.world.walls
        seg = np.array([(*w.p0, *w.p1) for w in walls], dtype=np.float64)
        self._p0 = seg[:, :2]
        self._e = seg[:, 2:] - seg[:, :2]
        self._len = np.hypot(self._e[:, 0], self._e[:, 1])
        # A texture coordinate that runs on across the pieces of one split edge.
        self._u0 = seg[:, 0] + seg[:, 1]
        self._wall_h = np.array([w.height for w in walls])
        self._inv_scale = np.array([1.0 / w.texture.scale for w in walls])
        cache: dict[tuple[TextureSpec, int], list[np.ndarray]] = {}
        tiles: list[np.ndarray] = []
        light = np.array([0.45, 0.8])
        light /= np.linalg.norm(light)
        for k, wall in enumerate(walls):
            key = (wall.texture, _spec_seed(wall.texture, seed))
            if key not in cache:
                cache[key] = mip_levels(make_texture(wall.texture, key[1]), MIP_LEVELS)
            nx, ny = -self._e[k, 1] / self._len[k], self._e[k, 0] / self._len[k]
            # Lambert-like shading baked per wall, so walls facing different ways differ in tone.
            shade = 0.7 + 0.3 * abs(nx * light[0] + ny * light[1])
            tiles.extend(to_uint8(t, shade) for t in cache[key])
        self._wall_tiles = tiles

    def _setup_maps(self, seed: int) -> None:
        world = self.world
        x0, y0, x1, y1 = world.bounds(margin=1.0)
        area = (x1 - x0) * (y1 - y0)
        res = max(0.025, float(np.sqrt(area / _MAP_MAX_TEXELS)))
        mw, mh = int(np.ceil((x1 - x0) / res)), int(np.ceil((y1 - y0) / res))
        self._map = (x0, y0, res, mw, mh)
        floor = np.empty((mh, mw, 3), np.float32)
        ceiling = np.empty((mh, mw, 3), np.float32)
        covered = np.zeros((mh, mw), bool)
        sky = TextureSpec("sky", (0.55, 0.7, 0.95), 0.5)
        ground = TextureSpec("concrete", (0.45, 0.47, 0.4), 0.05)
        _paint(floor, ground, (x0, y0, x1, y1), self._map, seed)
        _paint(
            ceiling,
            sky if world.outdoor else TextureSpec("plain"),
            (x0, y0, x1, y1),
            self._map,
            seed,
        )
        covered[:] = not world.outdoor
        for p in world.places:
            _paint(floor, p.floor, p.rect, self._map, seed)
            cx0, cy0, cx1, cy1 = _texel_rect(p.rect, self._map)
            _paint(ceiling, p.ceiling if p.ceiling is not None else sky, p.rect, self._map, seed)
            covered[cy0:cy1, cx0:cx1] = p.ceiling is not None
        self._covered = covered.ravel()
        self._has_sky = not bool(covered.all())
        self._clip_ceiling = bool(any(w.height < world.ceiling_height - 1e-9 for w in world.walls))
        floor_levels = [to_uint8(t) for t in mip_levels(floor, MIP_LEVELS)]
        ceil_levels = [to_uint8(t) for t in mip_levels(ceiling, MIP_LEVELS)]
        parts = [t.reshape(-1, 3) for t in self._wall_tiles]
        n_wall = sum(len(p) for p in parts)
        map_size = mh * mw
        self._floor_off = n_wall + map_size * np.arange(MIP_LEVELS)
        self._ceil_off = n_wall + map_size * (MIP_LEVELS + np.arange(MIP_LEVELS))
        parts += [t.reshape(-1, 3) for t in floor_levels] + [t.reshape(-1, 3) for t in ceil_levels]
        rgb = np.concatenate(parts, axis=0)
        if len(rgb) >= 2**31:
            raise ParameterError(f"world {world.name!r} is too large to render")
        # Packed as one uint32 per texel so the gather moves one word per pixel.
        rgba = np.zeros((len(rgb), 4), np.uint8)
        rgba[:, :3] = rgb
        self._table = rgba.view(np.uint32).ravel()
        self._wall_off = np.arange(len(self.world.walls)) * MIP_LEVELS * TEX_H * TEX_W
        # Per-row mip level of floor/ceiling from the pixel footprint at that row's distance.
        cam = self.camera
        a = self._a
        step = float(np.median(self._step))
        dist_floor = self._cam_h / np.maximum(-a, 1e-4)
        dist_ceil = (world.ceiling_height - self._cam_h) / np.maximum(a, 1e-4)
        # Foreshortening stretches the footprint along the ray by 1 / sin(elevation).
        sin_e = np.abs(a) / np.sqrt(1 + a**2)
        fp_floor = dist_floor * step / np.maximum(sin_e, 0.05) ** 0.5 / res
        fp_ceil = dist_ceil * step / np.maximum(sin_e, 0.05) ** 0.5 / res
        lvl_f = np.clip(np.floor(np.log2(np.maximum(fp_floor, 1e-6))) + 1, 0, MIP_LEVELS - 1)
        lvl_c = np.clip(np.floor(np.log2(np.maximum(fp_ceil, 1e-6))) + 1, 0, MIP_LEVELS - 1)
        lo, hi = self._split, cam.height
        self._floor_row_off = self._floor_off[lvl_f[lo:hi].astype(int)].astype(np.int32)[:, None]
        self._ceil_row_off = self._ceil_off[lvl_c[:lo].astype(int)].astype(np.int32)[:, None]
        self._floor_r = (self._cam_h / -a[lo:hi]).astype(np.float32)
        self._ceil_r = ((world.ceiling_height - self._cam_h) / a[:lo]).astype(np.float32)

    # ------------------------------------------------------------------------------ per frame
    def cast(self, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Intersect every column ray with every wall.

        Parameters
        ----------
        x, y, yaw : float
            Camera position (metres) and heading (radians, counter-clockwise from +x).

        Returns
        -------
        dist : (W,) float64
            Horizontal distance to the nearest wall.
        wall : (W,) int64
            Index into ``world.walls``.
        u : (W,) float64
            Position along the wall, metres.
        """
        theta = yaw + self._az
        dx, dy = np.cos(theta), np.sin(theta)
        qx = self._p0[:, 0] - x
        qy = self._p0[:, 1] - y
        ex, ey = self._e[:, 0], self._e[:, 1]
        denom = np.multiply.outer(dx, ey) - np.multiply.outer(dy, ex)  # (W, N)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / denom
            t = (qx * ey - qy * ex) * inv
            s = (np.multiply.outer(dy, qx) - np.multiply.outer(dx, qy)) * inv
        valid = (t > 1e-6) & (s >= 0.0) & (s <= 1.0)
        t = np.where(valid, t, np.inf)
        wall = np.argmin(t, axis=1)
        cols = np.arange(len(wall))
        dist = t[cols, wall]
        # A ray that escapes (open, unenclosed plan) is treated as a far wall.
        dist = np.where(np.isfinite(dist), dist, 1e3)
        u = s[cols, wall] * self._len[wall] + self._u0[wall]
        return dist, wall, u

    def render(
        self, x: float, y: float, yaw: float, *, depth: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Render one view.

        Parameters
        ----------
        x, y, yaw : float
            Camera position (metres) and heading (radians).
        depth : bool
            Also return the depth image.

        Returns
        -------
        image : (H, W, 3) uint8
            RGB.
        depth : (H, W) float32 or None
            Metres (range for a panorama, optical-axis depth for rgbd); 0 where nothing is seen
            (sky).
        """
        cam = self.camera
        h_cam = self._cam_h
        dist, wall, u = self.cast(x, y, yaw)
        theta = yaw + self._az
        b = self._b
        a = self._a
        split = self._split
        inv_s = self._inv_scale[wall]
        footprint = dist * self._step * inv_s
        level = np.clip(np.floor(np.log2(np.maximum(footprint, 1e-6))) + 1, 0, MIP_LEVELS - 1)
        ui = (u * inv_s).astype(np.int64) & (TEX_W - 1)
        col_base = self._wall_off[wall] + level.astype(np.int64) * (TEX_H * TEX_W) + ui
        k1 = (dist * b * inv_s).astype(np.float32)
        k0 = (h_cam * inv_s).astype(np.float32)
        with np.errstate(invalid="ignore", over="ignore"):
            z = np.multiply.outer(a.astype(np.float32), k1)
            z += k0
            idx = z.astype(np.int32)
        idx &= TEX_H - 1
        idx <<= _LOG2_TEX_W
        idx += col_base.astype(np.int32)
        x0, y0, res, mw, _ = self._map
        cosb = (np.cos(theta) / b / res).astype(np.float32)
        sinb = (np.sin(theta) / b / res).astype(np.float32)
        ox, oy = np.float32((x - x0) / res), np.float32((y - y0) / res)
        db = (dist * b).astype(np.float32)
        ceil_mask = None
        with np.errstate(invalid="ignore", over="ignore"):
            # Floor: rows below the horizon, where the floor point is nearer than the wall.
            rf = self._floor_r
            fmask = rf[:, None] < db[None, :]
            fi = self._map_index(rf, cosb, sinb, ox, oy, mw)
            fi += self._floor_row_off
            np.copyto(idx[split:], fi, where=fmask)
            # Ceiling / sky: rows above the horizon, above the top of the wall hit.
            rc = self._ceil_r
            top = ((self._wall_h[wall] - h_cam) / np.maximum(dist, 1e-6) / b).astype(np.float32)
            cmask = a[:split, None].astype(np.float32) > top[None, :]
            ci = self._map_index(rc, cosb, sinb, ox, oy, mw, self._clip_ceiling)
            if depth and self._has_sky:
                ceil_mask = cmask & np.take(self._covered, ci, mode="clip")
            ci += self._ceil_row_off
            np.copyto(idx[:split], ci, where=cmask)
        # np.take, not self._table[idx]: a 2-D fancy index goes through numpy's general index
        # iterator, ~0.15 ms slower per 256x512 frame for the same texels.
        rgba = np.take(self._table, idx).view(np.uint8).reshape(cam.height, cam.width, 4)
        image = cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)
        if not depth:
            return image, None
        dep = np.multiply.outer(
            self._row_depth.astype(np.float32), (dist * self._col_depth).astype(np.float32)
        )
        rowf = self._row_depth.astype(np.float32)
        colf = (self._col_depth / b).astype(np.float32)
        np.copyto(dep[split:], np.multiply.outer(rf * rowf[split:], colf), where=fmask)
        cdep = np.multiply.outer(rc * rowf[:split], colf)
        if ceil_mask is not None:
            cdep[cmask & ~ceil_mask] = 0.0
        np.copyto(dep[:split], cdep, where=cmask)
        return image, dep

    def _map_index(
        self,
        r: np.ndarray,
        cosb: np.ndarray,
        sinb: np.ndarray,
        ox: np.float32,
        oy: np.float32,
        mw: int,
        clip: bool = False,
    ) -> np.ndarray:
        """Return the flat floor/ceiling map index of the plane point seen by each pixel.

        Parameters
        ----------
        r : (R,) float32
            Per image row, the horizontal distance to the floor or ceiling plane point it sees.
        cosb, sinb : (C,) float32
            Per image column, the ray direction scaled to map texels per unit of ``r``.
        ox, oy : float32
            The camera position in map texels.
        mw : int
            Map width in texels (the row stride of the flat map).
        clip : bool
            Clamp the points to the map's edge (for ceiling points beyond a low wall).

        Returns
        -------
        (R, C) int32
            ``row * mw + column`` of each pixel's map texel.
        """
        fx = np.multiply.outer(r, cosb)
        fx += ox
        fy = np.multiply.outer(r, sinb)
        fy += oy
        if clip:
            # Over a wall lower than the ceiling plane the ray meets that plane beyond the wall,
            # possibly off the map: clamp to the map's edge (open sky there anyway).
            _, _, _, _, mh = self._map
            np.clip(fx, 0, mw - 1, out=fx)
            np.clip(fy, 0, mh - 1, out=fy)
        ix = fx.astype(np.int32)
        iy = fy.astype(np.int32)
        iy *= mw
        iy += ix
        return iy


def _spec_seed(spec: TextureSpec, seed: int) -> int:
    """Return a stable per-texture seed, so the same spec gets the same texels wherever used.

    Parameters
    ----------
    spec : TextureSpec
        The texture; its kind, colour, scale and parameters all enter the seed.
    seed : int
        The world's seed.

    Returns
    -------
    int
        A hash below ``2**61 - 1``, the same across runs (unlike :func:`hash` of a string).
    """
    text = f"{spec.kind}|{spec.color}|{spec.scale}|{sorted(spec.params.items())}|{seed}"
    h = 0
    for ch in text.encode():
        h = (h * 1_000_003 + ch) % (2**61 - 1)
    return h


def _texel_rect(
    rect: tuple[float, float, float, float], grid: tuple[float, float, float, int, int]
) -> tuple[int, int, int, int]:
    x0, y0, res, mw, mh = grid
    cx0 = int(np.clip(np.floor((rect[0] - x0) / res), 0, mw))
    cx1 = int(np.clip(np.ceil((rect[2] - x0) / res), 0, mw))
    cy0 = int(np.clip(np.floor((rect[1] - y0) / res), 0, mh))
    cy1 = int(np.clip(np.ceil((rect[3] - y0) / res), 0, mh))
    return cx0, cy0, cx1, cy1


def _paint(
    target: np.ndarray,
    spec: TextureSpec,
    rect: tuple[float, float, float, float],
    grid: tuple[float, float, float, int, int],
    seed: int,
) -> None:
    """Fill the map texels inside ``rect`` with ``spec``, tiled at its own scale in world metres.

    Parameters
    ----------
    target : (H, W, 3) float32
        The floor or ceiling map, painted in place.
    spec : TextureSpec
        The texture to tile.
    rect : tuple of float
        ``(x0, y0, x1, y1)`` in world metres.
    grid : tuple
        The map's ``(x0, y0, resolution, width, height)``: origin and metres per texel, size in
        texels.
    seed : int
        The world's seed (see :func:`_spec_seed`).
    """
    x0, y0, res, _, _ = grid
    cx0, cy0, cx1, cy1 = _texel_rect(rect, grid)
    if cx1 <= cx0 or cy1 <= cy0:
        return
    tile = make_texture(spec, _spec_seed(spec, seed))
    wx = x0 + (np.arange(cx0, cx1) + 0.5) * res
    wy = y0 + (np.arange(cy0, cy1) + 0.5) * res
    tu = (np.floor(wx / spec.scale).astype(np.int64)) % TEX_W
    tv = (np.floor(wy / spec.scale).astype(np.int64)) % TEX_H
    target[cy0:cy1, cx0:cx1] = tile[tv[:, None], tu[None, :]]

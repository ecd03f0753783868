"""Terrain grid in the ``map`` frame and its queries.

The map is a regular grid of square cells in ENU metres.  Cell ``[iy, ix]`` covers
``x in [x0 + ix*res, x0 + (ix+1)*res)`` and ``y in [y0 + iy*res, y0 + (iy+1)*res)`` where
``(x0, y0) = origin_xy`` is the map's south-west corner.  Each cell has an elevation (m), a
tree-cover flag (the ground cannot be seen from the air) and an obstacle flag (impassable for
the lost person and for UGVs).  Outside the grid the world is flat, open and traversable, so
that a query never fails; scenarios make the map large enough for the search.

Speed factors multiply a nominal flat-ground speed:

* the lost person walks by **Tobler's hiking function** (Tobler 1993),
  ``W(s) = 6 exp(-3.5 |s + 0.05|)`` km/h for slope ``s = dh/dx`` along the heading, normalised
  so that flat ground gives 1 (so about 1.19 at its optimum, a 5 % downhill), times
  :data:`FOREST_WALK_FACTOR` under tree cover;
* a UGV (paper eq. 17: speed depends on position and heading) keeps its full speed on level
  ground and gentle descents and slows exponentially uphill, ``exp(-UGV_UPHILL_K s)`` for
  ``s > 0``, and on steep descents past :data:`UGV_SAFE_DESCENT`; for the same steepness uphill
  is always slower than downhill.

All queries are vectorised: ``xy`` is an array of shape ``(..., 2)`` and the results have shape
``(...)``.
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

#: Walking-speed factor under tree cover (a project choice: Tobler's own off-path factor is
#: 0.6 against a trail; we treat all of the map as trail-less and charge forest a further 20 %).
FOREST_WALK_FACTOR = 0.8
#: Exponential uphill slow-down of the UGVs per unit slope.
UGV_UPHILL_K = 4.0
#: Descents steeper than this (as a negative slope magnitude) slow the UGVs too.
UGV_SAFE_DESCENT = 0.15
#: Exponential slow-down per unit slope past the safe descent.
UGV_DOWNHILL_K = 2.0
#: Slowest factor a UGV is given, so that travel times stay finite on steep ground.
UGV_MIN_FACTOR = 0.05

_TOBLER_FLAT = math.exp(-3.5 * 0.05)


def tobler_factor(slope):
    """Tobler's hiking function normalised to 1 on flat ground; ``slope`` is dh/dx."""
    return np.exp(-3.5 * np.abs(np.asarray(slope, dtype=float) + 0.05)) / _TOBLER_FLAT


def ugv_slope_factor(slope):
    """UGV speed factor for the slope along its heading (positive is uphill)."""
    s = np.asarray(slope, dtype=float)
    up = np.exp(-UGV_UPHILL_K * np.maximum(s, 0.0))
    down = np.exp(-UGV_DOWNHILL_K * np.maximum(-s - UGV_SAFE_DESCENT, 0.0))
    return np.maximum(up * down, UGV_MIN_FACTOR)


class TerrainError(ValueError):
    """A terrain file or array that cannot be used; the message is one line."""


@dataclass(eq=False)
class Terrain:
    """Elevation, tree cover and obstacles on a regular grid (see the module docstring)."""

    origin_xy: tuple[float, float]
    resolution_m: float
    elevation_m: np.ndarray  # (ny, nx) float64, metres
    trees: np.ndarray  # (ny, nx) bool, True where the ground is hidden from the air
    obstacles: np.ndarray  # (ny, nx) bool, True where impassable

    def __post_init__(self):
        self.elevation_m = np.ascontiguousarray(self.elevation_m, dtype=float)
        self.trees = np.ascontiguousarray(self.trees, dtype=bool)
        self.obstacles = np.ascontiguousarray(self.obstacles, dtype=bool)
        if self.elevation_m.ndim != 2:
            raise TerrainError(f'elevation_m: must be 2-D, got shape {self.elevation_m.shape}')
        for name in ('trees', 'obstacles'):
            if getattr(self, name).shape != self.elevation_m.shape:
                raise TerrainError(f'{name}: shape {getattr(self, name).shape} differs from '
                                   f'elevation_m {self.elevation_m.shape}')
        if not np.all(np.isfinite(self.elevation_m)):
            raise TerrainError('elevation_m: contains NaN or infinite values')
        if not (self.resolution_m > 0 and math.isfinite(self.resolution_m)):
            raise TerrainError(f'resolution_m: must be positive, got {self.resolution_m!r}')
        self.origin_xy = (float(self.origin_xy[0]), float(self.origin_xy[1]))
        gy, gx = np.gradient(self.elevation_m, self.resolution_m)
        self._grad = np.stack([gx, gy], axis=-1)  # (ny, nx, 2): dh/dx, dh/dy
        self._gx = np.ascontiguousarray(gx).ravel()  # flat copies for fast gathers
        self._gy = np.ascontiguousarray(gy).ravel()
        # writable flat copies (the compiled loops take them; numba compiles read-only arrays
        # apart)
        self._trees_flat = np.array(self.trees.reshape(-1))
        self._obstacles_flat = np.array(self.obstacles.reshape(-1))
        self.is_flat = bool(not self.trees.any() and not self.obstacles.any()
                            and np.ptp(self.elevation_m) == 0.0)
        self.has_trees = bool(self.trees.any())
        self.has_obstacles = bool(self.obstacles.any())

    # ---------------------------------------------------------------- geometry
    @property
    def shape(self) -> tuple[int, int]:
        return self.elevation_m.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the grid in metres."""
        ny, nx = self.shape
        x0, y0 = self.origin_xy
        return (x0, x0 + nx * self.resolution_m, y0, y0 + ny * self.resolution_m)

    def cell_index(self, xy):
        """Cell indices ``(iy, ix)`` of points and a mask of those inside the grid.

        Indices of outside points are clipped to the border (use the mask)."""
        xy = np.asarray(xy, dtype=float)
        ny, nx = self.shape
        fx = np.floor((xy[..., 0] - self.origin_xy[0]) / self.resolution_m)
        fy = np.floor((xy[..., 1] - self.origin_xy[1]) / self.resolution_m)
        inside = (fx >= 0) & (fx < nx) & (fy >= 0) & (fy < ny)
        # fmax/fmin (unlike clip) send NaN to the border too
        ix = np.fmin(np.fmax(fx, 0), nx - 1).astype(np.intp)
        iy = np.fmin(np.fmax(fy, 0), ny - 1).astype(np.intp)
        return iy, ix, inside

    def cell_centres(self):
        """Arrays ``(xs, ys)`` of cell-centre coordinates, shapes ``(nx,)`` and ``(ny,)``."""
        ny, nx = self.shape
        r = self.resolution_m
        return (self.origin_xy[0] + (np.arange(nx) + 0.5) * r,
                self.origin_xy[1] + (np.arange(ny) + 0.5) * r)

    # ---------------------------------------------------------------- queries
    def elevation(self, xy):
        """Elevation (m), bilinear between cell centres, edge values outside."""
        xy = np.asarray(xy, dtype=float)
        ny, nx = self.shape
        u = (xy[..., 0] - self.origin_xy[0]) / self.resolution_m - 0.5
        v = (xy[..., 1] - self.origin_xy[1]) / self.resolution_m - 0.5
        u = np.clip(u, 0, nx - 1)
        v = np.clip(v, 0, ny - 1)
        i0 = np.minimum(np.floor(u).astype(np.intp), max(nx - 2, 0))
        j0 = np.minimum(np.floor(v).astype(np.intp), max(ny - 2, 0))
        i1 = np.minimum(i0 + 1, nx - 1)
        j1 = np.minimum(j0 + 1, ny - 1)
        fu = u - i0
        fv = v - j0
        e = self.elevation_m
        return ((1 - fu) * (1 - fv) * e[j0, i0] + fu * (1 - fv) * e[j0, i1]
                + (1 - fu) * fv * e[j1, i0] + fu * fv * e[j1, i1])

    def gradient(self, xy):
        """``(dh/dx, dh/dy)`` of the cell holding each point, shape ``(..., 2)``; 0 outside."""
        return self._gradient_at(*self.cell_index(xy))

    def _gradient_at(self, iy, ix, inside):
        return np.where(inside[..., None], self._grad[iy, ix], 0.0)

    def _traversable_at(self, iy, ix, inside):
        return ~(self.obstacles[iy, ix] & inside)

    def slope_along(self, xy, heading_rad):
        """Slope dh/ds along ``heading_rad`` (counter-clockwise from +x); positive is uphill."""
        return self._slope(self.gradient(xy), heading_rad)

    @staticmethod
    def _slope(grad, heading_rad):
        h = np.asarray(heading_rad, dtype=float)
        return grad[..., 0] * np.cos(h) + grad[..., 1] * np.sin(h)

    def traversable(self, xy):
        """True where the lost person and UGVs may go (not an obstacle cell)."""
        return self._traversable_at(*self.cell_index(xy))

    def under_trees(self, xy):
        iy, ix, inside = self.cell_index(xy)
        return self.trees[iy, ix] & inside

    def visible_from_air(self, xy):
        """True where a UAV can see the ground (no tree cover)."""
        return ~self.under_trees(xy)

    def walk_speed_factor(self, xy, heading_rad):
        """Lost person's speed factor: Tobler on the local slope, slower under trees."""
        h = np.asarray(heading_rad, dtype=float)
        iy, ix, inside = self.cell_index(xy)
        return self.walk_factor_cells(iy, ix, inside, np.cos(h), np.sin(h))

    def walk_factor_cells(self, iy, ix, inside, cos_h, sin_h):
        """:meth:`walk_speed_factor` for points already located by :meth:`cell_index`
        (the lost-person simulation calls it once per walked cell)."""
        cell = iy * self.shape[1] + ix
        slope = self._gx.take(cell) * cos_h + self._gy.take(cell) * sin_h
        slope = np.where(inside, slope, 0.0)
        f = tobler_factor(slope)
        if not self.has_trees:
            return f
        return np.where(self._trees_flat.take(cell) & inside, f * FOREST_WALK_FACTOR, f)

    def ugv_speed_factor(self, xy, heading_rad):
        """UGV speed factor from the slope along its heading (eq. 17); 0 inside obstacles."""
        return self.ugv_speed_factors(xy, [heading_rad])[0]

    def ugv_speed_factors(self, xy, headings_rad):
        """:meth:`ugv_speed_factor` of the points ``xy`` along each of ``headings_rad``, with
        one look-up of their cells for all: a list of arrays of shape ``xy.shape[:-1]``."""
        cells = self.cell_index(xy)
        g, ok = self._gradient_at(*cells), self._traversable_at(*cells)
        return [np.where(ok, ugv_slope_factor(self._slope(g, h)), 0.0) for h in headings_rad]

    # ---------------------------------------------------------------- construction and files
    @staticmethod
    def square_grid(size_m: float, resolution_m: float, centre_xy=(0.0, 0.0)):
        """``(origin_xy, n)`` of the ``n x n`` grid of side about ``size_m`` centred on
        ``centre_xy`` that the flat, generated and geotiff kinds use."""
        n = max(1, int(round(size_m / resolution_m)))
        half = n * resolution_m / 2
        return (centre_xy[0] - half, centre_xy[1] - half), n

    @classmethod
    def flat(cls, size_m: float = 16000.0, resolution_m: float = 20.0,
             centre_xy=(0.0, 0.0)) -> 'Terrain':
        origin, n = cls.square_grid(size_m, resolution_m, centre_xy)
        z = np.zeros((n, n))
        return cls(origin, resolution_m, z, np.zeros((n, n), bool), np.zeros((n, n), bool))

    def save(self, path) -> Path:
        """Write ``path`` (.npz arrays) and its metadata beside it (same stem, .yaml)."""
        path = Path(path).with_suffix('.npz')
        np.savez_compressed(path, elevation_m=self.elevation_m, trees=self.trees,
                            obstacles=self.obstacles)
        meta = {'frame_id': 'map', 'origin_xy': list(self.origin_xy),
                'resolution_m': float(self.resolution_m), 'shape': list(self.shape),
                'arrays': str(path.name)}
        path.with_suffix('.yaml').write_text(yaml.safe_dump(meta, sort_keys=False))
        return path

    @classmethod
    def load(cls, path) -> 'Terrain':
        path = Path(path)
        npz = path.with_suffix('.npz')
        meta_p = path.with_suffix('.yaml')
        for p in (npz, meta_p):
            if not p.is_file():
                raise TerrainError(f'{p}: no such file')
        try:
            meta = yaml.safe_load(meta_p.read_text())
        except yaml.YAMLError:
            raise TerrainError(f'{meta_p}: not valid YAML') from None
        if not isinstance(meta, dict):
            raise TerrainError(f'{meta_p}: must be a mapping')
        for key in ('origin_xy', 'resolution_m'):
            if key not in meta:
                raise TerrainError(f'{meta_p}: {key}: missing')
        if meta.get('frame_id', 'map') != 'map':
            raise TerrainError(f'{meta_p}: frame_id: must be map, got {meta["frame_id"]!r}')
        o = meta['origin_xy']
        if (not isinstance(o, (list, tuple)) or len(o) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           and math.isfinite(v) for v in o)):
            raise TerrainError(f'{meta_p}: origin_xy: must be [x, y], got {o!r}')
        res = meta['resolution_m']
        if isinstance(res, bool) or not isinstance(res, (int, float)) or not res > 0 \
                or not math.isfinite(res):
            raise TerrainError(f'{meta_p}: resolution_m: must be a positive number, '
                               f'got {res!r}')
        try:
            shapes = _npz_shapes(npz)
        except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
            raise TerrainError(f'{npz}: not a terrain array file '
                               f'({exc.__class__.__name__})') from None
        from wisar_msgs_py.scenario import LIMITS
        for name, shp in shapes.items():
            cells = int(np.prod(shp)) if shp else 1
            if cells > LIMITS.grid_cells or any(n > LIMITS.grid_side_cells for n in shp):
                raise TerrainError(f'terrain.path: {npz.name}: {name} has {" x ".join(map(str, shp))} '
                                   f'cells, more than the limit of {LIMITS.grid_cells:,} '
                                   f'({LIMITS.grid_side_cells:,} a side)')
        try:
            with np.load(npz) as data:
                arrays = {k: data[k] for k in ('elevation_m', 'trees', 'obstacles')}
        except KeyError as exc:
            raise TerrainError(f'{npz}: array {exc} missing') from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise TerrainError(f'{npz}: not a terrain array file '
                               f'({exc.__class__.__name__})') from None
        shape = meta.get('shape')
        if shape is not None and list(shape) != list(arrays['elevation_m'].shape):
            raise TerrainError(f'{meta_p}: shape: {list(shape)} differs from the arrays '
                               f'{list(arrays["elevation_m"].shape)}')
        return cls((float(o[0]), float(o[1])), float(res), **arrays)


def _npz_shapes(npz) -> dict:
    """The shape of every array of an ``.npz`` file, read from the headers alone (nothing is
    loaded, so an oversized file is refused before it costs memory)."""
    out = {}
    with zipfile.ZipFile(npz) as z:
        for info in z.infolist():
            if not info.filename.endswith('.npy'):
                continue
            with z.open(info) as f:
                version = np.lib.format.read_magic(f)
                read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                        else np.lib.format.read_array_header_2_0)
                out[info.filename[:-4]] = tuple(read(f)[0])
    return out


def generate_terrain(spec, rng: np.random.Generator, centre_xy=(0.0, 0.0)) -> Terrain:
    """Seeded wilderness like the paper's Fig. 11: smooth relief, stands of trees, blobs.

    ``spec`` is a :class:`wisar_msgs_py.scenario.TerrainSpec` of kind ``generated``.  The area
    within ``3 * obstacle_radius_m`` of ``centre_xy`` (the LKP) is kept free of obstacles and
    trees so that the search starts in the open.
    """
    from scipy import ndimage

    res = spec.resolution_m
    n = max(8, int(round(spec.size_m / res)))
    half = n * res / 2
    origin = (centre_xy[0] - half, centre_xy[1] - half)

    def smooth_field(scale_m):
        # White noise through a Gaussian of standard deviation scale_m, applied in Fourier
        # space (the same as a wrap-mode Gaussian filter, at any scale in O(n^2 log n)).
        f = np.fft.rfft2(rng.standard_normal((n, n)))
        f = ndimage.fourier_gaussian(f, sigma=max(scale_m / res, 0.5), n=n, axis=-1)
        f = np.fft.irfft2(f, s=(n, n))
        return (f - f.mean()) / (f.std() + 1e-12)

    relief = smooth_field(spec.relief_scale_m)
    relief = (relief - relief.min()) / max(np.ptp(relief), 1e-12) * spec.relief_m

    xs = origin[0] + (np.arange(n) + 0.5) * res
    ys = origin[1] + (np.arange(n) + 0.5) * res
    dist = np.hypot(xs[None, :] - centre_xy[0], ys[:, None] - centre_xy[1])
    clear = dist < 3.0 * spec.obstacle_radius_m

    trees = np.zeros((n, n), bool)
    if spec.tree_fraction > 0:
        cover = smooth_field(spec.tree_scale_m)
        trees = cover > np.quantile(cover, 1.0 - spec.tree_fraction)
        trees &= ~clear

    obstacles = np.zeros((n, n), bool)
    placed = 0
    R = spec.obstacle_radius_m
    for _ in range(spec.obstacle_count * 50):
        if placed >= spec.obstacle_count:
            break
        c = rng.uniform(-0.6 * half, 0.6 * half, size=2) + np.asarray(centre_xy)
        if math.hypot(c[0] - centre_xy[0], c[1] - centre_xy[1]) < 4 * R:
            continue
        for _ in range(int(rng.integers(3, 7))):  # a blob is a cluster of overlapping disks
            off = rng.normal(0.0, 0.6 * R, size=2)
            r = R * rng.uniform(0.4, 0.9)
            cx, cy = c[0] + off[0], c[1] + off[1]
            i0 = max(0, int(np.searchsorted(xs, cx - r)))
            i1 = int(np.searchsorted(xs, cx + r))
            j0 = max(0, int(np.searchsorted(ys, cy - r)))
            j1 = int(np.searchsorted(ys, cy + r))
            if i1 > i0 and j1 > j0:
                obstacles[j0:j1, i0:i1] |= np.hypot(xs[None, i0:i1] - cx,
                                                    ys[j0:j1, None] - cy) < r
        placed += 1
    obstacles &= ~clear
    trees &= ~obstacles
    return Terrain(origin, res, relief, trees, obstacles)


def check_ground_starts(terrain: Terrain, scenario) -> None:
    """Refuse, with one line naming the fleet and the vehicle, a UGV whose start is inside an
    obstacle of ``terrain`` (a generated terrain keeps only the LKP's surroundings clear):
    it could never move."""
    ugvs = tuple(scenario.team.ugvs)
    if not ugvs:
        return
    xy = np.array([v.start for v in ugvs], float).reshape(-1, 2)
    bad = np.flatnonzero(~np.asarray(terrain.traversable(xy), bool))
    if bad.size:
        v = ugvs[int(bad[0])]
        raise TerrainError(f'team.ugvs: {v.name} starts at ({v.start[0]:.1f}, '
                           f'{v.start[1]:.1f}), inside an obstacle of the terrain; move its '
                           f'start to open ground')


def terrain_from_spec(spec, seed: int, centre_xy=(0.0, 0.0)) -> Terrain:
    """Build the terrain a scenario describes (``spec``: a ``TerrainSpec``).

    A geo-referenced scenario's ``trees`` and ``obstacles`` layers (``spec.trees``,
    ``spec.obstacles``) are read onto the grid of whichever kind built it
    (:func:`wisar_msgs_py.geo.apply_layers`)."""
    if spec.kind == 'flat':
        terrain = Terrain.flat(spec.size_m, spec.resolution_m, centre_xy)
    elif spec.kind == 'generated':
        tseed = spec.seed if spec.seed is not None else seed
        terrain = generate_terrain(spec, np.random.default_rng(tseed), centre_xy)
    elif spec.kind == 'file':
        terrain = Terrain.load(spec.path)
    elif spec.kind == 'geotiff':
        from wisar_msgs_py.geo import geotiff_terrain
        terrain = geotiff_terrain(spec)
    else:
        raise TerrainError(f'terrain.kind: unknown kind {spec.kind!r}')
    if getattr(spec, 'trees', None) is not None or getattr(spec, 'obstacles', None) is not None:
        from wisar_msgs_py.geo import apply_layers
        terrain = apply_layers(terrain, spec)
    return terrain

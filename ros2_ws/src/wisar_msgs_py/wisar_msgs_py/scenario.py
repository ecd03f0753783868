"""Scenario files: the YAML format every tool of the project reads, and its validation.

A scenario describes one search: the lost person's motion model, the terrain, the team and
the method.  ``load_scenario`` accepts either the name of a shipped scenario (``table1``,
``table3``, ``example1`` ... see ``scenario_names()``) or a path to a YAML file, and returns a
frozen :class:`Scenario`.  Anything wrong in the file is refused with a :class:`ScenarioError`
whose message is one line naming the key and the problem, for example::

    my.yaml: team.uavs.speed_mps: must be positive, got -3.0

The format is documented in the README (section "Scenario files").  All lengths are metres,
all times seconds since the target left the last known position (LKP), all angles radians,
positions ``[x, y]`` in the ENU ``map`` frame.

A *geo-referenced* scenario gives the LKP as ``{lat, lon}`` (WGS84 degrees): the ``map``
frame's origin is then the LKP, every other position may be written ``[x, y]`` or
``{lat, lon}``, and the terrain may come from a GeoTIFF (``terrain: {kind: geotiff}``) with
``trees`` and ``obstacles`` layers (see :mod:`wisar_msgs_py.geo` and docs/geo.md).
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import yaml

from wisar_msgs_py.geo import GeoOrigin

METHODS = ('proposed', 'am1', 'am2', 'proposed_plus')
TERRAIN_KINDS = ('flat', 'generated', 'file', 'geotiff')
#: Default flight altitude of the UAVs above their take-off point (m).
UAV_ALTITUDE_M = 60.0


class ScenarioError(ValueError):
    """A scenario file or value that cannot be used; the message is one line."""


@dataclass(frozen=True)
class Limits:
    """What one scenario may ask of this machine (2 cores, tens of GiB): every setting that
    scales memory or time is checked against these before anything is built, so an
    oversized scenario is refused with one line naming the key and the limit instead of
    failing half-way (a numpy allocation of hundreds of GiB, or hours of work).

    ``steps``: control steps of a search, ``(end_s - start_s) / step_s``; ``curve_cells``:
    the iso-probability table, times ``end_s / curves.dt_s + 1`` x percentiles x bearings
    (8 bytes each); ``curve_walk_values``: the Monte Carlo's sampled positions, samples x
    curve times (16 bytes each); ``grid_cells``: terrain cells (``(size_m /
    resolution_m)^2``); ``grid_side_cells``: cells along one side."""

    steps: int = 200_000
    curve_samples: int = 200_000
    curve_bearings: int = 3600
    curve_percentiles: int = 1001
    curve_cells: int = 150_000_000
    curve_walk_values: int = 200_000_000
    grid_cells: int = 16_000_000
    grid_side_cells: int = 4000
    false_targets: int = 100
    vehicles_per_fleet: int = 200


#: The limits every scenario is checked against (documented in the README).
LIMITS = Limits()


@dataclass(frozen=True)
class MotionModel:
    """Parameters of the lost-person random walk (paper eq. 1)."""

    speed_mean_mps: float = 0.7
    speed_std_mps: float = 0.23
    sigma_theta_rad: float = math.pi / 3
    d_max_m: float = 100.0

    @property
    def speed_max_mps(self) -> float:
        """Speed the planners treat as the fastest target (mean + 3 standard deviations)."""
        return self.speed_mean_mps + 3.0 * self.speed_std_mps


@dataclass(frozen=True)
class TargetSpec:
    """The true and false targets of a scenario."""

    model: MotionModel = field(default_factory=MotionModel)
    true_count: int = 1
    false_count: int = 0
    start: tuple[float, float] | None = None  # default: the LKP


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle. ``name`` is its namespace without the slash: ``uav_1``, ``ugv_3``."""

    name: str
    kind: str  # 'uav' or 'ugv'
    index: int  # 1-based, as in the paper's labels
    speed_mps: float
    radius_m: float
    start: tuple[float, float]
    #: UAVs: flight altitude above the take-off point (m), as the exported missions fly it.
    altitude_m: float | None = None


@dataclass(frozen=True)
class TeamSpec:
    uavs: tuple[VehicleSpec, ...]
    ugvs: tuple[VehicleSpec, ...]
    #: Fixed UAV percentile ranges, one ``(start_pct, end_pct)`` per UAV; None: planned.
    uav_ranges_pct: tuple[tuple[float, float], ...] | None = None
    #: Fixed UGV curves (percentiles) and how many UGVs ride each; None: planned.
    ugv_curves_pct: tuple[float, ...] | None = None
    ugv_per_curve: tuple[int, ...] | None = None

    @property
    def vehicles(self) -> tuple[VehicleSpec, ...]:
        return self.uavs + self.ugvs


@dataclass(frozen=True)
class TreesSpec:
    """Tree cover from a land-cover raster: the classes in ``values`` are under trees."""

    path: str
    values: tuple[int, ...] = (10,)  # 10: ESA WorldCover's "tree cover"


@dataclass(frozen=True)
class ObstaclesSpec:
    """Impassable areas from a GeoJSON file of polygons and lines (lon/lat)."""

    path: str


@dataclass(frozen=True)
class TerrainSpec:
    """How to build the terrain. ``kind`` is flat, generated, file or geotiff."""

    kind: str = 'flat'
    size_m: float = 16000.0  # side of the square map, centred on the LKP
    resolution_m: float = 20.0
    seed: int | None = None  # generated: default is the scenario seed
    relief_m: float = 120.0  # generated: peak-to-peak elevation
    relief_scale_m: float = 1500.0  # generated: correlation length of the relief
    tree_fraction: float = 0.15  # generated: share of the map under tree cover
    tree_scale_m: float = 250.0  # generated: size of tree stands
    obstacle_count: int = 6  # generated: number of impassable blobs
    obstacle_radius_m: float = 150.0  # generated: typical blob radius
    path: str | None = None  # file: terrain .npz (with its .yaml metadata beside it);
    #                          geotiff: the elevation raster
    fill_nodata: bool = False  # geotiff: fill nodata holes from the nearest valid cells
    # Set from the scenario's other keys, not written under terrain:
    geo: GeoOrigin | None = None  # lkp: {lat, lon}
    trees: TreesSpec | None = None  # top-level trees:
    obstacles: ObstaclesSpec | None = None  # top-level obstacles:


@dataclass(frozen=True)
class CurveSpec:
    """Monte Carlo resolution of the iso-probability curves."""

    samples: int = 20000
    bearings: int = 360
    percentiles: int = 101
    dt_s: float = 60.0
    #: Share of the samples pooled for each bearing (a circular window of the nearest ones).
    pool_pct: float = 5.0
    #: Standard deviation of the Gaussian smoothing across bearing, degrees (0: none).
    smooth_deg: float = 3.0


@dataclass(frozen=True)
class Clue:
    """A clue found during the search: the target was at ``position`` at ``t_s - age_s``."""

    t_s: float
    position: tuple[float, float]
    age_s: float = 0.0


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int
    start_s: float
    end_s: float
    lkp: tuple[float, float]
    target: TargetSpec
    terrain: TerrainSpec
    team: TeamSpec
    method: str = 'proposed'
    step_s: float = 1.0
    sweep_ugv_radius_m: tuple[float, ...] = ()
    curves: CurveSpec = field(default_factory=CurveSpec)
    clues: tuple[Clue, ...] = ()
    description: str = ''
    source: str = ''  # file it came from, for messages
    #: When the target left the LKP (UTC), for the absolute times of exports; None: unknown.
    lkp_utc: datetime.datetime | None = None

    @property
    def geo(self) -> GeoOrigin | None:
        """The LKP on the earth when the scenario is geo-referenced (``lkp: {lat, lon}``)."""
        return self.terrain.geo

    def with_ugv_radius(self, radius_m: float) -> 'Scenario':
        """The same scenario with every UGV's detection radius set to ``radius_m``."""
        ugvs = tuple(dataclasses.replace(v, radius_m=float(radius_m)) for v in self.team.ugvs)
        return dataclasses.replace(self, team=dataclasses.replace(self.team, ugvs=ugvs))

    def with_method(self, method: str) -> 'Scenario':
        if method not in METHODS:
            raise ScenarioError(f'method: must be one of {", ".join(METHODS)}, got {method!r}')
        return dataclasses.replace(self, method=method)


# --------------------------------------------------------------------------------------------
# Loading and validation


class _Reader:
    """Walks a parsed YAML mapping, checking every key; errors name the dotted key."""

    def __init__(self, source: str):
        self.source = source
        self.geo: GeoOrigin | None = None  # set once lkp: {lat, lon} is read

    def fail(self, key: str, problem: str):
        raise ScenarioError(f'{self.source}: {key}: {problem}')

    def mapping(self, value: Any, key: str, allowed: tuple[str, ...]) -> dict:
        if not isinstance(value, Mapping):
            self.fail(key or 'top level', f'must be a mapping, got {_tname(value)}')
        for k in value:
            if not isinstance(k, str):
                self.fail(key or 'top level', f'keys must be strings, got {k!r}')
            if k not in allowed:
                where = f'{key}.{k}' if key else k
                self.fail(where, f'unknown key (allowed: {", ".join(allowed)})')
        return dict(value)

    def number(self, d: Mapping, key: str, name: str, default: Any = ..., **checks):
        full = f'{key}.{name}' if key else name
        if name not in d:
            if default is ...:
                self.fail(full, 'missing')
            return default
        return self.number_value(d[name], full, **checks)

    def number_value(self, v: Any, full: str, *, positive=False, nonneg=False, integer=False,
                     minimum=None, maximum=None):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(full, f'must be a number, got {_tname(v)}')
        if not math.isfinite(v):
            self.fail(full, f'must be finite, got {v!r}')
        if integer and not float(v).is_integer():
            self.fail(full, f'must be a whole number, got {v!r}')
        v = int(v) if integer else float(v)
        if positive and v <= 0:
            self.fail(full, f'must be positive, got {v!r}')
        if nonneg and v < 0:
            self.fail(full, f'must not be negative, got {v!r}')
        if minimum is not None and v < minimum:
            self.fail(full, f'must be at least {minimum}, got {v!r}')
        if maximum is not None and v > maximum:
            self.fail(full, f'must be at most {maximum}, got {v!r}')
        return v

    def string(self, d: Mapping, key: str, name: str, default: Any = ..., choices=None):
        full = f'{key}.{name}' if key else name
        if name not in d:
            if default is ...:
                self.fail(full, 'missing')
            return default
        v = d[name]
        if not isinstance(v, str):
            self.fail(full, f'must be a string, got {_tname(v)}')
        if choices is not None and v not in choices:
            self.fail(full, f'must be one of {", ".join(choices)}, got {v!r}')
        return v

    def point(self, d: Mapping, key: str, name: str, default: Any = ...):
        full = f'{key}.{name}' if key else name
        if name not in d:
            if default is ...:
                self.fail(full, 'missing')
            return default
        return self.point_value(d[name], full)

    def point_value(self, v: Any, full: str) -> tuple[float, float]:
        if isinstance(v, Mapping):
            if self.geo is None:
                self.fail(full, 'a {lat, lon} position needs lkp as {lat, lon} too')
            lat, lon = self.latlon(v, full)
            x, y = self.geo.projection().to_map(lon, lat)
            return (float(x), float(y))
        if not isinstance(v, (list, tuple)) or len(v) != 2:
            self.fail(full, f'must be a list [x, y] or {{lat, lon}}, got {v!r}'
                      if self.geo is not None else f'must be a list [x, y], got {v!r}')
        x, y = (self.number_value(c, f'{full}[{i}]') for i, c in enumerate(v))
        return (x, y)

    def latlon(self, v: Mapping, full: str) -> tuple[float, float]:
        """A ``{lat, lon}`` mapping in WGS84 degrees."""
        d = self.mapping(v, full, ('lat', 'lon'))
        return (self.number(d, full, 'lat', minimum=-90.0, maximum=90.0),
                self.number(d, full, 'lon', minimum=-180.0, maximum=180.0))

    def path(self, d: Mapping, key: str, name: str, base_dir: Path | None) -> str:
        """A file path, relative ones from the scenario file's folder; it must exist."""
        p = Path(self.string(d, key, name))
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if not p.is_file():
            self.fail(f'{key}.{name}', f'no such file: {p}')
        return str(p)

    def number_list(self, v: Any, full: str, **checks) -> tuple:
        if not isinstance(v, (list, tuple)) or len(v) == 0:
            self.fail(full, f'must be a non-empty list, got {v!r}')
        return tuple(self.number_value(x, f'{full}[{i}]', **checks) for i, x in enumerate(v))


def _tname(v: Any) -> str:
    if v is None:
        return 'nothing'
    return {dict: 'a mapping', list: 'a list', str: 'a string', bool: 'a boolean',
            int: 'an integer', float: 'a number'}.get(type(v), type(v).__name__)


_TOP = ('name', 'description', 'seed', 'time', 'lkp', 'target', 'terrain', 'trees',
        'obstacles', 'team', 'method', 'sweep', 'curves', 'clues')
_TIME = ('start_s', 'end_s', 'step_s', 'lkp_utc')
_TARGET = ('speed_mean_mps', 'speed_std_mps', 'sigma_theta_rad', 'd_max_m', 'true_count',
           'false_count', 'start')
_TERRAIN = tuple(f.name for f in dataclasses.fields(TerrainSpec)
                 if f.name not in ('geo', 'trees', 'obstacles'))
_TERRAIN_KEYS = {
    'flat': ('kind', 'size_m', 'resolution_m'),
    'generated': ('kind', 'size_m', 'resolution_m', 'seed', 'relief_m', 'relief_scale_m',
                  'tree_fraction', 'tree_scale_m', 'obstacle_count', 'obstacle_radius_m'),
    'file': ('kind', 'path'),
    'geotiff': ('kind', 'path', 'size_m', 'resolution_m', 'fill_nodata'),
}
_TEAM = ('uavs', 'ugvs')
_FLEET = ('count', 'speed_mps', 'radius_m', 'start', 'altitude_m', 'ranges_pct', 'curves_pct',
          'per_curve', 'vehicles')
_VEHICLE = ('speed_mps', 'radius_m', 'start', 'altitude_m')
_CURVES = tuple(f.name for f in dataclasses.fields(CurveSpec))
_CLUE = ('t_s', 'position', 'age_s')


def parse_scenario(data: Any, source: str = 'scenario', base_dir: Path | None = None) -> Scenario:
    """Validate a parsed YAML document and build the :class:`Scenario`."""
    r = _Reader(source)
    top = r.mapping(data, '', _TOP)
    name = r.string(top, '', 'name')
    description = r.string(top, '', 'description', '')
    seed = r.number(top, '', 'seed', integer=True, nonneg=True)

    time_d = r.mapping(top.get('time'), 'time', _TIME) if 'time' in top else r.fail('time', 'missing')
    start_s = r.number(time_d, 'time', 'start_s', nonneg=True)
    end_s = r.number(time_d, 'time', 'end_s', positive=True)
    if end_s <= start_s:
        r.fail('time.end_s', f'must be greater than time.start_s ({start_s:g}), got {end_s:g}')
    step_s = r.number(time_d, 'time', 'step_s', 1.0, positive=True, maximum=60.0)
    lkp_utc = _parse_utc(r, time_d.get('lkp_utc'), 'time.lkp_utc')

    if isinstance(top.get('lkp'), Mapping):
        lat, lon = r.latlon(top['lkp'], 'lkp')
        r.geo = GeoOrigin(lat_deg=lat, lon_deg=lon)
        lkp = (0.0, 0.0)  # the map frame's origin
    else:
        lkp = r.point(top, '', 'lkp', (0.0, 0.0))

    if 'target' not in top:
        r.fail('target', 'missing')
    tg = r.mapping(top['target'], 'target', _TARGET)
    model = MotionModel(
        speed_mean_mps=r.number(tg, 'target', 'speed_mean_mps', positive=True),
        speed_std_mps=r.number(tg, 'target', 'speed_std_mps', nonneg=True),
        sigma_theta_rad=r.number(tg, 'target', 'sigma_theta_rad', nonneg=True),
        d_max_m=r.number(tg, 'target', 'd_max_m', positive=True),
    )
    target = TargetSpec(
        model=model,
        true_count=r.number(tg, 'target', 'true_count', 1, integer=True, nonneg=True,
                            maximum=1),
        false_count=r.number(tg, 'target', 'false_count', 0, integer=True, nonneg=True,
                             maximum=LIMITS.false_targets),
        start=r.point(tg, 'target', 'start', None),
    )

    terrain = _parse_terrain(r, top.get('terrain', {'kind': 'flat'}), base_dir)
    terrain = _parse_layers(r, top, terrain, base_dir)
    team = _parse_team(r, top.get('team'), lkp) if 'team' in top else r.fail('team', 'missing')

    method = r.string(top, '', 'method', 'proposed', choices=METHODS)

    sweep = ()
    if 'sweep' in top:
        sw = r.mapping(top['sweep'], 'sweep', ('ugv_radius_m',))
        if 'ugv_radius_m' in sw:
            sweep = r.number_list(sw['ugv_radius_m'], 'sweep.ugv_radius_m', positive=True)

    curves = CurveSpec()
    if 'curves' in top:
        cv = r.mapping(top['curves'], 'curves', _CURVES)
        curves = CurveSpec(
            samples=r.number(cv, 'curves', 'samples', curves.samples, integer=True,
                             minimum=100, maximum=LIMITS.curve_samples),
            bearings=r.number(cv, 'curves', 'bearings', curves.bearings, integer=True,
                              minimum=8, maximum=LIMITS.curve_bearings),
            percentiles=r.number(cv, 'curves', 'percentiles', curves.percentiles, integer=True,
                                 minimum=3, maximum=LIMITS.curve_percentiles),
            dt_s=r.number(cv, 'curves', 'dt_s', curves.dt_s, positive=True),
            pool_pct=r.number(cv, 'curves', 'pool_pct', curves.pool_pct, positive=True,
                              maximum=100),
            smooth_deg=r.number(cv, 'curves', 'smooth_deg', curves.smooth_deg, nonneg=True,
                                maximum=90),
        )

    clues = []
    if 'clues' in top:
        if not isinstance(top['clues'], list):
            r.fail('clues', f'must be a list, got {_tname(top["clues"])}')
        for i, c in enumerate(top['clues']):
            key = f'clues[{i}]'
            cd = r.mapping(c, key, _CLUE)
            t_s = r.number(cd, key, 't_s')
            if not start_s < t_s < end_s:
                r.fail(f'{key}.t_s', f'must lie inside the search ({start_s:g}, {end_s:g}), '
                                     f'got {t_s:g}')
            age_s = r.number(cd, key, 'age_s', 0.0, nonneg=True)
            if age_s > t_s:
                r.fail(f'{key}.age_s', f'must not exceed t_s ({t_s:g}), got {age_s:g}')
            clues.append(Clue(t_s=t_s, position=r.point(cd, key, 'position'), age_s=age_s))
        clues.sort(key=lambda c: c.t_s)

    sc = Scenario(name=name, seed=seed, start_s=start_s, end_s=end_s, lkp=lkp, target=target,
                  terrain=terrain, team=team, method=method, step_s=step_s,
                  sweep_ugv_radius_m=sweep, curves=curves, clues=tuple(clues),
                  description=description, source=source, lkp_utc=lkp_utc)
    check_limits(sc)
    return sc


def check_limits(sc: Scenario, limits: Limits = LIMITS) -> None:
    """Refuse (:class:`ScenarioError`, one line naming the key and the limit) a scenario
    whose search, curves or terrain would need more memory or time than :data:`LIMITS`
    allows.  Sizes are computed from the settings alone: nothing is allocated."""
    def fail(key, problem):
        raise ScenarioError(f'{sc.source}: {key}: {problem}')

    steps = math.floor((sc.end_s - sc.start_s) / sc.step_s + 1e-9)
    if steps > limits.steps:
        fail('time.end_s', f'the search of {sc.end_s - sc.start_s:g} s has {steps:,} steps of '
                           f'{sc.step_s:g} s, more than the limit of {limits.steps:,} (shorten '
                           f'the search or lengthen time.step_s)')
    cv = sc.curves
    n_times = math.floor(sc.end_s / cv.dt_s + 1e-9) + 2  # the grid 0..end_s (and end_s)
    cells = n_times * cv.percentiles * cv.bearings
    if cells > limits.curve_cells:
        key = 'curves.dt_s' if cv.dt_s < CurveSpec.dt_s else 'time.end_s'
        fail(key, f'the curve table of {n_times:,} times (every curves.dt_s = {cv.dt_s:g} s '
                  f'up to time.end_s = {sc.end_s:g} s) x {cv.percentiles} percentiles x '
                  f'{cv.bearings} bearings has {cells:.3g} cells, more than the limit of '
                  f'{limits.curve_cells:.3g} (coarsen curves.dt_s, curves.percentiles or '
                  f'curves.bearings)')
    walk = n_times * cv.samples
    if walk > limits.curve_walk_values:
        fail('curves.samples', f'{cv.samples:,} samples at {n_times:,} curve times '
                               f'(time.end_s / curves.dt_s) make {walk:.3g} positions, more '
                               f'than the limit of {limits.curve_walk_values:.3g} (fewer '
                               f'samples or a coarser curves.dt_s)')
    tr = sc.terrain
    if tr.kind in ('flat', 'generated', 'geotiff'):
        side = math.ceil(tr.size_m / tr.resolution_m - 1e-9)
        if side > limits.grid_side_cells or side * side > limits.grid_cells:
            fail('terrain.resolution_m', f'{tr.resolution_m:g} m over size_m {tr.size_m:g} m '
                                         f'makes {side:,} x {side:,} cells, more than the '
                                         f'limit of {limits.grid_side_cells:,} a side')


def _parse_utc(r: _Reader, v: Any, key: str) -> datetime.datetime | None:
    """An ISO 8601 time (YAML may already have read it as a timestamp); naive is UTC."""
    if v is None:
        return None
    if isinstance(v, datetime.datetime):
        t = v
    elif isinstance(v, str):
        try:
            t = datetime.datetime.fromisoformat(v.strip().replace('Z', '+00:00'))
        except ValueError:
            r.fail(key, f'must be an ISO 8601 time such as 2024-07-14T09:30:00Z, got {v!r}')
    else:
        r.fail(key, f'must be an ISO 8601 time such as 2024-07-14T09:30:00Z, got {_tname(v)}')
    if t.tzinfo is None:
        t = t.replace(tzinfo=datetime.timezone.utc)
    return t.astimezone(datetime.timezone.utc)


def _geo_check(r: _Reader, call):
    """Run a cheap check of a geo-referenced layer; its TerrainError becomes a ScenarioError."""
    from wisar_msgs_py.terrain import TerrainError
    try:
        return call()
    except TerrainError as exc:
        raise ScenarioError(f'{r.source}: {exc}') from None


def _parse_layers(r: _Reader, top: Mapping, terrain: TerrainSpec,
                  base_dir: Path | None) -> TerrainSpec:
    """The geo-referenced layers (``trees``, ``obstacles``) and the geo origin, added to the
    terrain spec; their files are checked now (cheaply), their cells read with the terrain."""
    from wisar_msgs_py import geo as G

    trees = obstacles = None
    for key in ('trees', 'obstacles'):
        if key in top and r.geo is None:
            r.fail(key, 'needs lkp as {lat, lon} (a geographic origin for the map frame)')
    grid = None
    if terrain.kind in ('flat', 'generated', 'geotiff'):
        grid = G.Grid.square(terrain.size_m, terrain.resolution_m)
        ny, nx = grid.shape
        if nx > LIMITS.grid_side_cells or nx * ny > LIMITS.grid_cells:
            grid = None  # check_limits refuses the grid, before any file is read
    if 'trees' in top:
        d = r.mapping(top['trees'], 'trees', ('path', 'values'))
        path = r.path(d, 'trees', 'path', base_dir)
        values = (10,)
        if 'values' in d:
            values = r.number_list(d['values'], 'trees.values', integer=True)
        trees = TreesSpec(path=path, values=tuple(int(v) for v in values))
        if grid is not None:
            _geo_check(r, lambda: G.check_raster(path, 'trees.path', r.geo, grid))
    if 'obstacles' in top:
        d = r.mapping(top['obstacles'], 'obstacles', ('path',))
        path = r.path(d, 'obstacles', 'path', base_dir)
        _geo_check(r, lambda: G.load_obstacles(path))
        obstacles = ObstaclesSpec(path=path)
    if terrain.kind == 'geotiff' and grid is not None:
        _geo_check(r, lambda: G.check_raster(terrain.path, 'terrain.path', r.geo, grid))
    return dataclasses.replace(terrain, geo=r.geo, trees=trees, obstacles=obstacles)


def _parse_terrain(r: _Reader, value: Any, base_dir: Path | None) -> TerrainSpec:
    d = r.mapping(value, 'terrain', _TERRAIN)
    kind = r.string(d, 'terrain', 'kind', choices=TERRAIN_KINDS)
    for k in d:
        if k not in _TERRAIN_KEYS[kind]:
            r.fail(f'terrain.{k}', f'unknown key for kind {kind} '
                                   f'(allowed: {", ".join(_TERRAIN_KEYS[kind])})')
    dflt = TerrainSpec()
    if kind == 'geotiff' and r.geo is None:
        r.fail('terrain.kind', 'geotiff needs lkp as {lat, lon} (a geographic origin for the '
                               'map frame)')
    if kind == 'file':
        path = r.string(d, 'terrain', 'path')
        p = Path(path)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        for q in (p.with_suffix('.npz'), p.with_suffix('.yaml')):
            if not q.is_file():
                r.fail('terrain.path', f'no such file: {q}')
        return TerrainSpec(kind='file', path=str(p.with_suffix('.npz')))
    spec = dict(
        kind=kind,
        size_m=r.number(d, 'terrain', 'size_m', dflt.size_m, positive=True),
        resolution_m=r.number(d, 'terrain', 'resolution_m', dflt.resolution_m, positive=True),
    )
    if kind == 'geotiff':
        spec['path'] = r.path(d, 'terrain', 'path', base_dir)
        fill = d.get('fill_nodata', False)
        if not isinstance(fill, bool):
            r.fail('terrain.fill_nodata', f'must be true or false, got {fill!r}')
        spec['fill_nodata'] = fill
    if kind == 'generated':
        spec.update(
            seed=r.number(d, 'terrain', 'seed', None, integer=True, nonneg=True),
            relief_m=r.number(d, 'terrain', 'relief_m', dflt.relief_m, nonneg=True),
            relief_scale_m=r.number(d, 'terrain', 'relief_scale_m', dflt.relief_scale_m,
                                    positive=True),
            tree_fraction=r.number(d, 'terrain', 'tree_fraction', dflt.tree_fraction,
                                   nonneg=True, maximum=0.9),
            tree_scale_m=r.number(d, 'terrain', 'tree_scale_m', dflt.tree_scale_m,
                                  positive=True),
            obstacle_count=r.number(d, 'terrain', 'obstacle_count', dflt.obstacle_count,
                                    integer=True, nonneg=True, maximum=200),
            obstacle_radius_m=r.number(d, 'terrain', 'obstacle_radius_m',
                                       dflt.obstacle_radius_m, positive=True),
        )
    return TerrainSpec(**spec)


def _parse_team(r: _Reader, value: Any, lkp: tuple[float, float]) -> TeamSpec:
    d = r.mapping(value, 'team', _TEAM)
    if 'uavs' not in d and 'ugvs' not in d:
        r.fail('team', 'needs uavs or ugvs')
    uavs, uav_extra = _parse_fleet(r, d.get('uavs', {'count': 0, 'speed_mps': 1, 'radius_m': 1}),
                                   'team.uavs', 'uav', lkp)
    ugvs, ugv_extra = _parse_fleet(r, d.get('ugvs', {'count': 0, 'speed_mps': 1, 'radius_m': 1}),
                                   'team.ugvs', 'ugv', lkp)
    if not uavs and not ugvs:
        r.fail('team', 'has no vehicles')
    for key in ('curves_pct', 'per_curve'):
        if key in uav_extra:
            r.fail(f'team.uavs.{key}', 'belongs under team.ugvs')
    if 'ranges_pct' in ugv_extra:
        r.fail('team.ugvs.ranges_pct', 'belongs under team.uavs')

    ranges = None
    if 'ranges_pct' in uav_extra:
        raw = uav_extra['ranges_pct']
        if not isinstance(raw, list) or len(raw) != len(uavs):
            r.fail('team.uavs.ranges_pct', f'must be a list of {len(uavs)} [start, end] pairs '
                                           f'(one per UAV), got {raw!r}')
        ranges = []
        for i, pair in enumerate(raw):
            a, b = r.point_value(pair, f'team.uavs.ranges_pct[{i}]')
            if not 0 <= a < b <= 100:
                r.fail(f'team.uavs.ranges_pct[{i}]', f'must satisfy 0 <= start < end <= 100, '
                                                     f'got {[a, b]}')
            ranges.append((a, b))
        ranges = tuple(ranges)

    curves = per_curve = None
    if 'curves_pct' in ugv_extra:
        curves = r.number_list(ugv_extra['curves_pct'], 'team.ugvs.curves_pct', positive=True,
                               maximum=100)
        if list(curves) != sorted(set(curves)):
            r.fail('team.ugvs.curves_pct', f'must be strictly increasing, got {list(curves)}')
        if 'per_curve' in ugv_extra:
            per_curve = r.number_list(ugv_extra['per_curve'], 'team.ugvs.per_curve',
                                      positive=True, integer=True)
            if len(per_curve) != len(curves):
                r.fail('team.ugvs.per_curve', f'must have one count per curve '
                                              f'({len(curves)}), got {len(per_curve)}')
            if sum(per_curve) != len(ugvs):
                r.fail('team.ugvs.per_curve', f'must add up to the number of UGVs '
                                              f'({len(ugvs)}), got {sum(per_curve)}')
    elif 'per_curve' in ugv_extra:
        r.fail('team.ugvs.per_curve', 'needs team.ugvs.curves_pct')
    return TeamSpec(uavs=uavs, ugvs=ugvs, uav_ranges_pct=ranges, ugv_curves_pct=curves,
                    ugv_per_curve=per_curve)


def _parse_fleet(r: _Reader, value: Any, key: str, kind: str, lkp) -> tuple[tuple, dict]:
    """A fleet is either a mapping (count + shared properties) or a list of vehicles."""
    extra: dict = {}
    out = []
    if isinstance(value, list):
        items = value
        shared: dict = {}
    else:
        d = r.mapping(value, key, _FLEET)
        extra = {k: d[k] for k in ('ranges_pct', 'curves_pct', 'per_curve') if k in d}
        if 'vehicles' in d:
            if 'count' in d:
                r.fail(f'{key}.count', 'give either count or vehicles, not both')
            items = d['vehicles']
            if not isinstance(items, list):
                r.fail(f'{key}.vehicles', f'must be a list, got {_tname(items)}')
            shared = {k: d[k] for k in _VEHICLE if k in d}
        else:
            count = r.number(d, key, 'count', integer=True, nonneg=True,
                             maximum=LIMITS.vehicles_per_fleet)
            shared = {k: d[k] for k in _VEHICLE if k in d}
            items = [{} for _ in range(count)]
    if len(items) > LIMITS.vehicles_per_fleet:
        r.fail(key, f'has {len(items)} vehicles, more than the limit of '
                    f'{LIMITS.vehicles_per_fleet}')
    for i, item in enumerate(items):
        if isinstance(value, list):
            ikey = f'{key}[{i}]'
        elif 'vehicles' in value:
            ikey = f'{key}.vehicles[{i}]'
        else:
            ikey = key
        vd = r.mapping(item, ikey, _VEHICLE)

        def pick(name, default=...):
            # Name the key where the value was written: the vehicle's own or the shared one.
            src, where = (vd, ikey) if name in vd else (shared, key)
            if name not in src and default is ...:
                r.fail(f'{ikey}.{name}', 'missing')
            return src, where

        src, where = pick('speed_mps')
        speed = r.number(src, where, 'speed_mps', positive=True)
        src, where = pick('radius_m')
        radius = r.number(src, where, 'radius_m', positive=True)
        src, where = pick('start', None)
        start = r.point(src, where, 'start', lkp)
        src, where = pick('altitude_m', None)
        altitude = None
        if kind == 'ugv':
            if 'altitude_m' in src:
                r.fail(f'{where}.altitude_m', 'belongs under team.uavs')
        else:
            altitude = r.number(src, where, 'altitude_m', UAV_ALTITUDE_M, positive=True,
                                maximum=10000.0)
        out.append(VehicleSpec(name=f'{kind}_{i + 1}', kind=kind, index=i + 1,
                               speed_mps=speed, radius_m=radius, start=start,
                               altitude_m=altitude))
    return tuple(out), extra


def scenario_names() -> list[str]:
    """Names of the scenarios shipped with the package."""
    d = resources.files('wisar_msgs_py') / 'data'
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith('.yaml'))


def scenario_text(name_or_path: str | Path) -> tuple[str, str, Path | None]:
    """The YAML text of a shipped scenario (by name) or of a scenario file (by path):
    ``(text, source, base_dir)``, ``base_dir`` the directory relative file names in it are
    read from (the package's data folder for a shipped one)."""
    s = str(name_or_path)
    if s in scenario_names() and not Path(s).exists():
        res = resources.files('wisar_msgs_py') / 'data' / f'{s}.yaml'
        # the package's data folder, for relative paths
        return res.read_text(), f'{s}.yaml', Path(str(res)).parent
    p = Path(s)
    if not p.is_file():
        raise ScenarioError(f'{s}: no such scenario file (shipped scenarios: '
                            f'{", ".join(scenario_names())})')
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f'{s}: cannot read: {exc.__class__.__name__}') from None
    return text, str(p), p.parent


def load_scenario(name_or_path: str | Path, settings=()) -> Scenario:
    """Load a shipped scenario by name, or a YAML file by path.

    ``settings``: ``(dotted key, value)`` pairs set in the YAML document before it is
    validated (:func:`set_key`), for example ``(('team.uavs.count', 2),)``; the scenario is
    then validated as a whole, and its messages name it ``<file> with team.uavs.count=2``.
    """
    text, source, base = scenario_text(name_or_path)
    if not settings:
        return parse_scenario_text(text, source, base)
    data = _load_yaml(text, source)
    for key, value in settings:
        set_key(data, key, value, source)
    source = f'{source} with ' + ' '.join(f'{k}={_show(v)}' for k, v in settings)
    return parse_scenario(data, source, base)


def parse_scenario_text(text: str, source: str = 'scenario',
                        base_dir: Path | None = None) -> Scenario:
    """A scenario from its YAML text (``source`` names it in messages; ``base_dir``: where
    relative file names in it are read from)."""
    return parse_scenario(_load_yaml(text, source), source, base_dir)


#: A dotted scenario key: names separated by dots, each with optional list indices.
_KEY_PART = re.compile(r'([A-Za-z_][A-Za-z0-9_]*)((?:\[[0-9]+\])*)\Z')


def split_key(key: str) -> list:
    """``'team.uavs.vehicles[1].speed_mps'`` -> ``['team', 'uavs', 'vehicles', 1,
    'speed_mps']``; :class:`ScenarioError` for a malformed key."""
    parts: list = []
    for part in str(key).split('.'):
        m = _KEY_PART.match(part)
        if m is None:
            raise ScenarioError(f'{key}: not a dotted scenario key (like team.uavs.count or '
                                f'team.uavs.vehicles[0].speed_mps)')
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r'[0-9]+', m.group(2)))
    return parts


def set_key(data: Any, key: str, value: Any, source: str = 'scenario') -> None:
    """Set the dotted ``key`` of a parsed YAML scenario document to ``value``, in place.

    Missing mappings on the way are created (``curves.samples`` in a file without
    ``curves``); a list item must exist.  Whether the key is one the format knows, and the
    value a valid one, is for :func:`parse_scenario` to say afterwards."""
    try:
        parts = split_key(key)
    except ScenarioError as exc:
        raise ScenarioError(f'{source}: {exc}') from None
    cur = data
    for i, part in enumerate(parts):
        where = _key_text(parts[:i]) or 'top level'
        last = i == len(parts) - 1
        if isinstance(part, int):
            if not isinstance(cur, list):
                raise ScenarioError(f'{source}: {key}: {where} is {_tname(cur)}, not a list')
            if part >= len(cur):
                raise ScenarioError(f'{source}: {key}: {where} has {len(cur)} items, no '
                                    f'item [{part}]')
        elif not isinstance(cur, dict):
            raise ScenarioError(f'{source}: {key}: {where} is {_tname(cur)}, not a mapping')
        if last:
            cur[part] = value
        else:
            if isinstance(part, str) and cur.get(part) is None:
                cur[part] = [] if isinstance(parts[i + 1], int) else {}
            cur = cur[part]


def _key_text(parts) -> str:
    out = ''
    for p in parts:
        out += f'[{p}]' if isinstance(p, int) else (f'.{p}' if out else p)
    return out


def _show(value: Any) -> str:
    """A setting's value as written on a command line."""
    if isinstance(value, str):
        return value
    return json.dumps(value, default=str, separators=(',', ':'))


class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe YAML loader that refuses a key written twice in one mapping."""


def _unique_mapping(loader, node, deep=False):
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if isinstance(key, str) and key in seen:
            raise ScenarioError(f'{key}: written twice (line {key_node.start_mark.line + 1})')
        seen.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                 _unique_mapping)


def _load_yaml(text: str, source: str):
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 (a SafeLoader)
    except ScenarioError as exc:
        raise ScenarioError(f'{source}: {exc}') from None
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, 'problem_mark', None), 'line', None)
        where = f' (line {line + 1})' if line is not None else ''
        problem = ' '.join(str(getattr(exc, 'problem', None) or exc).split())
        raise ScenarioError(f'{source}: not valid YAML{where}: {problem}') from None

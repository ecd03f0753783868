"""``wisar_export``: a scenario's curves and plans in the formats of the field.

    wisar_export --scenario FILE [--seed S] --times T... [--percentiles P...] --out DIR
                 [--origin LAT LON]

writes into ``DIR``:

* ``curves.geojson``: an RFC 7946 FeatureCollection, one Feature per (time, percentile)
  whose geometry is a closed Polygon (``[lon, lat]``, WGS84, exterior ring counter-clockwise)
  through the curve's vertices at the curve table's bearings; properties ``t_s`` (seconds
  since the target left the LKP), ``percentile``, ``time_utc``, and simplestyle keys
  (``title``, ``stroke``, ``stroke-width``, ``fill-opacity``) that CalTopo/SARTopo and
  geojson.io draw;
* ``curves.kml``: the same curves for Google Earth and CalTopo: a Folder per time, a
  Placemark per percentile (outline only, clamped to the ground), with ``t_s`` and
  ``percentile`` as ExtendedData and a TimeStamp when the scenario gives ``time.lkp_utc``;
* ``plans.geojson``: one LineString Feature per vehicle (its planned trajectory's vertices)
  with properties ``vehicle``, ``kind`` (``uav``/``ugv``), ``start_s``/``end_s`` and
  ``start_utc``/``end_utc`` (the plan's start and end), ``times_s`` (one per vertex);
* ``plans.gpx``: GPX 1.1, one ``<trk>`` per vehicle (name: the vehicle, type: its kind) whose
  ``<trkpt>`` carry the vertex times (``<time>``, UTC) and elevations (``<ele>``: the ground
  for a UGV, take-off elevation plus flight altitude for a UAV);
* ``<uav>.plan`` per UAV: a QGroundControl plan (``fileType: Plan``): take-off at the UAV's
  start, a MAV_CMD_DO_CHANGE_SPEED to its speed, its trajectory as MAV_CMD_NAV_WAYPOINT items
  in MAV_FRAME_GLOBAL_RELATIVE_ALT at its ``altitude_m`` (``team.uavs.altitude_m``, default
  60 m above take-off), then return to launch.

The plans are the team's initial plans (:meth:`MissionContext.team_plan`, the ones a ROS
run's coordinator sends).  Absolute times are ``time.lkp_utc`` plus the scenario's seconds;
without ``time.lkp_utc`` they count from 1970-01-01T00:00:00Z (said on stderr).

A scenario without a geographic origin (an ``[x, y]`` LKP) is refused unless ``--origin LAT
LON`` places the ``map`` frame's origin on the earth (the *local mode*: the synthetic terrain
and plans drawn at that place).  ``--seed S`` replaces the scenario's seed (its curves' and
planners' random streams).  A bad scenario or argument: one line on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

KML_NS = 'http://www.opengis.net/kml/2.2'
GPX_NS = 'http://www.topografix.com/GPX/1/1'
#: MAVLink numbers a QGroundControl plan uses.
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_FIXED_WING = 1
MAV_TYPE_QUADROTOR = 2
#: UAVs faster than this are written as fixed-wing vehicles, slower ones as multirotors.
FIXED_WING_ABOVE_MPS = 20.0
#: Decimals of exported degrees (1e-7 degree is about 1 cm).
DEGREE_DECIMALS = 7
EPOCH = datetime.datetime(1970, 1, 1, tzinfo=datetime.timezone.utc)
_COLOURS = ('#d62728', '#ff7f0e', '#2ca02c', '#1f77b4', '#9467bd', '#8c564b', '#e377c2',
            '#7f7f7f', '#bcbd22', '#17becf')


class ExportError(ValueError):
    """An export that cannot be made; the message is one line."""


@dataclasses.dataclass(frozen=True)
class ExportResult:
    """What :func:`export` wrote: ``files`` name -> path."""

    success: bool
    message: str
    files: dict


def utc(base: datetime.datetime, t_s: float) -> str:
    """``base`` plus ``t_s`` seconds as ISO 8601 UTC with milliseconds (``...Z``)."""
    t = base + datetime.timedelta(seconds=float(t_s))
    return t.strftime('%Y-%m-%dT%H:%M:%S.') + f'{t.microsecond // 1000:03d}Z'


def _deg(v) -> float:
    return round(float(v), DEGREE_DECIMALS)


def _lonlat(proj, xy) -> list:
    xy = np.asarray(xy, float).reshape(-1, 2)
    lon, lat = proj.to_lonlat(xy[:, 0], xy[:, 1])
    return [[_deg(a), _deg(b)] for a, b in zip(np.atleast_1d(lon), np.atleast_1d(lat))]


def _colour(i: int) -> str:
    return _COLOURS[i % len(_COLOURS)]


# ============================================================================ curves
def curve_rings(curves, times, percentiles):
    """``[(t, p, xy)]``: each curve's vertices at the table's bearings, ``xy`` shape
    ``(nb + 1, 2)`` in the ``map`` frame, closed (the first vertex repeated)."""
    th = curves.bearings_rad
    out = []
    for t in times:
        for p in percentiles:
            xy = curves.point(th, float(t), float(p))
            out.append((float(t), float(p), np.concatenate([xy, xy[:1]])))
    return out


def curves_geojson(rings, proj, base, name: str) -> dict:
    pcts = sorted({p for _, p, _ in rings})
    feats = []
    for t, p, xy in rings:
        feats.append({'type': 'Feature',
                      'properties': {'t_s': t, 'percentile': p, 'time_utc': utc(base, t),
                                     'title': f'{p:g} % at {t:g} s',
                                     'stroke': _colour(pcts.index(p)), 'stroke-width': 2,
                                     'fill-opacity': 0},
                      'geometry': {'type': 'Polygon', 'coordinates': [_lonlat(proj, xy)]}})
    return {'type': 'FeatureCollection', 'name': name, 'features': feats}


def _kml_colour(hex_rgb: str) -> str:
    r, g, b = hex_rgb[1:3], hex_rgb[3:5], hex_rgb[5:7]
    return f'ff{b}{g}{r}'  # KML is aabbggrr


def _sub(parent, tag, text=None, ns=KML_NS, **attrs):
    el = ET.SubElement(parent, f'{{{ns}}}{tag}', attrs)
    if text is not None:
        el.text = str(text)
    return el


def _coords_text(lonlat) -> str:
    return ' '.join(f'{lon!r},{lat!r}' for lon, lat in lonlat)


def curves_kml(rings, proj, base, name: str, timestamps: bool) -> ET.ElementTree:
    ET.register_namespace('', KML_NS)
    root = ET.Element(f'{{{KML_NS}}}kml')
    doc = _sub(root, 'Document')
    _sub(doc, 'name', name)
    pcts = sorted({p for _, p, _ in rings})
    for i, p in enumerate(pcts):
        st = _sub(doc, 'Style', id=f'p{i}')
        ls = _sub(st, 'LineStyle')
        _sub(ls, 'color', _kml_colour(_colour(i)))
        _sub(ls, 'width', 2)
        ps = _sub(st, 'PolyStyle')
        _sub(ps, 'fill', 0)
    folders = {}
    for t, p, xy in rings:
        if t not in folders:
            folders[t] = _sub(doc, 'Folder')
            _sub(folders[t], 'name', f't = {t:g} s')
        pm = _sub(folders[t], 'Placemark')
        _sub(pm, 'name', f'{p:g} % at {t:g} s')
        if timestamps:
            _sub(_sub(pm, 'TimeStamp'), 'when', utc(base, t))
        _sub(pm, 'styleUrl', f'#p{pcts.index(p)}')
        ext = _sub(pm, 'ExtendedData')
        for key, val in (('t_s', f'{t:g}'), ('percentile', f'{p:g}')):
            _sub(_sub(ext, 'Data', name=key), 'value', val)
        poly = _sub(pm, 'Polygon')
        _sub(poly, 'tessellate', 1)
        _sub(poly, 'altitudeMode', 'clampToGround')
        ring = _sub(_sub(poly, 'outerBoundaryIs'), 'LinearRing')
        _sub(ring, 'coordinates', _coords_text(_lonlat(proj, xy)))
    return ET.ElementTree(root)


# ============================================================================ plans
@dataclasses.dataclass
class VehiclePlan:
    """One vehicle's planned trajectory with what the formats need."""

    name: str
    kind: str
    t: np.ndarray  # (n,) seconds since the target left the LKP
    xy: np.ndarray  # (n, 2) map frame
    speed_mps: float
    altitude_m: float | None
    ground_m: np.ndarray  # (n,) terrain elevation under each vertex
    home_ground_m: float  # terrain elevation at the first vertex


def vehicle_plans(ctx, plan) -> list[VehiclePlan]:
    out = []
    for v in ctx.vehicles:
        tr = plan.trajectories.get(v.name)
        if tr is None:
            continue
        xy = np.asarray(tr.xy, float)
        ground = (ctx.terrain.elevation(xy) if ctx.terrain is not None
                  else np.zeros(len(tr)))
        out.append(VehiclePlan(v.name, v.kind, np.asarray(tr.t, float), xy,
                               float(v.speed_mps), v.altitude_m, np.asarray(ground, float),
                               float(ground[0])))
    return out


def plans_geojson(plans, proj, base, name: str) -> dict:
    feats = []
    for i, vp in enumerate(plans):
        coords = _lonlat(proj, vp.xy)
        if len(coords) == 1:
            coords = coords * 2  # a LineString needs two positions
        props = {'vehicle': vp.name, 'kind': vp.kind,
                 'start_s': float(vp.t[0]), 'end_s': float(vp.t[-1]),
                 'start_utc': utc(base, vp.t[0]), 'end_utc': utc(base, vp.t[-1]),
                 'speed_mps': vp.speed_mps, 'title': vp.name, 'stroke': _colour(i),
                 'stroke-width': 2,
                 'times_s': [round(float(t), 3) for t in vp.t]}
        if vp.altitude_m is not None:
            props['altitude_m'] = vp.altitude_m
        feats.append({'type': 'Feature', 'properties': props,
                      'geometry': {'type': 'LineString', 'coordinates': coords}})
    return {'type': 'FeatureCollection', 'name': name, 'features': feats}


def _elevations(vp: VehiclePlan) -> np.ndarray:
    if vp.kind == 'uav':
        return np.full(vp.t.shape, vp.home_ground_m + float(vp.altitude_m or 0.0))
    return vp.ground_m


def plans_gpx(plans, proj, base, name: str) -> ET.ElementTree:
    ET.register_namespace('', GPX_NS)
    root = ET.Element(f'{{{GPX_NS}}}gpx', {'version': '1.1', 'creator': 'wisar_export'})
    meta = _sub(root, 'metadata', ns=GPX_NS)
    _sub(meta, 'name', name, ns=GPX_NS)
    t0 = min(float(vp.t[0]) for vp in plans) if plans else 0.0
    _sub(meta, 'time', utc(base, t0), ns=GPX_NS)
    for vp in plans:
        trk = _sub(root, 'trk', ns=GPX_NS)
        _sub(trk, 'name', vp.name, ns=GPX_NS)
        _sub(trk, 'desc', f'{vp.kind} plan, {vp.t[0]:g} s to {vp.t[-1]:g} s after the LKP '
                          f'({utc(base, vp.t[0])} to {utc(base, vp.t[-1])})', ns=GPX_NS)
        _sub(trk, 'type', vp.kind, ns=GPX_NS)
        seg = _sub(trk, 'trkseg', ns=GPX_NS)
        ele = _elevations(vp)
        for (lon, lat), t, z in zip(_lonlat(proj, vp.xy), vp.t, ele):
            pt = _sub(seg, 'trkpt', ns=GPX_NS, lat=repr(lat), lon=repr(lon))
            _sub(pt, 'ele', f'{float(z):.2f}', ns=GPX_NS)
            _sub(pt, 'time', utc(base, t), ns=GPX_NS)
    return ET.ElementTree(root)


def _item(jump_id: int, command: int, frame: int, params: list) -> dict:
    return {'autoContinue': True, 'command': command, 'doJumpId': jump_id, 'frame': frame,
            'params': params, 'type': 'SimpleItem'}


def qgc_plan(vp: VehiclePlan, proj) -> dict:
    """A QGroundControl ``.plan`` document for one UAV (see the module docstring)."""
    alt = float(vp.altitude_m)
    pts = _lonlat(proj, vp.xy)
    lon0, lat0 = pts[0]
    items = [_item(1, MAV_CMD_NAV_TAKEOFF, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                   [0, 0, 0, None, lat0, lon0, alt]),
             # speed type 1 (ground speed), speed, throttle -1 (unchanged)
             _item(2, MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION,
                   [1, vp.speed_mps, -1, 0, 0, 0, 0])]
    for lon, lat in pts:
        items.append(_item(len(items) + 1, MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           [0, 0, 0, None, lat, lon, alt]))
    items.append(_item(len(items) + 1, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_FRAME_MISSION,
                       [0, 0, 0, 0, 0, 0, 0]))
    vtype = MAV_TYPE_FIXED_WING if vp.speed_mps > FIXED_WING_ABOVE_MPS else MAV_TYPE_QUADROTOR
    return {'fileType': 'Plan', 'version': 1, 'groundStation': 'QGroundControl',
            'mission': {'version': 2, 'firmwareType': MAV_AUTOPILOT_PX4, 'vehicleType': vtype,
                        'cruiseSpeed': vp.speed_mps, 'hoverSpeed': min(vp.speed_mps, 5.0),
                        'plannedHomePosition': [lat0, lon0, round(vp.home_ground_m, 2)],
                        'items': items},
            'geoFence': {'circles': [], 'polygons': [], 'version': 2},
            'rallyPoints': {'points': [], 'version': 2}}


# ============================================================================ the tool
def _write_json(path: Path, doc: dict):
    path.write_text(json.dumps(doc, indent=1, allow_nan=False) + '\n')


def _write_xml(path: Path, tree: ET.ElementTree):
    ET.indent(tree, space=' ')
    tree.write(path, encoding='UTF-8', xml_declaration=True)


def export(scenario, out_dir, *, times, percentiles, origin=None, ctx=None) -> ExportResult:
    """Write the files of the module docstring for ``scenario`` into ``out_dir``.

    ``origin``: a :class:`~wisar_msgs_py.geo.GeoOrigin` for a scenario without one (the
    local mode); ``ctx``: its MissionContext if already built.  Raises :class:`ExportError`
    for a scenario that cannot be placed on the earth."""
    from wisar_coordinator.context import MissionContext

    geo = scenario.geo or origin
    if geo is None:
        raise ExportError(f'{scenario.source or scenario.name}: lkp: no geographic origin '
                          f'(write lkp as {{lat, lon}}, or give --origin LAT LON to place '
                          f'the map frame on the earth)')
    proj = geo.projection()
    base = scenario.lkp_utc or EPOCH
    if ctx is None:
        ctx = MissionContext.from_scenario(scenario)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    rings = curve_rings(ctx.curves, times, percentiles)
    _write_json(out / 'curves.geojson',
                curves_geojson(rings, proj, base, f'{scenario.name} iso-probability curves'))
    files['curves.geojson'] = out / 'curves.geojson'
    _write_xml(out / 'curves.kml', curves_kml(rings, proj, base,
                                              f'{scenario.name} iso-probability curves',
                                              timestamps=scenario.lkp_utc is not None))
    files['curves.kml'] = out / 'curves.kml'
    plan = ctx.team_plan()
    plans = vehicle_plans(ctx, plan)
    _write_json(out / 'plans.geojson', plans_geojson(plans, proj, base,
                                                     f'{scenario.name} {plan.method} plans'))
    files['plans.geojson'] = out / 'plans.geojson'
    _write_xml(out / 'plans.gpx', plans_gpx(plans, proj, base,
                                            f'{scenario.name} {plan.method} plans'))
    files['plans.gpx'] = out / 'plans.gpx'
    for vp in plans:
        if vp.kind == 'uav':
            p = out / f'{vp.name}.plan'
            _write_json(p, qgc_plan(vp, proj))
            files[p.name] = p
    return ExportResult(success=bool(plan.success),
                        message=plan.message if not plan.success else 'ok', files=files)


def _parser():
    p = argparse.ArgumentParser(
        prog='wisar_export', description='Write a scenario\'s iso-probability curves and team '
        'plans as GeoJSON, KML, GPX and QGroundControl plans.')
    p.add_argument('--scenario', required=True, metavar='NAME|FILE',
                   help='a shipped scenario name or a scenario YAML file')
    p.add_argument('--seed', type=int, metavar='S',
                   help='replace the scenario\'s seed (curves and planners)')
    p.add_argument('--times', type=float, nargs='+', required=True, metavar='T',
                   help='curve times in seconds since the target left the LKP')
    p.add_argument('--percentiles', type=float, nargs='+', metavar='P',
                   help='curve percentiles, in (0, 100] (default: 10 50 90)')
    p.add_argument('--out', required=True, metavar='DIR', help='folder to write into')
    p.add_argument('--origin', type=float, nargs=2, metavar=('LAT', 'LON'),
                   help='for a scenario without a geographic origin: where the map frame\'s '
                        'origin lies (WGS84 degrees)')
    return p


def _fail(msg: str) -> int:
    print(f'wisar_export: {msg}', file=sys.stderr)
    return 2


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from wisar_msgs_py.geo import GeoOrigin
    from wisar_msgs_py.scenario import ScenarioError, load_scenario
    from wisar_msgs_py.terrain import TerrainError

    try:
        sc = load_scenario(args.scenario)
    except ScenarioError as exc:
        return _fail(str(exc))
    if args.seed is not None:
        if not 0 <= args.seed <= 2 ** 63 - 1:
            return _fail(f'--seed: must be between 0 and {2 ** 63 - 1}, got {args.seed}')
        sc = dataclasses.replace(sc, seed=int(args.seed))
    for t in args.times:
        if not (math.isfinite(t) and 0 < t <= sc.end_s):
            return _fail(f'--times: must lie in (0, time.end_s = {sc.end_s:g}], got {t:g}')
    pcts = args.percentiles if args.percentiles else [10.0, 50.0, 90.0]
    for p in pcts:
        if not (math.isfinite(p) and 0 < p <= 100):
            return _fail(f'--percentiles: must lie in (0, 100] (0 % is the LKP itself), '
                         f'got {p:g}')
    origin = None
    if args.origin is not None:
        lat, lon = args.origin
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return _fail(f'--origin: must be LAT LON in degrees, got {lat:g} {lon:g}')
        if sc.geo is not None:
            return _fail(f'--origin: {sc.source} is geo-referenced already (lkp: {{lat, lon}})')
        origin = GeoOrigin(lat, lon)
    if sc.lkp_utc is None:
        print('wisar_export: no time.lkp_utc in the scenario: absolute times count from '
              '1970-01-01T00:00:00Z', file=sys.stderr)
    try:
        res = export(sc, args.out, times=args.times, percentiles=pcts, origin=origin)
    except (ExportError, TerrainError) as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f'--out: cannot write {args.out}: {exc.strerror or exc}')
    for name, path in res.files.items():
        print(path)
    if not res.success:
        print(f'wisar_export: the plan failed: {res.message}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())

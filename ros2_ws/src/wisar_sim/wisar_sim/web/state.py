"""What the map page shows, built from the team's messages (no rclpy).

:class:`MapState` takes the messages of the team's topics -- live from the bridge node
(:mod:`wisar_sim.web.bridge`), or from a bag (:func:`state_from_bag`) -- through one method,
:meth:`MapState.ingest`, and turns them into *records*: small JSON objects, each with its
kind ``k`` and its simulated time ``t`` (s), that the page keeps in time order and draws at
any time it is asked for (the live end, or a time on the recording's timeline):

* ``clock``: ``/clock``;
* ``pose``: ``/<v>/pose`` (``x``, ``y``, ``yaw``); or, with ``poses_from_reports`` (the
  live map), the position in the vehicle's report and its heading to the next position,
  the same pose the vehicle publishes on ``/<v>/pose`` for that step: the latest of each
  vehicle at every :meth:`MapState.sample_poses`;
* ``path``: ``/<v>/path``, the remaining plan (``pts``: ``[x, y, t]``, at most
  :data:`PATH_POINTS` of them);
* ``mode``: a vehicle's mode, from its reports on ``/search/reports`` (when it changes);
* ``sighting``: ``/<v>/sightings``, the targets a UAV reports (its track);
* ``aim``: ``/<v>/target``, the target estimate the coordinator sends an interceptor;
* ``curves``: ``/search/iso_curves``, one polyline per percentile with its colour (the 0 %
  one, a point, marked ``lkp``);
* ``targets``: ``/world/targets``, the ground truth (true targets first);
* ``event``: ``/search/events``, the event as published;
* ``terrain``: the three ``/world/*`` grids, drawn into one image (:meth:`terrain_png`) the
  way the replay's figures draw the terrain (:func:`wisar_sim.viz.terrain_raster`).

The message objects may be rclpy's or the ones ``mcap_ros2`` decodes from a bag: only their
fields are read.  A malformed message is dropped (counted in ``dropped``, the first reason
per topic in ``drop_reasons``).
"""

from __future__ import annotations

import io
import json
import math
import re
import sys
import threading

import numpy as np

from wisar_msgs_py import conversions as C
from wisar_msgs_py import topics as T

#: Most points a ``path`` record keeps (a long plan is thinned evenly, ends kept).
PATH_POINTS = 400
#: Largest side (pixels) of the terrain image.
TERRAIN_PX = 1600

_VEHICLE_TOPIC = re.compile(r'^/((?:uav|ugv)_[1-9][0-9]*)/(pose|path|sightings|target)$')
_GRIDS = {T.OBSTACLES: 'obstacles', T.TREE_COVER: 'tree_cover', T.ELEVATION: 'elevation'}


def vehicle_order(name: str):
    kind, _, idx = name.partition('_')
    return (0 if kind == 'uav' else 1, int(idx))


def _r(v: float, nd: int = 2) -> float:
    return round(float(v), nd)


class MapState:
    """The records of one run (see the module docstring); ``vehicles``: names known from the
    start (the scenario's), others are added as their topics appear.  Thread-safe for one
    writer (:meth:`ingest`) and any number of readers (:meth:`since`).

    ``poses_from_reports``: the vehicles' poses come from their reports on
    ``/search/reports`` (which the map reads anyway, for the modes) instead of ``/<v>/pose``:
    a live map then needs no subscription to the poses, which saves every vehicle one more
    delivery per step.  The latest report's pose of each vehicle becomes a ``pose`` record at
    :meth:`sample_poses`."""

    def __init__(self, vehicles=(), *, title: str = '', n_true: int | None = None,
                 poses_from_reports: bool = False):
        self.records: list[dict] = []
        self.vehicles: list[str] = sorted(set(vehicles), key=vehicle_order)
        self.title = title
        self.n_true = n_true
        self.dropped = 0
        self.drop_reasons: dict[str, str] = {}  # topic -> why its first dropped message was
        self._modes: dict[str, str] = {}
        self.poses_from_reports = poses_from_reports
        self._report_poses: dict[str, dict] = {}  # vehicle -> its latest report's pose record
        self._grids: dict[str, object] = {}
        self._terrain_png: bytes | None = None
        self.terrain_extent: list | None = None
        self.t_last: float | None = None
        self._lock = threading.Lock()
        self._terrain_drawing = False  # a terrain given at start is being drawn

    # ------------------------------------------------------------------ reading
    def meta(self) -> dict:
        return {'title': self.title, 'vehicles': list(self.vehicles), 'n_true': self.n_true}

    def since(self, i: int) -> list[dict]:
        """The records from index ``i`` on."""
        with self._lock:
            return self.records[i:]

    def __len__(self):
        return len(self.records)

    def terrain_png(self) -> bytes | None:
        return self._terrain_png

    # ------------------------------------------------------------------ writing
    def _add(self, rec: dict) -> None:
        with self._lock:
            self.records.append(rec)

    def add_vehicle(self, name: str) -> bool:
        if name in self.vehicles or not T.is_vehicle_name(name):
            return False
        self.vehicles = sorted(self.vehicles + [name], key=vehicle_order)
        self._add({'k': 'vehicles', 't': self.t_last or 0.0, 'vehicles': list(self.vehicles)})
        return True

    def ingest(self, topic: str, msg) -> None:
        """One message of ``topic`` (rclpy's or a decoded one)."""
        try:
            self._ingest(topic, msg)
        except (C.MessageError, AttributeError, KeyError, TypeError, ValueError) as exc:
            self.drop(topic, exc)

    def drop(self, topic: str, exc: Exception) -> None:
        """Count a malformed message of ``topic`` (the first reason per topic is kept)."""
        self.dropped += 1
        self.drop_reasons.setdefault(topic, f'{type(exc).__name__}: {exc}')

    def _ingest(self, topic, msg):
        if topic == T.CLOCK:
            t = C.from_stamp(msg.clock)
            self.t_last = t
            self._add({'k': 'clock', 't': t})
            return
        m = _VEHICLE_TOPIC.match(topic)
        if m:
            v, kind = m.groups()
            self.add_vehicle(v)
            getattr(self, '_' + kind)(v, msg)
        elif topic == T.REPORTS:
            d = json.loads(msg.data)
            v, mode = d['vehicle'], str(d['mode'])
            if not T.is_vehicle_name(v):
                return
            if self._modes.get(v) != mode:
                self._modes[v] = mode
                self.add_vehicle(v)
                self._add({'k': 'mode', 't': float(d['t']), 'v': v, 'mode': mode})
            if self.poses_from_reports:
                self._report_pose(v, d)
        elif topic == T.EVENTS:
            d = C.loads(msg.data, 'event')
            self._add(dict(d, k='event', t=float(d['t'])))
        elif topic == T.ISO_CURVES:
            self._curves(msg)
        elif topic == T.TARGETS:
            self._add({'k': 'targets', 't': C.from_stamp(msg.header.stamp),
                       'pts': [[_r(p.position.x), _r(p.position.y)] for p in msg.poses]})
        elif topic in _GRIDS:
            self._grids[_GRIDS[topic]] = msg
            if (len(self._grids) == len(_GRIDS) and self._terrain_png is None
                    and not self._terrain_drawing):
                self._terrain()

    def _report_pose(self, v, d):
        (x, y), nxt = d['position'], d.get('next_position')
        x, y = float(x), float(y)
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError('position not finite')
        # the heading the vehicle gives its own pose (conversions.pose_stamped: 0 when still)
        hd = C.heading((x, y), (float(nxt[0]), float(nxt[1]))) if nxt is not None else None
        self._report_poses[v] = {'k': 'pose', 't': float(d['t']), 'v': v, 'x': _r(x),
                                 'y': _r(y), 'yaw': _r(hd or 0.0, 3)}

    def sample_poses(self) -> int:
        """With ``poses_from_reports``: a ``pose`` record of each vehicle's latest report
        since the last call (the live map samples the poses, as it did ``/<v>/pose``);
        returns how many."""
        latest, self._report_poses = self._report_poses, {}
        for v in self.vehicles:
            if v in latest:
                self._add(latest[v])
        return len(latest)

    def _pose(self, v, msg):
        x, y = C.pose_xy(msg, 'pose')
        self._add({'k': 'pose', 't': C.from_stamp(msg.header.stamp), 'v': v, 'x': _r(x),
                   'y': _r(y), 'yaw': _r(C.quaternion_yaw(msg.pose.orientation), 3)})

    def _path(self, v, msg):
        """A plan: rclpy's ``nav_msgs/Path``, or the feed's
        :class:`~wisar_sim.web.feed.PathArrays` of one (the same record)."""
        arrays = hasattr(msg, 'stamp_s')
        n = len(msg.x) if arrays else len(msg.poses)
        idx = list(range(n)) if n <= PATH_POINTS else np.unique(
            np.linspace(0, n - 1, PATH_POINTS).round().astype(int)).tolist()
        if arrays:
            t_msg = msg.stamp_s
            xs, ys, ts = (a[idx].tolist() for a in (msg.x, msg.y, msg.t))
        else:
            t_msg = C.from_stamp(msg.header.stamp)
            sel = [msg.poses[i] for i in idx]
            xs = [p.pose.position.x for p in sel]
            ys = [p.pose.position.y for p in sel]
            ts = [C.from_stamp(p.header.stamp) for p in sel]
        pts = [[_r(x), _r(y), _r(t, 1)] for x, y, t in zip(xs, ys, ts)]
        self._add({'k': 'path', 't': t_msg, 'v': v, 'pts': pts})

    def _odom(self, kind, v, msg):
        p, lin = msg.pose.pose.position, msg.twist.twist.linear
        vals = [p.x, p.y, lin.x, lin.y]
        if not all(math.isfinite(float(a)) for a in vals):
            raise ValueError('not finite')
        self._add({'k': kind, 't': C.from_stamp(msg.header.stamp), 'v': v, 'x': _r(p.x),
                   'y': _r(p.y), 'vx': _r(lin.x, 3), 'vy': _r(lin.y, 3)})

    def _sightings(self, v, msg):
        self._odom('sighting', v, msg)

    def _target(self, v, msg):
        self._odom('aim', v, msg)

    def _curves(self, msg):
        lines, t = [], None
        for mk in msg.markers:
            t = C.from_stamp(mk.header.stamp)
            c = mk.color
            colour = '#%02x%02x%02x' % tuple(int(round(255 * min(max(float(a), 0.0), 1.0)))
                                             for a in (c.r, c.g, c.b))
            pts = [[_r(p.x, 1), _r(p.y, 1)] for p in mk.points]
            if pts and all(q == pts[0] for q in pts):  # the 0 % curve: the LKP itself
                lines.append({'label': mk.text, 'colour': colour, 'pts': pts[:1], 'lkp': True})
            else:
                lines.append({'label': mk.text, 'colour': colour, 'pts': pts})
        if t is not None:
            self._add({'k': 'curves', 't': t, 'lines': lines})

    # ------------------------------------------------------------------ terrain
    def _terrain(self):
        from wisar_msgs_py.terrain import Terrain
        elev, origin, res = C.grid_to_array(self._grids['elevation'], 'elevation')
        trees = C.grid_to_array(self._grids['tree_cover'], 'tree_cover')[0] > 50
        obst = C.grid_to_array(self._grids['obstacles'], 'obstacles')[0] > 50
        # the elevation grid holds 0..100 from the lowest to the highest cell: its colours
        # (scaled between the extremes) are those of the metres it came from
        self.set_terrain(Terrain(origin, res, elev.astype(float), trees, obst))

    def draw_terrain_in_background(self, terrain) -> threading.Thread:
        """:meth:`set_terrain` in a thread of its own, so that the map's node can join the
        team meanwhile (the world's grids are not drawn again while it runs; they are if it
        fails)."""
        self._terrain_drawing = True

        def work():
            try:
                self.set_terrain(terrain)
            except Exception as exc:  # noqa: BLE001 - the world's grids are drawn instead
                print(f'map: the terrain could not be drawn ({type(exc).__name__}: {exc}); '
                      f"the world's grids will be", file=sys.stderr, flush=True)
            finally:
                self._terrain_drawing = False
        th = threading.Thread(target=work, name='map-terrain', daemon=True)
        th.start()
        return th

    def set_terrain(self, terrain) -> None:
        """Draw ``terrain`` (a :class:`~wisar_msgs_py.terrain.Terrain`) as the map's
        background image (from the world's grids, or a terrain file given at start)."""
        from wisar_sim.viz import terrain_raster
        ext = [float(v) for v in terrain.extent]
        h, w = np.shape(terrain.elevation_m)
        scale = min(1.0, TERRAIN_PX / max(h, w))
        px_w, px_h = max(1, int(round(w * scale))), max(1, int(round(h * scale)))
        img = terrain_raster(terrain, ext, max(px_w, px_h))
        from PIL import Image
        buf = io.BytesIO()
        # fast compression: the image is served on this machine (optimize=True took 6.3 s of
        # CPU for example1's 1600 px, level 1 0.17 s, for a file 1.5 times as large)
        Image.fromarray(img).resize((px_w, px_h)).save(buf, format='PNG', compress_level=1)
        self._terrain_png = buf.getvalue()
        self.terrain_extent = ext
        self._add({'k': 'terrain', 't': self.t_last or 0.0, 'extent': ext,
                   'url': f'/terrain.png?n={len(self.records)}'})


def map_topics(vehicles, *, poses: bool = True) -> list[str]:
    """The topics the map reads of a team of ``vehicles`` (the rest of a team's topics it
    leaves alone): the team's first, then each vehicle's, whose ``/<v>/pose`` only with
    ``poses`` (else the MapState takes the poses from the reports)."""
    out = [T.CLOCK, T.TARGETS, T.REPORTS, T.EVENTS, T.ISO_CURVES] + list(_GRIDS)
    kinds = (T.POSE, T.PATH, T.SIGHTINGS, T.TARGET) if poses else (T.PATH, T.SIGHTINGS, T.TARGET)
    for v in vehicles:
        out += [T.vehicle_topic(v, k) for k in kinds]
    return out


def state_from_bag(bag) -> MapState:
    """A MapState of a whole recording (a :class:`wisar_sim.bag.Bag`), fed by the same
    :meth:`MapState.ingest` as a live run."""
    cd = bag.custom_data
    vehicles = sorted({m.group(1) for t in bag.topics if (m := _VEHICLE_TOPIC.match(t))},
                      key=vehicle_order)
    n_true = None
    title = cd.get('wisar.scenario_name', str(bag.directory.name))
    if 'wisar.scenario_yaml' in cd:
        try:
            from wisar_msgs_py.scenario import parse_scenario_text
            n_true = int(parse_scenario_text(cd['wisar.scenario_yaml']).target.true_count)
        except Exception:  # noqa: BLE001 - the title and vehicles do without it
            n_true = None
    state = MapState(vehicles, title=f'{title} (recording {bag.directory.name})',
                     n_true=n_true)
    for topic, _, msg in bag.messages([t for t in map_topics(vehicles) if t in bag.topics]):
        state.ingest(topic, msg)
    return state

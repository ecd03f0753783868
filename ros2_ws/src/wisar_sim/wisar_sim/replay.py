"""``wisar_replay``: run one mission and draw it like the paper's Figs. 12-14.

::

    wisar_replay --scenario example1|example2|example3|FILE [--seed S] [--method M]
                 --out DIR [--no-gif]
    wisar_replay --bag BAG --out DIR [--no-gif]

With ``--bag`` it draws a recorded ROS run instead (``run_team.sh --record BAG``): the same
outputs from the bag's ``/clock``, ``/<vehicle>/pose``, ``/search/reports`` (the modes),
``/world/targets`` and ``/search/events`` (:func:`mission_from_bag`); the scenario and the
mission seed are the ones the recorder kept in the bag's metadata.

Runs one mission of the scenario with the per-step reference engine
(:func:`wisar_sim.engine.run_mission`, every vehicle stepped every step, history recorded).
The paper's examples have a true and a false target.  ``--seed S`` is the seed of the
mission, that is of its targets, as for ``run_team.sh --seed S`` (``run_mission(ctx,
rng=SeedSequence(S))``); the curves and plans stay those of the scenario's own ``seed``, which
is also the mission's seed by default.  Outputs in ``DIR``:

* ``events.jsonl``: the event log, one JSON object per line (``t``, ``type`` and fields);
* ``summary.json``: the outcome (found, how, when, by whom), the story the events tell
  (:func:`story_of`), every UAV detection with the target it really was, and the files;
* ``snapshot_N_<t>s.png``: snapshots at the moments that tell the story (the start, each UAV
  detection, each interception or abort, the find): the terrain, the iso-probability curves
  searched at that time, each vehicle's track over the last 30 s and both targets' paths
  since they left the LKP, with a close-up around the event;
* ``mission.gif``: the whole search as an animation (denser frames around events).

A bad option or scenario is refused with one line naming the key and the problem, exit 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

from wisar_sim.compare import UsageError, _int_in, _Parser, available_methods
from wisar_sim.tasks import VARIANTS, VariantPlanner, method_base

PROG = 'wisar_replay'

#: Stories of the paper's three examples (Section 5.1), as :func:`story_of` names them.
STORIES = {
    'direct': 'the first UAV detection is the true target, and a UGV confirms it',
    'false_then_true': 'a UAV finds the false target first, a UGV rejects it and both resume; '
                       'the true target is found later and confirmed',
    'lost_then_refound': 'a UAV finds the true target and loses it under trees; the '
                         'interception is aborted and a UAV finds the target again (or the '
                         'UAV sees it again while following the virtual target); a UGV '
                         'confirms it',
}
EXAMPLE_STORIES = {'example1': 'direct', 'example2': 'false_then_true',
                   'example3': 'lost_then_refound'}
TAIL_S = 30.0


# ----------------------------------------------------------------------------- analysis


def target_at(history, t: float, position, tol_m: float = 1.0):
    """Index of the target at ``position`` at time ``t`` (from the recorded ground truth),
    or None when no target is within ``tol_m``."""
    k = int(np.clip(np.searchsorted(history['t'], t - 1e-9), 0, len(history['t']) - 1))
    d = np.hypot(*(history['targets'][:, k] - np.asarray(position, float)).T)
    j = int(np.argmin(d))
    return j if d[j] <= tol_m else None


def detections_of(result) -> list[dict]:
    """Every UAV detection (and re-detection) with the target it really was."""
    h = result.history
    out = []
    for e in result.events:
        if e.type in ('detection', 'redetected'):
            j = target_at(h, e.t, e.fields['position'])
            out.append({'t': e.t, 'type': e.type, 'uav': e.fields.get('uav'),
                        'position': [float(v) for v in e.fields['position']],
                        'target': None if j is None else ('true' if j < h['n_true'] else 'false')})
    return out


def story_of(result) -> str | None:
    """Which of the paper's example stories the mission tells (a key of :data:`STORIES`),
    or None.  Needs a recorded history (the ground truth of each detection).

    * ``direct``: one UAV detection, of the true target, intercepted and confirmed;
    * ``false_then_true``: a UGV intercepts the false target first; the true target is
      detected later and confirmed;
    * ``lost_then_refound``: the tracked true target goes out of sight under trees; then the
      interception is aborted (the UGV finds nothing at the virtual target, or the UAV gives
      the virtual target up) and a UAV detects the target again later, or the UAV sees it
      again while following the virtual target; a UGV then confirms it (see
      :func:`story_detail`).
    """
    return _story(result)[0]


def story_detail(result) -> str | None:
    """How a ``lost_then_refound`` story went: ``abort:<reason>`` then a new detection (the
    paper's Example 3 is ``abort:nothing_at_estimate``), or ``redetected``."""
    return _story(result)[1]


def _story(result):
    if not result.found or result.how != 'uav_then_ugv':
        return None, None
    ev = result.events
    h = result.history
    dets = [e for e in ev if e.type == 'detection']
    truth = [target_at(h, e.t, e.fields['position']) for e in dets]
    is_true = [j is not None and j < h['n_true'] for j in truth]
    false_ix = [e for e in ev if e.type == 'intercept' and e.fields.get('target') is False]
    lost = [e for e in ev if e.type == 'track_lost']
    aborts = [e for e in ev if e.type == 'abort']
    if len(dets) == 1 and is_true[0] and not false_ix and not lost and not aborts:
        return 'direct', None
    if false_ix and is_true and is_true[-1] and not is_true[0] and not aborts and not lost:
        t_false = false_ix[0].t
        if any(d.t > t_false and ok for d, ok in zip(dets, is_true)):
            return 'false_then_true', None
    if lost and is_true and is_true[-1] and not false_ix:
        for e in lost:
            uav = e.fields.get('uav')
            # the track that was lost: the last detection by that UAV before the loss
            opened = [(d, ok) for d, ok in zip(dets, is_true)
                      if d.t <= e.t and d.fields.get('uav') == uav]
            if not opened or not opened[-1][1]:
                continue
            after = [x for x in ev if x.t >= e.t and x.fields.get('uav') == uav
                     and x.type in ('abort', 'redetected', 'intercept')]
            if not after:
                continue
            nxt = after[0]
            if nxt.type == 'redetected':
                return 'lost_then_refound', 'redetected'
            if nxt.type == 'abort' and any(d.t > nxt.t and ok for d, ok in zip(dets, is_true)):
                return 'lost_then_refound', f"abort:{nxt.fields.get('reason')}"
    return None, None


def story_moments(result, ctx) -> list[tuple[float, str, tuple | None]]:
    """The snapshot times ``(t, caption, close-up centre or None)``: the start, 1000 s in
    (when nothing has happened yet), each detection, each interception, abort and the find."""
    t0 = ctx.t_start_s
    out = [(t0, 'start: every vehicle leaves the LKP', None)]
    ev = result.events
    first = min((e.t for e in ev if e.type in ('detection', 'identified')), default=None)
    if first is None or first > t0 + 1200:
        out.append((t0 + 1000.0, 'searching', None))
    label = {'uav': 'UAV', 'ugv': 'UGV'}
    for e in ev:
        f = e.fields
        pos = tuple(f['position']) if 'position' in f else None
        name = lambda n: label[n[:3]] + '-' + n.split('_')[1] if n else '?'  # noqa: E731
        if e.type == 'detection':
            cap = f'{name(f.get("uav"))} detects a target at ({pos[0]:.0f}, {pos[1]:.0f})'
        elif e.type == 'intercept':
            cap = (f'{name(f.get("ugv"))} intercepts at ({pos[0]:.0f}, {pos[1]:.0f}): '
                   + ('the true target' if f.get('target') else 'a false target'))
        elif e.type == 'track_lost':
            cap = f'{name(f.get("uav"))} loses the target under trees: it follows a virtual target'
        elif e.type == 'redetected':
            cap = f'{name(f.get("uav"))} sees the target again'
        elif e.type == 'abort':
            why = {'nothing_at_estimate': f'{name(f.get("ugv"))} finds nothing at the virtual target',
                   'leg_end': 'the virtual target has walked past the longest possible leg',
                   'not_emerged': 'the target has not come out of the trees where expected'
                   }.get(f.get('reason'), f'reason: {f.get("reason")}')
            cap = f'interception aborted ({why}); both resume their search'
        elif e.type == 'found' and f.get('how') == 'ugv_only':
            cap = f'{name(f.get("ugv"))} finds the true target on its own'
        else:
            continue
        out.append((float(e.t), cap, pos))
    return out


def full_target_paths(ctx, rng_seed, dt_s: float = 5.0):
    """The targets' paths since they left the LKP (t = 0), every ``dt_s`` up to the end of
    the search: ``(times (n,), paths (T, n, 2))``, the same walk as the mission's world."""
    from wisar_sim.world import sample_target_paths, target_start, target_streams
    sc = ctx.scenario
    T = int(sc.target.true_count) + int(sc.target.false_count)
    times = np.unique(np.concatenate([np.arange(0.0, ctx.t_end_s, dt_s), ctx.times]))
    paths = sample_target_paths(sc.target.model, ctx.terrain, times, target_streams(rng_seed, T),
                                start_xy=target_start(sc), lkp=sc.lkp)
    return times, paths


# ----------------------------------------------------------------------------- running


def _parser():
    p = _Parser(prog=PROG, description='Replay one mission and draw it (paper Figs. 12-14).')
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument('--scenario', metavar='NAME|FILE',
                     help='example1, example2, example3, another shipped scenario or a YAML file')
    src.add_argument('--bag', metavar='BAG',
                     help='draw the ROS run recorded in this rosbag2 bag (run_team.sh --record)')
    p.add_argument('--seed', type=_int_in(0, 2**63 - 1), default=None, metavar='S',
                   help="seed of the mission's targets (default: the scenario's seed)")
    p.add_argument('--method', default=None, metavar='M',
                   help="search method (default: the scenario's)")
    p.add_argument('--out', required=True, metavar='DIR', help='output directory')
    p.add_argument('--no-gif', action='store_true', help='skip the animation')
    p.add_argument('--gif-frames', type=_int_in(10, 2000), default=120, metavar='N',
                   help='frames of the animation (default 120)')
    return p


def load(scenario_arg: str, method: str | None = None):
    """The scenario (and the comparison method name to replay, default the scenario's)."""
    from wisar_msgs_py.scenario import ScenarioError, load_scenario
    try:
        sc = load_scenario(scenario_arg)
    except ScenarioError as exc:
        raise UsageError(str(exc).splitlines()[0]) from None
    except OSError as exc:
        raise UsageError(f'--scenario: cannot read {scenario_arg}: {exc.strerror}') from None
    from wisar_msgs_py.geo import check_layers
    from wisar_msgs_py.terrain import TerrainError
    try:
        check_layers(sc)
    except TerrainError as exc:
        raise UsageError(f'{sc.source}: {exc}') from None
    if method is not None and method not in available_methods():
        raise UsageError(f'--method: unknown method {method!r} '
                         f'(known: {", ".join(available_methods())})')
    if method is not None:
        sc = dataclasses.replace(sc, method=method_base(method))
    return sc, (method or sc.method)


def replay(sc, out_dir, *, seed: int | None = None, method: str | None = None,
           gif: bool = True, gif_frames: int = 120, log=print) -> dict:
    """Run the mission of scenario ``sc`` (targets from ``SeedSequence(seed)``, default the
    scenario's seed), write the outputs, return the summary."""
    from wisar_coordinator.context import MissionContext
    from wisar_sim.engine import default_mission_seed, run_mission

    ctx = MissionContext.from_scenario(sc)
    method = sc.method if method is None else method
    if method in VARIANTS:
        ctx.team_planner = VariantPlanner(VARIANTS[method])
    seed = default_mission_seed(ctx) if seed is None else np.random.SeedSequence(int(seed))
    res = run_mission(ctx, rng=seed, record=True)
    return draw(res, ctx, seed, out_dir, method=method, gif=gif, gif_frames=gif_frames,
                log=log)


def replay_bag(bag_dir, out_dir, *, gif: bool = True, gif_frames: int = 120,
               log=print) -> dict:
    """Draw the ROS run recorded in ``bag_dir`` (see :func:`mission_from_bag`)."""
    ctx, seed, res = mission_from_bag(bag_dir)
    summary = draw(res, ctx, seed, out_dir, method=ctx.scenario.method, gif=gif,
                   gif_frames=gif_frames, log=log, source='bag')
    summary['bag'] = str(bag_dir)
    (Path(out_dir) / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    return summary


def draw(res, ctx, seed, out_dir, *, method: str, gif: bool = True, gif_frames: int = 120,
         log=print, source: str = 'ground truth') -> dict:
    """The outputs of a mission (``res``: a MissionResult with its history; ``seed``: the
    SeedSequence of its targets): event log, snapshots, GIF and summary in ``out_dir``.
    The targets' paths since the LKP are walked again from ``seed`` and checked against the
    mission's (``source`` names where those came from, for the error)."""
    from wisar_sim import viz

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = ctx.scenario
    with (out / 'events.jsonl').open('w') as f:
        for e in res.events:
            f.write(e.to_json() + '\n')
    for e in res.events:
        log(format_event(e))
    story = story_of(res)
    times, paths = full_target_paths(ctx, seed)
    # The re-walked paths are the world's: check at the mission's steps.
    k_hist = np.searchsorted(times, res.history['t'])
    if not np.allclose(paths[:, k_hist], res.history['targets'], atol=1e-6):
        raise RuntimeError(f're-walked target paths differ from the mission\'s ({source})')
    plan = ctx.team_plan(sc.method)
    pcts = curve_percentiles(sc, plan)
    moments = story_moments(res, ctx)
    files = []
    for i, (t, caption, centre) in enumerate(moments, 1):
        p = out / f'snapshot_{i}_{t:.0f}s.png'
        viz.mission_snapshot(p, ctx, res.history, (times, paths), t, pcts=pcts,
                             caption=caption, centre=centre, tail_s=TAIL_S)
        files.append(p.name)
    if gif:
        p = out / 'mission.gif'
        viz.mission_gif(p, ctx, res.history, (times, paths), pcts=pcts,
                        frame_times=gif_times(res, ctx, gif_frames), tail_s=TAIL_S)
        files.append(p.name)
    summary = {
        'scenario': sc.name, 'seed': int(seed.entropy), 'scenario_seed': int(sc.seed),
        'method': method,
        'found': bool(res.found), 'how': res.how,
        'found_time_s': res.found_time_s, 'found_by': res.found_by,
        'intercept_s': None if res.intercept_s is None else round(float(res.intercept_s), 3),
        'story': story, 'story_detail': story_detail(res), 'story_text': STORIES.get(story),
        'expected_story': EXAMPLE_STORIES.get(sc.name),
        'detections': detections_of(res),
        'files': ['events.jsonl', 'summary.json'] + files,
    }
    (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    return summary


# ----------------------------------------------------------------------------- recordings


def scenario_of_bag(bag):
    """The scenario and mission seed a recorded run used (the recorder keeps both in the
    bag's ``custom_data``)."""
    from wisar_msgs_py.scenario import ScenarioError, parse_scenario_text
    cd = bag.custom_data
    try:
        text, seed = cd['wisar.scenario_yaml'], int(cd['wisar.mission_seed'])
    except (KeyError, ValueError):
        raise UsageError(f'--bag: {bag.directory} was not recorded by run_team.sh --record '
                         f'(no scenario in its metadata)') from None
    base = Path(cd['wisar.scenario_dir']) if cd.get('wisar.scenario_dir') else None
    try:
        sc = parse_scenario_text(text, f'{bag.directory}: scenario', base)
    except ScenarioError as exc:
        raise UsageError(f'--bag: {str(exc).splitlines()[0]}') from None
    return sc, seed


def mission_from_bag(bag_dir):
    """``(ctx, seed, result)`` of a recorded ROS run: the MissionContext of its scenario, the
    SeedSequence of its targets and a MissionResult with the history the engine would have
    recorded, read from the bag: the step times from ``/clock``, each vehicle's position
    from its ``pose`` (the position at the step time; a vehicle that stops reporting stays
    where it was), its mode from its reports, the targets from ``/world/targets``, the events
    from ``/search/events``.  The bag's terrain must be its scenario's."""
    from wisar_coordinator.context import MissionContext
    from wisar_msgs_py import conversions as C
    from wisar_msgs_py import topics as T
    from wisar_msgs_py.types import Event
    from wisar_sim.bag import Bag, BagError
    from wisar_sim.engine import MissionResult

    try:
        bag = Bag.open(bag_dir)
    except BagError as exc:
        raise UsageError(f'--bag: {exc}') from None
    sc, seed = scenario_of_bag(bag)
    ctx = MissionContext.from_scenario(sc)
    names = [v.name for v in ctx.vehicles]
    index = {n: i for i, n in enumerate(names)}
    pose_topics = {T.vehicle_topic(n, T.POSE): n for n in names}
    wanted = [T.CLOCK, T.TARGETS, T.REPORTS, T.EVENTS, T.OBSTACLES, T.TREE_COVER]
    wanted += list(pose_topics)
    steps, poses, modes, targets, events, grids = set(), {}, {}, {}, [], {}
    for topic, _, m in bag.messages(wanted):
        if topic == T.CLOCK:
            steps.add(ctx.step_of(C.from_stamp(m.clock)))
        elif topic in pose_topics:
            k = ctx.step_of(C.from_stamp(m.header.stamp))
            poses[(index[pose_topics[topic]], k)] = (m.pose.position.x, m.pose.position.y)
        elif topic == T.REPORTS:
            d = C.loads(m.data, 'report')
            if d.get('vehicle') in index:
                modes[(index[d['vehicle']], int(d['k']))] = d['mode']
        elif topic == T.TARGETS:
            k = ctx.step_of(C.from_stamp(m.header.stamp))
            targets[k] = [(p.position.x, p.position.y) for p in m.poses]
        elif topic == T.EVENTS:
            events.append(Event.from_dict(C.loads(m.data, 'event')))
        else:
            grids[topic] = C.grid_to_array(m, topic)[0]
    if not steps:
        raise UsageError(f'--bag: {bag_dir}: no /clock in the bag (the search never started)')
    tr = ctx.terrain
    for topic, layer in ((T.OBSTACLES, tr.obstacles), (T.TREE_COVER, tr.trees)):
        if topic in grids and not np.array_equal(grids[topic] > 0, layer):
            raise UsageError(f'--bag: {topic} differs from the terrain of the bag\'s scenario')
    ks = np.array(sorted(steps))
    K = ks.size
    xy = np.empty((len(names), K, 2))
    mode_rows = []
    for i, v in enumerate(ctx.vehicles):
        last, last_mode, row = (float(v.start[0]), float(v.start[1])), 'search', []
        for j, k in enumerate(ks.tolist()):
            last = poses.get((i, k), last)
            last_mode = modes.get((i, k), last_mode)
            xy[i, j] = last
            row.append(last_mode)
        mode_rows.append(row)
    n_tg = max((len(v) for v in targets.values()), default=0)
    tg = np.full((n_tg, K, 2), np.nan)
    for j, k in enumerate(ks.tolist()):
        if k in targets:
            tg[:, j] = targets[k]
    history = {'t': ctx.times[ks].copy(), 'names': names, 'vehicles': xy, 'modes': mode_rows,
               'targets': tg, 'n_true': int(sc.target.true_count)}
    found = next((e for e in events if e.type == 'found'), None)
    if found is None:
        res = MissionResult(False, events=events, steps=K, history=history)
    else:
        f = found.fields
        det = [e.t for e in events if e.type == 'detection' and e.t <= found.t
               and f.get('uav') and e.fields.get('uav') == f.get('uav')]
        inter = found.t - det[-1] if f.get('how') == 'uav_then_ugv' and det else None
        res = MissionResult(True, found.t, {'uav': f.get('uav'), 'ugv': f.get('ugv')},
                            f.get('how'), inter, events,
                            sum(e.type == 'detection' for e in events), K, history)
    return ctx, np.random.SeedSequence(seed), res


def curve_percentiles(sc, plan) -> dict:
    """Percentiles to draw: the UGVs' curves and the edges of the UAVs' ranges."""
    from wisar_coordinator.decisions import plan_assignments
    a = plan_assignments(plan)
    ugv = sorted({float(v) for v in a['curves'].values() if v is not None})
    if not ugv and sc.team.ugv_curves_pct:
        ugv = [float(v) for v in sc.team.ugv_curves_pct]
    edges = set()
    for r in a['ranges'].values():
        if r is not None:
            edges.update(float(v) for v in r)
    if not edges and sc.team.uav_ranges_pct:
        for r in sc.team.uav_ranges_pct:
            edges.update(float(v) for v in r)
    edges.discard(0.0)
    return {'ugv': ugv, 'uav_edges': sorted(edges)}


def gif_times(result, ctx, n_frames: int) -> np.ndarray:
    """Frame times: a third of the frames spread over the search, the rest near events."""
    t0 = ctx.t_start_s
    t1 = float(result.history['t'][-1])
    base = np.linspace(t0, t1, max(2, n_frames // 3))
    marks = [e.t for e in result.events if e.type in ('detection', 'intercept', 'abort',
                                                      'track_lost', 'redetected', 'found')]
    dense = []
    if marks:
        per = max(4, (n_frames - base.size) // len(marks))
        for m in marks:
            dense.append(np.linspace(max(t0, m - 20.0), min(t1, m + 40.0), per))
    ts = np.unique(np.round(np.concatenate([base] + dense), 1))
    return ts[(ts >= t0) & (ts <= t1)]


def format_event(e) -> str:
    f = dict(e.fields)
    parts = []
    for k in ('uav', 'ugv', 'vehicle'):
        if f.get(k):
            parts.append(f'{k}={f.pop(k)}')
        else:
            f.pop(k, None)
    if 'position' in f:
        x, y = f.pop('position')
        parts.append(f'at ({x:.0f}, {y:.0f})')
    for k, v in f.items():
        if isinstance(v, float):
            v = f'{v:.1f}'
        parts.append(f'{k}={v}')
    return f'{e.t:8.0f} s  {e.type:<11s} ' + ' '.join(parts)


def main(argv=None) -> int:
    try:
        args = _parser().parse_args(argv)
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise UsageError(f'--out: {args.out} exists and is not a directory')
        if args.bag is not None:
            if args.seed is not None or args.method is not None:
                raise UsageError('--bag: the seed and method are the recording\'s '
                                 '(--seed and --method do not apply)')
            s = replay_bag(args.bag, out, gif=not args.no_gif, gif_frames=args.gif_frames)
        else:
            sc, method = load(args.scenario, args.method)
    except UsageError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    if args.bag is None:
        from wisar_msgs_py.terrain import TerrainError
        try:
            s = replay(sc, out, seed=args.seed, method=method, gif=not args.no_gif,
                       gif_frames=args.gif_frames)
        except TerrainError as exc:  # the team on its terrain (check_ground_starts)
            print(f'{PROG}: {str(exc).splitlines()[0]}', file=sys.stderr)
            return 2
    if s['found']:
        print(f"found at {s['found_time_s']:.0f} s by {s['found_by']['ugv']} ({s['how']}"
              + (f", {s['intercept_s']:.0f} s after the UAV detection" if s['intercept_s']
                 is not None else '') + ')')
    else:
        print('not found')
    if s['expected_story']:
        ok = s['story'] == s['expected_story']
        print(f"story: {s['story'] or 'none of the examples'}"
              + (f" ({s['story_detail']})" if s['story_detail'] else '')
              + ('' if ok else f" (the paper's {s['scenario']} is {s['expected_story']})"))
    print(f'wrote {out}: ' + ', '.join(s['files']))
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""The replay tool: the story classifier, snapshot moments, bad input, and the paper's
examples with their shipped seeds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from wisar_msgs_py.types import Event
from wisar_sim import replay
from wisar_sim.engine import MissionResult

ROOT = Path(__file__).resolve().parents[1]


def _history(true_xy, false_xy, t0=8000.0, n=100):
    """A recorded history with two still targets (true first)."""
    t = t0 + np.arange(n, dtype=float)
    tg = np.stack([np.broadcast_to(true_xy, (n, 2)), np.broadcast_to(false_xy, (n, 2))])
    return {'t': t, 'names': ['uav_1', 'ugv_1'], 'vehicles': np.zeros((2, n, 2)),
            'modes': [['search'] * n, ['search'] * n], 'targets': tg.astype(float),
            'n_true': 1}


T, F = (100.0, 50.0), (-300.0, 20.0)


def _result(events, how='uav_then_ugv', found=True):
    return MissionResult(found, 8050.0 if found else None, {'uav': 'uav_1', 'ugv': 'ugv_1'},
                         how if found else None, 20.0 if how == 'uav_then_ugv' else None,
                         events, history=_history(T, F))


def E(typ, t, **f):
    return Event(typ, float(t), f)


def test_story_direct():
    ev = [E('detection', 8010, uav='uav_1', position=T),
          E('dispatch', 8010, uav='uav_1', ugv='ugv_1', position=T),
          E('intercept', 8050, uav='uav_1', ugv='ugv_1', position=T, target=True),
          E('identified', 8050, ugv='ugv_1', position=T, target=True),
          E('found', 8050, uav='uav_1', ugv='ugv_1', position=T, how='uav_then_ugv')]
    assert replay.story_of(_result(ev)) == 'direct'
    # the same events, but the detection was of the false target's position: not direct
    ev2 = [E('detection', 8010, uav='uav_1', position=F)] + ev[1:]
    assert replay.story_of(_result(ev2)) is None


def test_story_false_then_true():
    ev = [E('detection', 8005, uav='uav_1', position=F),
          E('dispatch', 8005, uav='uav_1', ugv='ugv_1', position=F),
          E('intercept', 8015, uav='uav_1', ugv='ugv_1', position=F, target=False),
          E('identified', 8015, ugv='ugv_1', position=F, target=False),
          E('replan', 8015, vehicles=['uav_1', 'ugv_1'], reason='false_positive'),
          E('detection', 8030, uav='uav_1', position=T),
          E('intercept', 8050, uav='uav_1', ugv='ugv_1', position=T, target=True),
          E('identified', 8050, ugv='ugv_1', position=T, target=True),
          E('found', 8050, uav='uav_1', ugv='ugv_1', position=T, how='uav_then_ugv')]
    assert replay.story_of(_result(ev)) == 'false_then_true'
    assert replay.story_of(_result(ev, how='ugv_only')) is None
    assert replay.story_of(_result(ev[:5], found=False)) is None


def test_story_lost_then_refound():
    ev = [E('detection', 8005, uav='uav_1', position=T),
          E('dispatch', 8005, uav='uav_1', ugv='ugv_1', position=T),
          E('track_lost', 8010, uav='uav_1', ugv='ugv_1', position=T),
          E('abort', 8020, uav='uav_1', ugv='ugv_1', reason='nothing_at_estimate',
            position=(130.0, 50.0)),
          E('replan', 8020, vehicles=['uav_1', 'ugv_1'], reason='abort'),
          E('detection', 8040, uav='uav_1', position=T),
          E('intercept', 8050, uav='uav_1', ugv='ugv_1', position=T, target=True),
          E('identified', 8050, ugv='ugv_1', position=T, target=True),
          E('found', 8050, uav='uav_1', ugv='ugv_1', position=T, how='uav_then_ugv')]
    assert replay.story_of(_result(ev)) == 'lost_then_refound'
    assert replay.story_detail(_result(ev)) == 'abort:nothing_at_estimate'
    # the UAV gave the virtual target up: the same story, another abort
    ev2 = list(ev)
    ev2[3] = E('abort', 8020, uav='uav_1', ugv='ugv_1', reason='not_emerged', position=T)
    assert replay.story_of(_result(ev2)) == 'lost_then_refound'
    assert replay.story_detail(_result(ev2)) == 'abort:not_emerged'
    # lost, then seen again while the UAV follows the virtual target
    ev3 = ev[:3] + [E('redetected', 8015, uav='uav_1', ugv='ugv_1', position=T)] + ev[6:]
    assert replay.story_of(_result(ev3)) == 'lost_then_refound'
    assert replay.story_detail(_result(ev3)) == 'redetected'
    # lost, then intercepted under the trees (nothing re-found): not the story
    ev4 = ev[:3] + ev[6:]
    assert replay.story_of(_result(ev4)) is None
    # the lost track was the false target's: not the story
    ev5 = [E('detection', 8005, uav='uav_1', position=F)] + ev[1:]
    assert replay.story_of(_result(ev5)) is None
    # aborted, but never found again by a UAV (a UGV finds it on its own): not the story
    ev6 = ev[:5] + [E('identified', 8050, ugv='ugv_1', position=T, target=True),
                    E('found', 8050, uav=None, ugv='ugv_1', position=T, how='ugv_only')]
    assert replay.story_of(_result(ev6, how='ugv_only')) is None


def test_story_moments_follow_the_events():
    class Ctx:
        t_start_s = 8000.0
    ev = [E('detection', 8761, uav='uav_1', position=F),
          E('intercept', 8777, uav='uav_1', ugv='ugv_3', position=F, target=False),
          E('detection', 9857, uav='uav_3', position=T),
          E('intercept', 9993, uav='uav_3', ugv='ugv_10', position=T, target=True),
          E('found', 9993, uav='uav_3', ugv='ugv_10', position=T, how='uav_then_ugv')]
    m = replay.story_moments(_result(ev), Ctx())
    assert [round(t) for t, _, _ in m] == [8000, 8761, 8777, 9857, 9993]
    assert 'UAV-1 detects' in m[1][1] and 'false target' in m[2][1]
    assert 'UGV-10 intercepts' in m[4][1] and 'true target' in m[4][1]
    assert m[0][2] is None and m[3][2] == T


def test_gif_frames_cluster_around_events():
    class Ctx:
        t_start_s = 8000.0
    ev = [E('detection', 9000, uav='uav_1', position=T),
          E('found', 9050, uav='uav_1', ugv='ugv_1', position=T, how='uav_then_ugv')]
    r = _result(ev)
    r.history['t'] = 8000.0 + np.arange(3001, dtype=float)
    ts = replay.gif_times(r, Ctx(), 90)
    assert ts[0] == 8000.0 and ts[-1] == 11000.0
    assert np.all(np.diff(ts) > 0)
    near = np.sum((ts >= 8980) & (ts <= 9090))
    assert near > 0.4 * ts.size  # most frames near the events, few over the quiet hours


@pytest.mark.parametrize('argv,key', [
    (['--scenario', 'nope'], 'nope'),
    (['--scenario', 'example1', '--seed', 'x'], '--seed'),
    (['--scenario', 'example1', '--method', 'bogus'], '--method'),
    (['--scenario', 'example1', '--gif-frames', '1'], '--gif-frames'),
    (['--seed', '3'], '--scenario'),
])
def test_bad_input_is_refused_in_one_line(argv, key, tmp_path, capsys):
    assert replay.main(argv + ['--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0] and err[0].startswith('wisar_replay: ')
    assert not (tmp_path / 'o').exists()


def test_bad_scenario_file_is_refused(tmp_path, capsys):
    text = (ROOT / 'ros2_ws/src/wisar_msgs_py/wisar_msgs_py/data/example1.yaml').read_text()
    p = tmp_path / 'bad.yaml'
    p.write_text(text.replace('false_count: 1', 'false_count: -1'))
    assert replay.main(['--scenario', str(p), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'target.false_count' in err[0]


# ----------------------------------------------------------------------------- shipped examples


@pytest.mark.slow
@pytest.mark.parametrize('name', ['example1', 'example2', 'example3'])
def test_shipped_example_seeds_tell_their_stories(name):
    """The examples' seeds were chosen so that each tells the story of the paper's example
    (docs/results.md); the fast batch path gives exactly the reference loop's mission."""
    from wisar_coordinator.context import MissionContext
    from wisar_msgs_py.scenario import load_scenario
    from wisar_sim.engine import batch_target_paths, default_mission_seed, run_targets
    ctx = MissionContext.from_scenario(load_scenario(name))
    seed = default_mission_seed(ctx)
    r = run_targets(ctx, ctx.method, [seed])[0]
    r.history = {'t': ctx.times, 'targets': batch_target_paths(ctx, [seed])[0],
                 'n_true': int(ctx.scenario.target.true_count)}
    assert replay.story_of(r) == replay.EXAMPLE_STORIES[name], [e.to_dict() for e in r.events]


@pytest.mark.slow
def test_replay_writes_events_snapshots_and_gif(tmp_path, capsys):
    out = tmp_path / 'ex3'
    assert replay.main(['--scenario', 'example3', '--out', str(out), '--gif-frames', '12']) == 0
    printed = capsys.readouterr().out
    assert 'story: lost_then_refound' in printed
    s = json.loads((out / 'summary.json').read_text())
    assert s['story'] == s['expected_story'] == 'lost_then_refound'
    assert s['found'] and s['how'] == 'uav_then_ugv'
    events = [json.loads(line) for line in (out / 'events.jsonl').read_text().splitlines()]
    types = [e['type'] for e in events]
    assert types[-2:] == ['found', 'search_end'] and 'track_lost' in types and 'abort' in types
    assert events[-1]['reason'] == 'found'
    assert events[-1]['t'] == events[-2]['t'] == s['found_time_s']
    # the detections are attributed to the targets they really were
    assert s['detections'][0]['target'] == 'true'
    snaps = sorted(out.glob('snapshot_*.png'))
    # start, each detection, the loss, the abort, the interception
    assert len(snaps) >= 5 and len(snaps) == len([f for f in s['files'] if f.startswith('snap')])
    for p in snaps:
        assert p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    from PIL import Image
    with Image.open(out / 'mission.gif') as im:
        assert im.format == 'GIF' and im.n_frames >= 10

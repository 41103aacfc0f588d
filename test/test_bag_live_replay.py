"""Live == replay: a run recorded by ``gerotor up`` and replayed gives the same numbers.

Each of the four scenarios runs live (sim_rig, band_rms, tsa, detector and the recorder as
separate processes over DDS); the bag it recorded is then replayed offline. Every frame
feature the live tsa and band_rms published (recorded in the bag) must equal the replay's,
frame by frame, and the alerts the live detector raised (recorded too) must be the replay's
alerts: same names and levels, starting within one analysis frame.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest
from conftest import BIN

from gerotor_ros.bag.replay import replay_bag
from gerotor_ros.bag.store import deserialize, read_messages, typestore
from gerotor_ros.core.monitoring.alarms import level_name
from gerotor_ros.core.monitoring.config import MonitoringParams

SCENARIOS = {
    # scenario: simulated seconds (long enough for the alerts the scenario raises)
    'healthy_700': 4.0,
    'backlash_impacts': 4.0,
    'cavitation_onset': 11.0,
    'runup_700_3000': 6.0,
}
FRAME_S = MonitoringParams().tsa['frame_s']


def _live_run(tmp_path: Path, scenario: str, seconds: float, env: dict[str, str]) -> Path:
    bag = tmp_path / 'bag'
    done = subprocess.run(
        [str(BIN / 'gerotor'), 'up', scenario, '--duration', str(seconds),
         '--out', str(tmp_path / 'live'), '--record', str(bag)],
        capture_output=True, text=True, env=env, timeout=180,
    )  # fmt: skip
    logs = '\n'.join(
        f'--- {p.name}\n{p.read_text(errors="replace")[-3000:]}'
        for p in sorted((tmp_path / 'live' / 'logs').glob('*.log'))
    )
    assert done.returncode == 0, done.stdout + done.stderr + logs
    return bag


def _recorded(bag: Path) -> tuple[dict[str, list], list[tuple[str, str, float]]]:
    """Return the recorded feature messages per topic and the alert changes of the bag."""
    store = typestore()
    features: dict[str, list] = {}
    alerts = []
    for msg in read_messages(bag):
        if msg.topic.startswith(('/gerotor/monitor/', '/gerotor/band_rms/')):
            m = deserialize(msg, store)
            stamp = int(m.header.stamp.sec) * 10**9 + int(m.header.stamp.nanosec)
            features.setdefault(msg.topic, []).append((stamp, dict(zip(m.name, m.position))))
        elif msg.topic == '/gerotor/alerts':
            for s in deserialize(msg, store).status:
                kv = {k.key: k.value for k in s.values}
                if s.name.startswith(('gerotor/cavitation', 'gerotor/backlash', 'gerotor/sensor')):
                    alerts.append(
                        (s.name, level_name(s.level), float(kv.get('data_time_s', 'nan')))
                    )
    return features, alerts


def _same(a: dict[str, float], b: dict[str, float]) -> bool:
    return a.keys() == b.keys() and all(
        (math.isnan(a[k]) and math.isnan(b[k])) or a[k] == pytest.approx(b[k], rel=1e-9, abs=1e-12)
        for k in a
    )


@pytest.mark.parametrize('scenario', list(SCENARIOS))
def test_a_live_run_and_the_replay_of_its_bag_give_the_same_features_and_alerts(
    ros_env, tmp_path, scenario
):
    bag = _live_run(tmp_path, scenario, SCENARIOS[scenario], ros_env)
    features, live_alerts = _recorded(bag)
    result, contents = replay_bag(bag, keep_frames=True)
    assert result.gaps == [] and result.rejected == {}, (result.gaps, result.problems)

    # tsa frames: monitor/<channel>, every frame of every channel, the same values.
    replay_frames: dict[str, list] = {}
    for channel, stamp, values in result.frames:
        replay_frames.setdefault(f'/gerotor/monitor/{channel}', []).append((stamp, values))
    assert set(replay_frames) == {t for t in features if '/monitor/' in t}
    for topic, frames in replay_frames.items():
        live = features[topic]
        assert [s for s, _ in live] == [s for s, _ in frames], topic
        bad = [s for (s, a), (_, b) in zip(live, frames) if not _same(a, b)]
        assert not bad, f'{topic}: {len(bad)} of {len(frames)} frames differ'

    # band_rms frames: band_rms/<channel>, published names carry the unit.
    suffix = {'accel_x': 'm_s2', 'accel_y': 'm_s2', 'mic': 'pa'}
    for channel, unit in suffix.items():
        live = features[f'/gerotor/band_rms/{channel}']
        mine = [(s, v) for c, s, v in result.band_frames if c == channel]
        assert [s for s, _ in live] == [s for s, _ in mine], channel
        for (_, a), (_, b) in zip(live, mine):
            renamed = {k if k == 'dba' else f'{k}_{unit}': v for k, v in b.items()}
            assert _same(a, renamed), channel

    # Alerts: every live change to WARN/ERROR is a replay alert of the same name and level,
    # starting within one analysis frame, and the other way round.
    t0 = result.t0_ns * 1e-9
    raised_live = sorted((n, lv, t - t0) for n, lv, t in live_alerts if lv in ('WARN', 'ERROR'))
    raised_replay = sorted((a['name'], a['level'], a['start_s']) for a in result.alerts)
    assert [(n, lv) for n, lv, _ in raised_live] == [(n, lv) for n, lv, _ in raised_replay], (
        raised_live,
        raised_replay,
    )
    for (_, _, a), (_, _, b) in zip(raised_live, raised_replay):
        assert abs(a - b) <= FRAME_S + 1e-3  # times rounded differently on each side
    # A normal end of the run is not an alarm: no STALE alert was published.
    assert not [a for a in live_alerts if a[1] == 'STALE'], live_alerts
    if scenario == 'cavitation_onset':
        assert ('gerotor/cavitation', 'ERROR') in [(n, lv) for n, lv, _ in raised_replay]
    if scenario == 'backlash_impacts':
        assert 'gerotor/backlash_impact' in [n for n, _, _ in raised_replay]

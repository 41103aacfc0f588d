"""The live-view layouts shipped in ``config/``: Foxglove and PlotJuggler.

The Foxglove layout is built with foxglove-sdk's layout model. ``python -m
gerotor_ros.ros.live_layouts`` writes both; a test checks that the shipped files are what this
writes.
"""

from __future__ import annotations

from pathlib import Path

from gerotor_ros.paths import config_dir

CHANNEL = 'accel_x'
"""The channel the layouts show (the detector's default); edit the topics for another."""


def foxglove_layout(channel: str = CHANNEL) -> str:
    """Return the Foxglove layout (JSON): levels, indicators, alarms, waveform, spectrum."""
    from foxglove import layouts as fl

    def series(path: str, label: str) -> fl.PlotSeries:
        return fl.PlotSeries(value=path, label=label)

    def alarm(rule: str, title: str) -> fl.IndicatorPanel:
        return fl.IndicatorPanel(title=title, config=fl.IndicatorConfig(
            path=f'/gerotor/alerts{{name=="gerotor/{rule}"}}.level', style='background',
            rules=[fl.IndicatorRule(raw_value='ERROR', operator='=', color='#d62728',
                                    label='ERROR: danger'),
                   fl.IndicatorRule(raw_value='WARN', operator='=', color='#ff7f0e',
                                    label='WARN: alert')],
            fallback_color='#2ca02c', fallback_label='OK'))  # fmt: skip

    levels = fl.PlotPanel(title=f'{channel} band levels (m/s^2)', config=fl.PlotConfig(
        paths=[series(f'/gerotor/band_rms/{channel}.{k}_m_s2', k)
               for k in ('rms_overall', 'rms1', 'rms2')],
        y_axis_label='m/s^2', show_legend=True))  # fmt: skip
    indicators = fl.PlotPanel(title='detector indicators (-)', config=fl.PlotConfig(
        paths=[series(f'/gerotor/monitor/{channel}.hf_cavitation_index', 'cavitation index'),
               series(f'/gerotor/monitor/{channel}.hf_impact_index', 'impact index')],
        y_axis_label='index (-)', show_legend=True))  # fmt: skip
    waveform = fl.PlotPanel(title=f'{channel} waveform (m/s^2, min/max decimated)',
                            config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f'/gerotor/waveform/{channel}.value[:]', label='value',
                             x_value_path=f'/gerotor/waveform/{channel}.t_s[:]')],
        x_axis_val='custom', x_axis_label='time (s)', y_axis_label='m/s^2',
        time_range='latest'))  # fmt: skip
    spectrum = fl.PlotPanel(title=f'{channel} amplitude spectrum (m/s^2)', config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f'/gerotor/spectrum/{channel}.amplitude[:]',
                             label='amplitude',
                             x_value_path=f'/gerotor/spectrum/{channel}.frequency_hz[:]')],
        x_axis_val='custom', x_axis_label='frequency (Hz)', y_axis_label='m/s^2',
        time_range='latest'))  # fmt: skip
    alarms, impacts = (
        alarm('cavitation', 'cavitation'),
        alarm('backlash_impact', 'backlash impact'),
    )
    left = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(content=fl.SplitContainer(direction='row', items=[
            fl.SplitItem(content=alarms), fl.SplitItem(content=impacts)]), proportion=0.4),
        fl.SplitItem(content=levels), fl.SplitItem(content=indicators)])  # fmt: skip
    right = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(content=waveform), fl.SplitItem(content=spectrum)])  # fmt: skip
    layout = fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(content=left), fl.SplitItem(content=right)]))  # fmt: skip
    return str(layout.to_json()) + '\n'


def plotjuggler_layout(channel: str = CHANNEL) -> str:
    """Return a PlotJuggler layout (XML) of the ROS topics: levels and indicators over time.

    PlotJuggler names a JointState value ``<topic>/<name>/position``.
    """

    def curve(topic: str, name: str, colour: str) -> str:
        return f'        <curve name="{topic}/{name}/position" color="{colour}"/>\n'

    def plot(curves: str) -> str:
        return ('      <DockArea name="...">\n        <plot mode="TimeSeries" style="Lines">\n'
                f'{curves}        </plot>\n      </DockArea>\n')  # fmt: skip

    colours = (('rms_overall', '#1f77b4'), ('rms1', '#ff7f0e'), ('rms2', '#2ca02c'))
    levels = ''.join(curve(f'/gerotor/band_rms/{channel}', f'{k}_m_s2', c) for k, c in colours)
    indices = curve(f'/gerotor/monitor/{channel}', 'hf_cavitation_index', '#d62728') + curve(
        f'/gerotor/monitor/{channel}', 'hf_impact_index', '#9467bd'
    )
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<root>\n'
        ' <tabbed_widget name="Main Window" parent="main_window">\n'
        '  <Tab tab_name="gerotor" containers="1">\n   <Container>\n'
        '    <DockSplitter orientation="-" sizes="0.5;0.5" count="2">\n'
        f'{plot(levels)}{plot(indices)}'
        '    </DockSplitter>\n   </Container>\n  </Tab>\n  <currentTabIndex index="0"/>\n'
        ' </tabbed_widget>\n <use_relative_time_offset enabled="1"/>\n <Plugins>\n'
        '  <plugin ID="ROS2 Topic Subscriber">\n'
        '   <use_header_stamp value="true"/>\n   <selected_topics>\n'
        f'    <topic name="/gerotor/band_rms/{channel}"/>\n'
        f'    <topic name="/gerotor/monitor/{channel}"/>\n'
        '   </selected_topics>\n  </plugin>\n </Plugins>\n</root>\n'
    )  # fmt: skip


LAYOUTS = {
    'foxglove/gerotor_layout.json': foxglove_layout,
    'plotjuggler/gerotor_layout.xml': plotjuggler_layout,
}


def write(config: Path | None = None) -> list[Path]:
    """Write every layout under ``config`` (default: the package's config directory)."""
    config = config or config_dir()
    paths = []
    for name, make in LAYOUTS.items():
        path = config / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(make())
        paths.append(path)
    return paths


if __name__ == '__main__':
    for written in write():
        print(f'wrote {written}')

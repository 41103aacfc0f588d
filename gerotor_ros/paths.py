"""Where the package's data files are: the source tree, or the ROS share directory."""

from __future__ import annotations

from pathlib import Path

from gerotor_ros.core.errors import GerotorError


def config_dir() -> Path:
    """Return the directory of the shipped ``config/*.yaml`` files.

    A source checkout (editable install) has them next to the package; a colcon or ROS install
    has them under ``share/gerotor_ros/config``.
    """
    here = Path(__file__).resolve().parent.parent / 'config'
    if (here / 'sim_rig.yaml').exists():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('gerotor_ros')) / 'config'
    except Exception as exc:  # ament_index raises its own lookup error
        raise GerotorError(f'cannot find the gerotor_ros config directory: {exc}') from None


def scenario_file(name: str) -> Path:
    """Return ``config/scenarios/<name>.yaml`` (or ``name`` itself when it is a path)."""
    path = Path(name)
    if path.suffix in ('.yaml', '.yml') and path.exists():
        return path
    candidate = config_dir() / 'scenarios' / f'{name}.yaml'
    if not candidate.exists():
        known = sorted(p.stem for p in (config_dir() / 'scenarios').glob('*.yaml'))
        raise GerotorError(f'unknown scenario {name!r}; known: {", ".join(known)}')
    return candidate

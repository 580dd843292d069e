"""Every node's parameters, read from the declarations themselves, as Markdown tables (docs/reference/parameters.md).

Each node is built, not started (no rig opened, no bag created: :class:`~pneumatic_arc.nodes.loop.Starting`),
with a scenario file and a bag path given, and its declared parameters are read back with their
descriptors; ``kalman_node`` is built a second time with ``model_input: true``, with which it
declares its model's files. ``python -m pneumatic_arc.nodes.parameter_table`` rewrites the tables
in docs/reference/parameters.md; ``test/test_parameter_docs.py`` holds the two together, and holds the launch file
and the session's arguments to the names the nodes declare.
"""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pneumatic_arc.control import registry
from pneumatic_arc.experiment import domains

NODES = ('plant_node', 'kalman_node', 'trajectory_node', *dict.fromkeys(s.node for s in registry.REGISTRY.values()),
         'recorder_node')
REQUIRED = ('scenario_file', 'bag_path')
"""Given to build the nodes; in the tables, required (:func:`pneumatic_arc.nodes.parameters.declare_required`)."""
BEGIN = '<!-- BEGIN parameter tables: written by `python -m pneumatic_arc.nodes.parameter_table` -->'
END = '<!-- END parameter tables -->'
MODEL_ONLY = ' (declared with `model_input: true`)'
RCLPY_OWN = {'use_sim_time': "rclpy's own: the node's clock follows /clock (true in a session: docs/graph.md, Time)"}
"""What rclpy declares in every node without a description."""


@dataclass(frozen=True)
class Declared:
    """One declared parameter as a reader of the reference needs it."""

    name: str
    default: str
    live: bool
    """Not read-only: ``ros2 param set`` may change it while the node runs."""
    range: str
    description: str


def _text(value: Any, config_dir: Path) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        shown = value.replace(str(config_dir), 'config')
        return f'`{shown}`' if shown else "`''`"
    if isinstance(value, list):
        return '`[' + ', '.join(repr(v) for v in value) + ']`'
    return f'`{value!r}`'


def _read(node: Any, config_dir: Path) -> list[Declared]:
    from rclpy.parameter import Parameter

    out = []
    for name in node.list_parameters([], 0).names:
        desc = node.describe_parameter(name)
        span = ''.join(f'{r.from_value:g}..{r.to_value:g}' for r in desc.floating_point_range[:1])
        span += ''.join(f'{r.from_value}..{r.to_value}' for r in desc.integer_range[:1])
        value = node.get_parameter(name).value
        shown = 'required' if name in REQUIRED else _text(value, config_dir)
        if node.get_parameter(name).type_ == Parameter.Type.NOT_SET:
            shown = ''
        about = desc.description or RCLPY_OWN.get(name, '')
        out.append(Declared(name, shown, not desc.read_only, span, about.replace('|', '\\|')))
    return out


def _built(factory: Callable[[], Any], args: list[str], config_dir: Path) -> list[Declared]:
    import rclpy

    rclpy.init(args=['--ros-args', *args])
    try:
        node = factory()
        try:
            return _read(node, config_dir)
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()


def collect() -> dict[str, list[Declared]]:
    """Each node's declared parameters, in declaration order (module docstring). The caller's
    environment should keep the nodes to themselves (a ROS_DOMAIN_ID of their own, localhost)."""
    from pneumatic_arc.experiment import config as config_file
    from pneumatic_arc.nodes.controller_nodes import NODE_CLASSES
    from pneumatic_arc.nodes.kalman_node import KalmanNode
    from pneumatic_arc.nodes.plant_node import PlantNode
    from pneumatic_arc.nodes.recorder_node import RecorderNode
    from pneumatic_arc.nodes.trajectory_node import TrajectoryNode

    config_dir = config_file.CONFIG_DIR
    factories: dict[str, Callable[[], Any]] = {
        'plant_node': PlantNode, 'kalman_node': KalmanNode, 'trajectory_node': TrajectoryNode, **NODE_CLASSES,
        'recorder_node': RecorderNode}
    with tempfile.TemporaryDirectory(prefix='pneumatic_arc_parameters_') as tmp:
        given = ['-p', f'scenario_file:={config_file.SCENARIO_DIR / "sine_moving.yaml"}',
                 '-p', f'bag_path:={Path(tmp) / "bag"}']
        tables = {name: _built(factories[name], given, config_dir) for name in NODES}
        with_model = _built(KalmanNode, [*given, '-p', 'model_input:=true'], config_dir)
    plain = {d.name for d in tables['kalman_node']}
    tables['kalman_node'] = [*tables['kalman_node'], *[
        Declared(d.name, d.default, d.live, d.range, d.description + MODEL_ONLY) for d in with_model
        if d.name not in plain]]
    return tables


def _rows(declared: list[Declared]) -> list[str]:
    lines = ['| parameter | default | range | set while running | description |', '|---|---|---|---|---|']
    lines += [f'| `{d.name}` | {d.default} | {d.range} | {"yes" if d.live else ""} | {d.description} |'
              for d in sorted(declared, key=lambda d: d.name)]
    return lines


def markdown(tables: dict[str, list[Declared]]) -> str:
    """The tables: what every node declares alike, then each node's own."""
    common = set.intersection(*({d for d in t} for t in tables.values()))
    names = {d.name for d in common}
    lines = [BEGIN, '', '### Every node', '', *_rows(sorted(common, key=lambda d: d.name))]
    for node, declared in tables.items():
        lines += ['', f'### `{node}`', '', *_rows([d for d in declared if d.name not in names])]
    return '\n'.join([*lines, '', END])


def rewrite(doc: Path, tables: dict[str, list[Declared]]) -> str:
    """``doc``'s text with the block between :data:`BEGIN` and :data:`END` replaced by :func:`markdown`."""
    text = doc.read_text()
    head, sep, rest = text.partition(BEGIN)
    _, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        msg = f'{doc}: no {BEGIN} ... {END} block to write the tables into.'
        raise ValueError(msg)
    return head + markdown(tables) + tail


def main() -> int:
    os.environ['ROS_DOMAIN_ID'] = str(domains.scratch())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    default = Path(__file__).resolve().parents[2] / 'docs' / 'reference' / 'parameters.md'
    doc = Path(sys.argv[1]) if len(sys.argv) > 1 else default
    doc.write_text(rewrite(doc, collect()))
    print(f'parameter tables written to {doc}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

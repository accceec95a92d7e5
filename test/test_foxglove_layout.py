"""
The Foxglove layout of a run bag.

(config/foxglove/balance_run.json) matches what the recorder records: every panel configured, every
message path a recorded topic (or the layout's script output) with fields of that topic's message
type, and every series labelled with what its index holds for the sagittal model.
"""
from __future__ import annotations

from collections.abc import Iterator
import json
from pathlib import Path
import re
from typing import Any

from balance_ros.core.control.gain_table import load_table
from balance_ros.core.io.bag_io import normalize_type_name
from balance_ros.core.io.interfaces import (
    EFFORT_COMMANDS, ESTIMATE_FIELDS, GAINS, JOINT_STATES, PUSH_ESTIMATE,
)
from balance_ros.core.io.recording import message_class, RecorderSettings
from balance_ros.core.model.spec import load_spec
import pytest

LAYOUT = Path('config/foxglove/balance_run.json')
NUMERIC = {
    'double', 'float', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64',
    'byte', 'octet', 'boolean'
}
SEGMENT = re.compile(r'([a-z_][a-z0-9_]*)(?:\[(\d+)\])?')
ELEMENT = re.compile(r'sequence<([^,>]+)(?:, ?\d+)?>|(.+)\[\d+\]')
SCRIPT_TOPIC = re.compile(r'export const (inputs|output) = (\[[^\]]*\]|"[^"]*");')


@pytest.fixture(scope='module')
def layout(repo_root: Path) -> dict[str, Any]:
    return json.loads((repo_root / LAYOUT).read_text())


def scripts(layout: dict[str, Any]) -> list[dict[str, Any]]:
    """Each user script's declared inputs and output (its `export const` lines)."""
    declared = []
    for script in layout['userNodes'].values():
        exports = {
            name: json.loads(value)
            for name, value in SCRIPT_TOPIC.findall(script['sourceCode'])
        }
        declared.append({
            'inputs': exports['inputs'], 'output': exports['output'], 'source':
            script['sourceCode']
        })
    return declared


def panel_ids(tree: Any) -> Iterator[str]:
    """Yield the panels of a layout's split tree, left to right."""
    if isinstance(tree, str):
        yield tree
    else:
        yield from panel_ids(tree['first'])
        yield from panel_ids(tree['second'])


def message_paths(config: dict[str, Any]) -> Iterator[tuple[str, str | None]]:
    """(message path, label) of every series or topic a panel config names."""
    for path in config.get('paths', ()):
        yield path['value'], path.get('label')
    for key in ('topicPath', 'topicToRender'):
        if key in config:
            yield config[key], None


def field_type(type_name: str, segments: list[str]) -> str:
    """
    Return the type the fields reach.

    From a message type (ValueError on a field it does not have).
    """
    current = type_name
    for segment in segments:
        match = SEGMENT.fullmatch(segment)
        if match is None:
            raise ValueError(f'{segment!r} is not a field name with an optional index')
        fields = message_class(current).get_fields_and_field_types()
        if match.group(1) not in fields:
            raise ValueError(f'{current} has no field {match.group(1)!r} (fields: {list(fields)})')
        current = fields[match.group(1)]
        if match.group(2) is not None:
            element = ELEMENT.fullmatch(current)
            if element is None:
                raise ValueError(f'{match.group(1)} of type {current} is not an array')
            current = element.group(1) or element.group(2)
        if '/' in current:
            current = normalize_type_name(current)
    return current


def split_topic(path: str, topics: set[str]) -> tuple[str, list[str]]:
    """Return the longest known topic a message path starts with, and its field segments."""
    matches = [t for t in topics if path == t or path.startswith(t + '.')]
    if not matches:
        raise ValueError(f'message path {path!r} names no recorded topic nor script output')
    topic = max(matches, key=len)
    return topic, path[len(topic) + 1:].split('.') if path != topic else []


def test_every_panel_is_configured_once(layout: dict[str, Any]) -> None:
    panels = list(panel_ids(layout['layout']))
    assert len(panels) == len(set(panels)), f'a panel appears twice: {panels}'
    assert set(panels) == set(
        layout['configById']), 'panels without a config, or configs without a panel'


def test_scripts_read_recorded_topics(layout: dict[str, Any]) -> None:
    recorded = RecorderSettings().topic_types()
    for script in scripts(layout):
        assert set(script['inputs']) <= set(
            recorded), f"script reads unrecorded topics {script['inputs']}"
        assert script['output'].startswith(
            '/studio_script/'), 'Foxglove names script outputs /studio_script/...'


def test_message_paths_are_recorded_fields(layout: dict[str, Any]) -> None:
    """
    Each path is a recorded topic's field (numeric where plotted).

    Or a field its script declares.
    """
    recorded = RecorderSettings().topic_types()
    outputs = {script['output']: script['source'] for script in scripts(layout)}
    for panel, config in layout['configById'].items():
        plotted = 'paths' in config
        for path, _ in message_paths(config):
            topic, segments = split_topic(path, set(recorded) | set(outputs))
            if topic in outputs:
                number = re.search(rf'\b{re.escape(segments[0])}: number\b', outputs[topic])
                assert len(segments) == 1 and number, (
                    f"{panel}: {path} is no number field of the script's output")
                continue
            reached = field_type(recorded[topic], segments)
            if plotted:
                assert reached in NUMERIC, f'{panel}: {path} is a {reached}, not a number'
            else:
                assert not segments, f'{panel}: {path} should name the topic only'
        if panel.startswith(('DiagnosticSummary!', 'DiagnosticStatusPanel!')):
            assert recorded[config['topicToRender']] == 'diagnostic_msgs/msg/DiagnosticArray'


def test_indexed_series_are_labelled_with_what_the_index_holds(repo_root: Path,
                                                               layout: dict[str, Any]) -> None:
    """
    Joint arrays in the sagittal model's joint order.

    The estimate by its field names and the gains row-major over the scheduler's efforts and
    states.
    """
    joints = load_spec(repo_root / 'config/models/sagittal.yaml').joints
    table = load_table(repo_root / 'gain_tables/sagittal_impulse.json')
    expected = {
        f'{JOINT_STATES}.position': lambda i: joints[i],
        f'{JOINT_STATES}.velocity': lambda i: joints[i],
        f'{JOINT_STATES}.effort': lambda i: f'{joints[i]} applied',
        f'{EFFORT_COMMANDS}.data': lambda i: f'{joints[i]} commanded',
        f'{PUSH_ESTIMATE}.data': lambda i: f'estimated {ESTIMATE_FIELDS[i]}',
        f'{GAINS}.data': lambda i: (f'K[{table.efforts[i // len(table.states)]}, '
                                    f'{table.states[i % len(table.states)]}]'),
    }
    checked = 0
    for config in layout['configById'].values():
        for path, label in message_paths(config):
            array, _, index = path.rstrip(']').partition('[')
            if array in expected:
                assert label == expected[array](int(index)), f'{path} is labelled {label!r}'
                checked += 1
    assert checked > 0

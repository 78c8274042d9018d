"""The installed console scripts start real node processes that read config/<node>.yaml first
(user files with the same key override it, in any namespace),
take -p overrides, answer parameter services and shut down cleanly on SIGINT; start-up errors
are one line (exit code 2) and unknown parameters are warned about."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node
from ros_harness import ros_context, spin_until

from cog_ros.nodes.console import default_params_file
from cog_ros.nodes.dds_env import unsafe_dds_settings

pytestmark = pytest.mark.ros
BIN = Path(sys.executable).parent


@pytest.mark.parametrize(
    ('script', 'namespace', 'override', 'from_yaml'),
    [
        (
            'scene_flow_node',
            '/stereo',
            ('max_frame_gap_s', 0.7),
            ('algorithm.stereo.num_disparities_px', 64),  # not the default: from the file
        ),
        ('layout_node', '/camera', ('gravity.camera_pitch_deg', 12.5), ('room.orientations', 9)),
        (
            'cog_detector',
            '/camera',
            ('detection.min_confidence', 0.25),
            ('detection.max_detections', 2),
        ),
    ],
)
def test_console_script_process(script, namespace, override, from_yaml, tmp_path) -> None:
    executable = shutil.which(script, path=str(BIN))
    assert executable, f'{script} is not installed in {BIN}'
    assert unsafe_dds_settings(os.environ) == []  # the child inherits the safe settings
    name, value = override
    # A user parameter file written like the packaged one (same key) must reach a namespaced
    # node: the packaged YAML's key is what makes that work.
    (key,) = yaml.safe_load(default_params_file(script).read_text())
    section: dict = {}
    node = section
    *parents, leaf = from_yaml[0].split('.')
    for part in parents:
        node = node.setdefault(part, {})
    node[leaf] = from_yaml[1]
    user_file = tmp_path / 'user.yaml'
    user_file.write_text(yaml.safe_dump({key: {'ros__parameters': section}}))
    process = subprocess.Popen(
        [
            executable,
            '--ros-args',
            '-r',
            f'__ns:={namespace}',
            '--params-file',
            str(user_file),
            '-p',
            f'{name}:={value}',
        ],
        env=dict(os.environ),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        with ros_context() as (context, executor):
            node = Node('param_client', context=context)
            executor.add_node(node)
            client = node.create_client(GetParameters, f'{namespace}/{script}/get_parameters')
            assert spin_until(executor, client.service_is_ready, timeout_s=30.0), (
                f'{script} did not come up'
            )
            # service_is_ready() only covers the request path: a response sent before the
            # response path has matched is lost (a DDS race), so a call may need repeating.
            for _ in range(4):
                future = client.call_async(GetParameters.Request(names=[name, from_yaml[0]]))
                if spin_until(executor, future.done, timeout_s=5.0):
                    break
                client.remove_pending_request(future)
            assert future.done(), f'{script} did not answer get_parameters'
            got = future.result().values
            assert got[0].double_value == pytest.approx(value)
            assert got[1].integer_value == from_yaml[1]
    finally:
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=20)
    assert process.returncode == 0, output
    assert 'Traceback' not in output, output


def _run_script(script: str, *ros_args: str, timeout_s: float = 30.0) -> tuple[int, str]:
    executable = shutil.which(script, path=str(BIN))
    assert executable, f'{script} is not installed in {BIN}'
    result = subprocess.run(
        [executable, '--ros-args', *ros_args],
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    return result.returncode, result.stdout + result.stderr


@pytest.mark.parametrize(
    ('script', 'args', 'expected'),
    [
        ('scene_flow_node', ['-p', 'algorithm.stereo.block_size_px:=100'], 'out of range'),
        ('scene_flow_node', ['-p', 'max_frame_gap_s:=1'], "expecting type 'DOUBLE'"),
        (
            'scene_flow_node',
            ['-p', 'algorithm.flow.method:=foo'],
            "algorithm.flow: method must be one of ('dis', 'deepflow', 'farneback'), got 'foo'",
        ),
        ('cog_detector', ['-p', 'categories:=[bed]'], 'cog_bed.json: expected format_version'),
        ('layout_node', ['-p', 'room.orientations'], "Couldn't parse parameter override rule"),
    ],
)
def test_start_up_errors_are_one_line(script, args, expected, tmp_path) -> None:
    (tmp_path / 'cog_bed.npz').write_bytes(b'not a model')
    (tmp_path / 'cog_bed.json').write_text('{}')
    if script == 'cog_detector':
        args = [*args, '-p', f'model_dir:={tmp_path}']
    returncode, output = _run_script(script, *args)
    assert returncode == 2, output
    errors = [line for line in output.splitlines() if line.startswith(f'{script}:')]
    assert len(errors) == 1 and errors[0].startswith(f'{script}: error: '), output
    assert expected in errors[0] and 'Traceback' not in output, output
    # The traceback is there for whoever asks for it.
    returncode, output = _run_script(script, *args, '--log-level', 'debug')
    assert returncode == 2 and 'Traceback (most recent call last)' in output, output


def test_unknown_parameters_are_warned_about() -> None:
    executable = shutil.which('layout_node', path=str(BIN))
    process = subprocess.Popen(
        [executable, '--ros-args', '-r', '__ns:=/typo', '-p', 'sync.typo_size:=3'],
        env=dict(os.environ),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(process.stdout), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 30
        while not any('unknown parameter' in line for line in lines):
            assert process.poll() is None and time.monotonic() < deadline, ''.join(lines)
            time.sleep(0.05)
    finally:
        process.send_signal(signal.SIGINT)
        process.wait(timeout=20)
        reader.join(timeout=5)
        process.stdout.close()
    output = ''.join(lines)
    assert process.returncode == 0, output
    assert 'sync.typo_size (did you mean sync.queue_size?)' in output, output

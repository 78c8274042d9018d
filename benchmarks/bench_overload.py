"""Overload benchmark: real frames at 30 Hz into each node for 60 s (not a test: prints numbers).

Each node runs as its own process (its console script, packaged config: sensor mode) in the
DDS-safe environment; this process publishes one synchronized input set per period (real KITTI
stereo frames for scene_flow_node, real SUN RGB-D frames for cog_detector and layout_node, the
pre-serialized messages with fresh stamps) and records, per node:

- output rate, and latency = arrival here - input stamp (median / max);
- the node's own compute time per output (median of its /diagnostics) and latency / compute;
- the node's RSS over time (MB, /proc) and its growth after the first output;
- /diagnostics intervals against the period (on time = within +-20 %);
- the final counters: sets sent, handled + estimated DDS losses per input topic, processed,
  superseded and other drops.

    .venv/bin/python benchmarks/bench_overload.py [--seconds 60] [--rate-hz 30] [--nodes ...]
"""

from __future__ import annotations

import argparse
import itertools
import os
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from cog_ros.nodes.dds_env import apply_safe_dds_environment

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / 'shared' / 'data'
BIN = Path(sys.executable).parent
DIAGNOSTICS_PERIOD_S = 1.0  # the packaged config's diagnostics.period_s


MARKERS = 'visualization_msgs/msg/MarkerArray'


@dataclass(frozen=True)
class NodeCase:
    script: str
    namespace: str
    inputs: tuple[str, ...]  # relative topics, one message each per set
    outputs: tuple[tuple[str, str], ...]  # (relative topic, msgtype) whose arrivals are timed


CASES = {
    'scene_flow_node': NodeCase(
        'scene_flow_node',
        '/stereo',
        ('left/image_rect', 'right/image_rect', 'left/camera_info', 'right/camera_info'),
        # flow is stamped with the frame before the one that completed it (one period older)
        (('disparity', 'stereo_msgs/msg/DisparityImage'), ('flow', 'sensor_msgs/msg/Image')),
    ),
    'cog_detector': NodeCase(
        'cog_detector',
        '/camera',
        ('imu', 'color/image_raw', 'depth/image_raw', 'color/camera_info'),
        (('cuboids', MARKERS),),
    ),
    'layout_node': NodeCase(
        'layout_node',
        '/camera',
        ('imu', 'depth/image_raw', 'depth/camera_info'),
        (('room', MARKERS),),
    ),
}


def input_frames(case: NodeCase, work: Path) -> list[dict[str, tuple[str, bytes]]]:
    """Real frames as serialized messages: a list of {relative topic: (msgtype, CDR bytes)}."""
    from cog_ros.nodes.bagio import read_raw_messages
    from cog_ros.tools.convert import convert_kitti, convert_sunrgbd

    bag = work / f'{case.script}.mcap'
    if case.namespace == '/stereo':
        convert_kitti(DATA / 'kitti_scene_flow_2015', bag, frames=['000002'], progress=False)
    else:
        root = DATA / 'sunrgbd' / 'votenet_rgbd'
        convert_sunrgbd(root, bag, frames=['000001'], progress=False)
    topics = [f'{case.namespace}/{t}' for t in case.inputs]
    by_stamp: dict[int, dict[str, tuple[str, bytes]]] = {}
    for message in read_raw_messages(bag, topics):
        stamp = struct.unpack_from('<iI', message.raw, 4)
        relative = message.topic.removeprefix(case.namespace + '/')
        by_stamp.setdefault(stamp, {})[relative] = (message.msgtype, message.raw)
    frames = [by_stamp[s] for s in sorted(by_stamp) if len(by_stamp[s]) == len(case.inputs)]
    if not frames:
        raise SystemExit(f'{case.script}: no complete input set in {bag}')
    return frames


def with_stamp(raw: bytes, stamp_ns: int) -> bytes:
    """CDR (little endian) of a message that starts with a std_msgs/Header: new stamp."""
    if raw[:2] != b'\x00\x01':
        raise ValueError('expected little-endian CDR')
    data = bytearray(raw)
    struct.pack_into('<iI', data, 4, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)
    return bytes(data)


def stamp_of(raw: bytes, msgtype: str) -> int:
    """The header stamp of a serialized message; a MarkerArray's is its first marker's (after
    the 4-byte sequence length; every cog_ros array starts with a stamped DELETEALL)."""
    offset = 8 if msgtype == MARKERS else 4
    sec, nanosec = struct.unpack_from('<iI', raw, offset)
    return sec * 1_000_000_000 + nanosec


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


@dataclass
class Record:
    sent: int = 0
    arrivals: dict[str, list[tuple[int, int]]] = field(default_factory=dict)  # (wall, stamp) ns
    diagnostics: list[tuple[float, dict[str, str]]] = field(default_factory=list)
    rss: list[tuple[float, float]] = field(default_factory=list)
    # When publishing stopped: the last set then waits for the running compute with no newer
    # set to replace it, so latencies are taken only over the steady state before.
    stop_wall_ns: int = 0
    stop_monotonic: float = 0.0


def run_case(case: NodeCase, frames, seconds: float, rate_hz: float, log_dir: Path) -> Record:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data

    from cog_ros.nodes.bagio import message_class

    node_process = subprocess.Popen(
        [str(BIN / case.script), '--ros-args', '-r', f'__ns:={case.namespace}'],
        env=dict(os.environ),
        stdout=subprocess.DEVNULL,
        stderr=open(log_dir / f'{case.script}.stderr', 'w'),  # noqa: SIM115
    )
    rclpy.init()
    bench = rclpy.create_node('overload_bench')
    record = Record()
    name = f'{case.namespace}/{case.script}'
    msgtypes = {t: frames[0][t][0] for t in case.inputs}
    pubs = {
        t: bench.create_publisher(
            message_class(msgtypes[t]), f'{case.namespace}/{t}', qos_profile_sensor_data
        )
        for t in case.inputs
    }
    for topic, msgtype in case.outputs:
        arrivals = record.arrivals.setdefault(topic, [])
        bench.create_subscription(
            message_class(msgtype),
            f'{case.namespace}/{topic}',
            lambda raw, arrivals=arrivals, msgtype=msgtype: arrivals.append(
                (time.time_ns(), stamp_of(raw, msgtype))
            ),
            10,
            raw=True,
        )

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            if status.name == name:
                values = {v.key: v.value for v in status.values}
                values['level'] = str(int.from_bytes(status.level, 'little'))
                values['message'] = status.message
                record.diagnostics.append((time.monotonic(), values))

    bench.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(bench)
    deadline = time.monotonic() + 60
    while not all(p.get_subscription_count() for p in pubs.values()) or not record.diagnostics:
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            node_process.kill()
            raise SystemExit(f'{case.script}: no DDS matching in 60 s')
    stop = threading.Event()

    def publish() -> None:
        period_s = 1.0 / rate_hz
        started = time.monotonic()
        while not stop.is_set():
            frame = frames[record.sent % len(frames)]
            stamp = time.time_ns()
            for topic in case.inputs:
                pubs[topic].publish(with_stamp(frame[topic][1], stamp))
            record.sent += 1
            next_s = started + record.sent * period_s
            stop.wait(max(0.0, next_s - time.monotonic()))

    def sample_rss() -> None:
        while not stop.is_set():
            value = rss_mb(node_process.pid)
            if value is not None:
                record.rss.append((time.monotonic(), value))
            stop.wait(1.0)

    threads = [threading.Thread(target=publish), threading.Thread(target=sample_rss)]
    record.diagnostics.clear()
    started = time.monotonic()
    for thread in threads:
        thread.start()
    while time.monotonic() - started < seconds:
        executor.spin_once(timeout_sec=0.05)
    stop.set()
    record.stop_wall_ns, record.stop_monotonic = time.time_ns(), time.monotonic()
    for thread in threads:
        thread.join()
    drain = time.monotonic() + 5.0  # the last compute, and a report of the final counters
    while time.monotonic() < drain:
        executor.spin_once(timeout_sec=0.05)
    node_process.send_signal(signal.SIGINT)
    try:
        node_process.wait(20)
    except subprocess.TimeoutExpired:
        node_process.kill()
    bench.destroy_node()
    rclpy.shutdown()
    return record


def _quantiles(values: list[float]) -> tuple[float, float, float]:
    """Median, 95th percentile, max."""
    ordered = sorted(values)
    return statistics.median(ordered), ordered[round(0.95 * (len(ordered) - 1))], ordered[-1]


def report(case: NodeCase, record: Record, seconds: float) -> None:
    sent_hz = record.sent / seconds
    print(f'\n== {case.script}: {record.sent} sets in {seconds:.0f} s ({sent_hz:.1f} Hz)')
    computes = [
        float(d['compute_s_median'])
        for _, d in record.diagnostics
        if d.get('compute_s_median', 'n/a') != 'n/a'
    ]
    compute_s = statistics.median(computes) if computes else float('nan')
    print(f'node compute per set (median of its /diagnostics): {compute_s:.3f} s')
    for key, what in (
        ('latency_per_compute_max', 'latency (set complete -> published)'),
        ('age_per_compute_max', 'age (newest input stamp -> published)'),
    ):
        ratios = [
            float(d[key])
            for t, d in record.diagnostics
            if d.get(key, 'n/a') != 'n/a' and t < record.stop_monotonic
        ]
        if ratios:
            print(
                f"in the node, each set's {what} / its own compute: "
                f'max while publishing {max(ratios):.2f} (target <= 1.5)'
            )
    for topic, arrivals in record.arrivals.items():
        # Outputs of sets stamped while publishing went on, and that arrived before it stopped.
        latencies = [
            (wall - stamp) * 1e-9 for wall, stamp in arrivals if wall < record.stop_wall_ns
        ]
        line = f'{topic}: {len(arrivals)} outputs ({len(arrivals) / seconds:.2f} Hz)'
        if latencies:
            q = _quantiles(latencies)
            line += (
                f'; latency median / p95 / max {q[0]:.3f} / {q[1]:.3f} / {q[2]:.3f} s = '
                + ' / '.join(f'{v / compute_s:.2f}' for v in q)
                + ' x compute (target <= 1.5)'
            )
        print(line)
    if record.rss:
        t0 = record.rss[0][0]
        values = [mb for _, mb in record.rss]
        settled = next((mb for t, mb in record.rss if t - t0 >= 5.0), values[-1])
        print(
            f'RSS MB: start {values[0]:.0f}, at 5 s {settled:.0f}, end {values[-1]:.0f}, '
            f'max {max(values):.0f}; growth after 5 s {values[-1] - settled:+.0f} '
            '(target <= +50)'
        )
    times = [t for t, _ in record.diagnostics]
    intervals = [b - a for a, b in itertools.pairwise(times)]
    if intervals:
        period_s = DIAGNOSTICS_PERIOD_S
        on_time = sum(abs(i - period_s) <= 0.2 * period_s for i in intervals)
        print(
            f'/diagnostics: {len(times)} reports, intervals median / min / max '
            f'{statistics.median(intervals):.3f} / {min(intervals):.3f} / {max(intervals):.3f} s;'
            f' {on_time} of {len(intervals)} within +-20 % of {DIAGNOSTICS_PERIOD_S:g} s'
        )
    last = record.diagnostics[-1][1] if record.diagnostics else {}
    warned = sum(d['level'] == '1' for _, d in record.diagnostics)
    print(f'WARN reports {warned}; last message: {last.get("message", "")!r}')
    kinds = ('processed', 'dropped', 'partial')
    for key, value in sorted(last.items()):
        if key.split(' ')[0] in kinds:
            print(f'  {key}: {value}')
    for topic in case.inputs:
        full = f'{case.namespace}/{topic}'
        handled = int(last.get(f'handled {full}', 0))
        lost = int(last.get(f'lost_in_dds {full}', 0))
        print(
            f'  {topic}: sent {record.sent} = handled {handled} + lost in DDS {lost} '
            f'+ not seen {record.sent - handled - lost}'
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--rate-hz', type=float, default=30.0)
    parser.add_argument('--nodes', default=','.join(CASES))
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix='cog_ros_overload_'))
    apply_safe_dds_environment(work / 'ros_log', domain_id=100 + os.getpid() % 100)
    for node in args.nodes.split(','):
        case = CASES[node]
        frames = input_frames(case, work)
        record = run_case(case, frames, args.seconds, args.rate_hz, work)
        report(case, record, args.seconds)
    print(f'\nnode logs: {work}')


if __name__ == '__main__':
    main()

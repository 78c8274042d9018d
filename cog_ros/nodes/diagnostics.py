"""A node's /diagnostics status from a snapshot of its counters (diagnostic_msgs)."""

from __future__ import annotations

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue


@dataclass(frozen=True, slots=True)
class NodeSnapshot:
    """Counters and measurements of one node, taken under its lock."""

    handled: dict[str, int]
    processed: dict[str, int]
    published: dict[str, int]
    rejected: dict[str, int]
    partial: dict[str, int]
    lost: dict[str, int]
    busy_s: float
    policy: str  # latest_set | every_set
    in_flight: int
    input_rate_hz: float | None  # synchronized sets completed per second since the last report
    output_rate_hz: float | None  # sets computed per second since the last report
    compute_s: tuple[float, float] | None  # median, max over the recent sets
    latency_s: tuple[float, float] | None  # set complete -> outputs published
    latency_per_compute: tuple[float, float] | None  # per set: latency / its compute time
    age_s: tuple[float, float] | None  # newest input stamp -> outputs published (sensor mode)
    age_per_compute: tuple[float, float] | None  # per set: age / its compute time
    fresh_rejected: int  # since the last report (superseded included)
    fresh_superseded: int
    fresh_lost: int


def _fmt(value: float | None, digits: int = 3) -> str:
    return 'n/a' if value is None else f'{value:.{digits}f}'


def _problems(snapshot: NodeSnapshot) -> list[str]:
    problems = []
    if snapshot.fresh_superseded:
        problems.append(
            f'output {_fmt(snapshot.output_rate_hz, 1)} Hz < input '
            f'{_fmt(snapshot.input_rate_hz, 1)} Hz: {snapshot.fresh_superseded} set(s) '
            'superseded by newer ones'
        )
    dropped = snapshot.fresh_rejected - snapshot.fresh_superseded
    if dropped:
        problems.append(f'dropped {dropped} input(s)')
    if snapshot.fresh_lost:
        problems.append(f'{snapshot.fresh_lost} message(s) lost in DDS (sequence gaps)')
    return problems


def diagnostic_status(name: str, snapshot: NodeSnapshot) -> DiagnosticStatus:
    """OK, or WARN naming what went wrong since the last report."""
    counters = [
        ('handled', snapshot.handled),
        ('processed', snapshot.processed),
        ('published', snapshot.published),
        ('dropped', snapshot.rejected),
        ('partial', snapshot.partial),
        ('lost_in_dds', snapshot.lost),
    ]
    values = [
        KeyValue(key=f'{prefix} {key}', value=str(n))
        for prefix, counts in counters
        for key, n in sorted(counts.items())
    ]
    compute = snapshot.compute_s or (None, None)
    latency = snapshot.latency_s or (None, None)
    ratio = snapshot.latency_per_compute or (None, None)
    age = snapshot.age_s or (None, None)
    age_ratio = snapshot.age_per_compute or (None, None)
    values += [
        KeyValue(key='busy_s', value=f'{snapshot.busy_s:.3f}'),
        KeyValue(key='overload_policy', value=snapshot.policy),
        KeyValue(key='in_flight', value=str(snapshot.in_flight)),
        KeyValue(key='input_rate_hz', value=_fmt(snapshot.input_rate_hz, 2)),
        KeyValue(key='output_rate_hz', value=_fmt(snapshot.output_rate_hz, 2)),
        KeyValue(key='compute_s_median', value=_fmt(compute[0])),
        KeyValue(key='compute_s_max', value=_fmt(compute[1])),
        KeyValue(key='latency_s_median', value=_fmt(latency[0])),
        KeyValue(key='latency_s_max', value=_fmt(latency[1])),
        KeyValue(key='latency_per_compute_median', value=_fmt(ratio[0], 2)),
        KeyValue(key='latency_per_compute_max', value=_fmt(ratio[1], 2)),
        KeyValue(key='age_s_median', value=_fmt(age[0])),
        KeyValue(key='age_s_max', value=_fmt(age[1])),
        KeyValue(key='age_per_compute_median', value=_fmt(age_ratio[0], 2)),
        KeyValue(key='age_per_compute_max', value=_fmt(age_ratio[1], 2)),
    ]
    problems = _problems(snapshot)
    return DiagnosticStatus(
        level=DiagnosticStatus.WARN if problems else DiagnosticStatus.OK,
        name=name,
        message=('; '.join(problems) + ' since the last report') if problems else 'ok',
        hardware_id='',
        values=values,
    )

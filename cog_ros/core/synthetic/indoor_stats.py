"""Statistics of SUN RGB-D-format indoor frames (real or synthetic), for side-by-side comparison.

Everything is measured in the upright frame of each frame (x right, y forward, z up, metres,
camera at the origin) with the toolbox conventions of :mod:`cog_ros.core.datasets.sunrgbd`.

Box extents and yaw are made independent of which polygon edge an annotator (or a generator)
called the heading: ``length`` is the longer horizontal extent, ``width`` the shorter one, and
the yaw histogram bins the direction of the *long* axis modulo π, measured in the upright camera
frame from +x towards +y. 0° = long side parallel to the image plane, 90° = pointing away.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from cog_ros.core.datasets.sunrgbd import SunRgbdFrame, depth_mm_to_upright_points
from cog_ros.core.errors import InputError, check_shape
from cog_ros.core.scene3d import Cuboid

SMALL_CATEGORIES = ('pillow', 'lamp', 'monitor', 'tv', 'box')
LARGE_CATEGORIES = (
    'bed',
    'table',
    'desk',
    'dresser',
    'night_stand',
    'sofa',
    'counter',
    'bookshelf',
)
YAW_BINS = 8


@dataclass(frozen=True, slots=True)
class Summary:
    """Count, mean, population std, min, median and max of a sample (NaN floats when empty)."""

    count: int
    mean: float
    std: float
    min: float
    median: float
    max: float

    @classmethod
    def of(cls, values: Iterable[float]) -> Summary:
        v = np.asarray(list(values), dtype=np.float64)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return cls(0, math.nan, math.nan, math.nan, math.nan, math.nan)
        return cls(
            int(v.size),
            float(v.mean()),
            float(v.std()),
            float(v.min()),
            float(np.median(v)),
            float(v.max()),
        )


@dataclass(frozen=True, slots=True)
class CategoryStats:
    """Per-category box statistics.

    Attributes:
        count: number of boxes.
        length_m, width_m, height_m: longer / shorter horizontal extent and vertical extent.
        visible_points: valid depth points inside each box (toolbox back-projection).
    """

    count: int
    length_m: Summary
    width_m: Summary
    height_m: Summary
    visible_points: Summary


@dataclass(frozen=True, slots=True)
class SupportStats:
    """How many boxes of a small category rest on top of a large object."""

    count: int
    supported: int

    @property
    def fraction(self) -> float:
        return self.supported / self.count if self.count else math.nan


@dataclass(frozen=True, slots=True, eq=False)
class IndoorStats:
    """Dataset statistics of a set of SUN RGB-D frames (see the module docstring for the yaw).

    Attributes:
        frame_count: number of frames.
        sensors, image_sizes, scenes: frame counts per sensor, per ``'WxH'`` and per scene label.
        objects_per_frame: boxes per frame.
        categories: per-category statistics, most frequent first.
        yaw_bin_edges_deg: (YAW_BINS + 1) edges over [0, 180) of the long-axis yaw histogram.
        yaw_counts: (YAW_BINS,) boxes per yaw bin.
        depth_missing_fraction: per frame, fraction of depth pixels equal to 0.
        camera_height_m: per frame, camera height above the floor.
        camera_height_from_layout: frames whose height came from the layout floor (the others
            use a low percentile of the point heights).
        camera_pitch_deg, camera_roll_deg: per frame, from Rtilt (positive = looking up /
            right side up).
        support: per small category, how many boxes rest on a large object.
    """

    frame_count: int
    sensors: dict[str, int]
    image_sizes: dict[str, int]
    scenes: dict[str, int]
    objects_per_frame: Summary
    categories: dict[str, CategoryStats]
    yaw_bin_edges_deg: tuple[float, ...]
    yaw_counts: tuple[int, ...]
    depth_missing_fraction: Summary
    camera_height_m: Summary
    camera_height_from_layout: int
    camera_pitch_deg: Summary
    camera_roll_deg: Summary
    support: dict[str, SupportStats]

    @property
    def category_counts(self) -> dict[str, int]:
        return {name: c.count for name, c in self.categories.items()}

    def to_json_dict(self) -> dict[str, Any]:
        """Everything as plain JSON types; NaN becomes None."""
        out = _jsonable(asdict(self))
        out['yaw_definition'] = (
            'long horizontal box axis modulo 180 deg, upright camera frame, from +x towards +y'
        )
        for name, s in self.support.items():
            out['support'][name]['fraction'] = _jsonable(s.fraction)
        return out


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return value


# --- per-frame measurements -----------------------------------------------------------------


def camera_pitch_roll_deg(r_tilt: np.ndarray) -> tuple[float, float]:
    """Camera pitch and roll in degrees from the toolbox Rtilt.

    Pitch is the elevation of the optical axis (``Rtilt @ (0, 1, 0)``) above the horizontal,
    positive when looking up. Roll is the rotation about the optical axis, positive when the
    image's right side is raised: ``atan2(right_z, up_z)`` with the camera's right and up axes
    ``Rtilt @ (1, 0, 0)`` and ``Rtilt @ (0, 0, 1)`` in the upright frame.
    """
    r = np.asarray(r_tilt, dtype=np.float64)
    check_shape('r_tilt', r, (3, 3))
    forward, right, up = r[:, 1], r[:, 0], r[:, 2]
    pitch = math.atan2(forward[2], math.hypot(forward[0], forward[1]))
    roll = math.atan2(right[2], up[2])
    return math.degrees(pitch), math.degrees(roll)


def depth_missing_fraction(frame: SunRgbdFrame) -> float:
    """Fraction of depth pixels without a measurement (``depth_mm == 0``)."""
    return float((frame.depth_mm == 0).mean())


def camera_height_m(
    frame: SunRgbdFrame,
    points_m: np.ndarray | None = None,
    *,
    floor_percentile: float = 0.5,
) -> tuple[float, bool]:
    """Camera height above the floor and whether it came from the room layout.

    Uses ``-layout.floor_z_m`` when the frame has a layout, else minus the ``floor_percentile``
    (0-100) percentile of the z of ``points_m`` (the frame's (N, 3) upright depth points,
    computed when None); NaN without valid depth.
    """
    if frame.layout is not None:
        return -float(frame.layout.floor_z_m), True
    if points_m is None:
        points_m = depth_mm_to_upright_points(frame.depth_mm, frame.camera, frame.r_tilt).points_m
    if len(points_m) == 0:
        return math.nan, False
    return -float(np.percentile(points_m[:, 2], floor_percentile)), False


def visible_point_counts(objects: Sequence[Cuboid], points_m: np.ndarray) -> np.ndarray:
    """(len(objects),) int64: how many of the (N, 3) upright points lie inside each box."""
    check_shape('points_m', np.asarray(points_m), (None, 3))
    counts = np.zeros(len(objects), dtype=np.int64)
    for i, box in enumerate(objects):
        corners = box.corners()
        # Cheap axis-aligned pre-filter before the exact oriented test.
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        near = np.all((points_m >= lo) & (points_m <= hi), axis=1)
        counts[i] = int(box.contains(points_m[near]).sum())
    return counts


def long_axis_yaw_rad(box: Cuboid) -> float:
    """Direction of the box's longer horizontal axis in [0, π)."""
    yaw = box.yaw_rad if box.size_m[0] >= box.size_m[1] else box.yaw_rad + math.pi / 2
    return yaw % math.pi


def _category_key(name: str) -> str:
    return name.strip().lower().replace(' ', '_')


def supported_mask(
    objects: Sequence[Cuboid],
    *,
    small_categories: Sequence[str] = SMALL_CATEGORIES,
    large_categories: Sequence[str] = LARGE_CATEGORIES,
    tolerance_m: float = 0.05,
) -> np.ndarray:
    """(len(objects),) bool: small boxes resting on a support surface of a large box.

    Support surfaces are latent (thesis Sec. 3.3): a pillow lies on the mattress, below the top
    of the bed's box (the headboard); a lamp may stand on a shelf. So a small box rests on a
    large one when the large box's floor-plane footprint contains the small box's centre and the
    small box's bottom lies above the large box's bottom (by more than ``tolerance_m``, i.e. not
    on the floor) and no higher than ``tolerance_m`` above its top.
    Categories are compared case-insensitively with spaces read as underscores; boxes of other
    categories are False.
    """
    if tolerance_m < 0:
        raise InputError(f'tolerance_m: expected >= 0, got {tolerance_m}')
    small = {_category_key(c) for c in small_categories}
    large = {_category_key(c) for c in large_categories}
    large_boxes = [b for b in objects if _category_key(b.category) in large]
    out = np.zeros(len(objects), dtype=bool)
    for i, box in enumerate(objects):
        if _category_key(box.category) not in small:
            continue
        for support in large_boxes:
            bottom = box.z_min_m
            on_surface = support.z_min_m + tolerance_m < bottom <= support.z_max_m + tolerance_m
            if support is box or not on_surface:
                continue
            probe = np.array([[box.center_m[0], box.center_m[1], support.center_m[2]]])
            if support.contains(probe)[0]:
                out[i] = True
                break
    return out


# --- aggregation ----------------------------------------------------------------------------


def _sorted_counts(counter: Counter[str]) -> dict[str, int]:
    return dict(sorted(counter.items(), key=lambda kv: (-kv[1], kv[0])))


def compute_indoor_stats(
    frames: Iterable[SunRgbdFrame],
    *,
    small_categories: Sequence[str] = SMALL_CATEGORIES,
    large_categories: Sequence[str] = LARGE_CATEGORIES,
    support_tolerance_m: float = 0.05,
    floor_percentile: float = 0.5,
) -> IndoorStats:
    """Statistics of ``frames`` (consumed once, one frame in memory at a time).

    Visible points use the toolbox back-projection (1-based pixel grid, depth clamped at 8 m).
    See :func:`supported_mask` and :func:`camera_height_m` for the tunables.
    """
    sensors: Counter[str] = Counter()
    sizes: Counter[str] = Counter()
    scenes: Counter[str] = Counter()
    # Per frame: object count, missing-depth fraction, camera height, pitch, roll.
    per_frame: list[tuple[float, float, float, float, float]] = []
    from_layout = 0
    # Per category, per box: length, width, height, visible points, resting on a large box.
    boxes: dict[str, list[tuple[float, float, float, int, bool]]] = {}
    yaws: list[float] = []
    frame_count = 0
    for frame in frames:
        frame_count += 1
        sensors[frame.sensor] += 1
        sizes[f'{frame.camera.width_px}x{frame.camera.height_px}'] += 1
        scenes[frame.scene or '(none)'] += 1
        points = depth_mm_to_upright_points(frame.depth_mm, frame.camera, frame.r_tilt).points_m
        height, layout_used = camera_height_m(frame, points, floor_percentile=floor_percentile)
        from_layout += layout_used
        pitch, roll = camera_pitch_roll_deg(frame.r_tilt)
        per_frame.append((len(frame.objects), depth_missing_fraction(frame), height, pitch, roll))
        visible = visible_point_counts(frame.objects, points)
        resting = supported_mask(
            frame.objects,
            small_categories=small_categories,
            large_categories=large_categories,
            tolerance_m=support_tolerance_m,
        )
        for box, n_points, on_top in zip(frame.objects, visible, resting):
            length, width = sorted(box.size_m[:2].tolist(), reverse=True)
            boxes.setdefault(box.category, []).append(
                (length, width, float(box.size_m[2]), int(n_points), bool(on_top))
            )
            yaws.append(long_axis_yaw_rad(box))
    categories = {}
    for name in sorted(boxes, key=lambda n: (-len(boxes[n]), n)):
        cols = np.array(boxes[name], dtype=np.float64).T
        categories[name] = CategoryStats(
            count=len(boxes[name]),
            length_m=Summary.of(cols[0]),
            width_m=Summary.of(cols[1]),
            height_m=Summary.of(cols[2]),
            visible_points=Summary.of(cols[3]),
        )
    small_keys = {_category_key(c) for c in small_categories}
    n_objects, missing, heights, pitches, rolls = zip(*per_frame) if per_frame else ((),) * 5
    edges = np.linspace(0.0, math.pi, YAW_BINS + 1)
    yaw_counts = np.histogram(np.asarray(yaws, dtype=np.float64), bins=edges)[0]
    return IndoorStats(
        frame_count=frame_count,
        sensors=_sorted_counts(sensors),
        image_sizes=_sorted_counts(sizes),
        scenes=_sorted_counts(scenes),
        objects_per_frame=Summary.of(n_objects),
        categories=categories,
        yaw_bin_edges_deg=tuple(np.degrees(edges).tolist()),
        yaw_counts=tuple(int(c) for c in yaw_counts),
        depth_missing_fraction=Summary.of(missing),
        camera_height_m=Summary.of(heights),
        camera_height_from_layout=from_layout,
        camera_pitch_deg=Summary.of(pitches),
        camera_roll_deg=Summary.of(rolls),
        support={
            name: SupportStats(len(boxes[name]), sum(b[4] for b in boxes[name]))
            for name in sorted(boxes)
            if _category_key(name) in small_keys
        },
    )


# --- text table -----------------------------------------------------------------------------


def _fmt_summary(s: Summary, digits: int) -> str:
    if s.count == 0:
        return '-'
    return f'{s.mean:.{digits}f} ± {s.std:.{digits}f} [{s.min:.{digits}f}, {s.max:.{digits}f}]'


def _fmt_counts(counts: dict[str, int]) -> str:
    return ', '.join(f'{k} {v}' for k, v in counts.items()) or '-'


def _fmt_support(s: SupportStats | None) -> str:
    return '-' if s is None or s.count == 0 else f'{s.fraction:.2f} ({s.supported}/{s.count})'


def _rows(
    s: IndoorStats,
    categories: Sequence[str],
    small: Sequence[str],
) -> list[tuple[str, str]]:
    rows = [
        ('frames', str(s.frame_count)),
        ('sensors', _fmt_counts(s.sensors)),
        ('image sizes', _fmt_counts(s.image_sizes)),
        ('scenes', _fmt_counts(s.scenes)),
        ('objects per frame', _fmt_summary(s.objects_per_frame, 1)),
        ('depth missing fraction', _fmt_summary(s.depth_missing_fraction, 3)),
        ('camera height m', _fmt_summary(s.camera_height_m, 2)),
        ('  frames with layout floor', str(s.camera_height_from_layout)),
        ('camera pitch deg (+ up)', _fmt_summary(s.camera_pitch_deg, 1)),
        ('camera roll deg (+ right up)', _fmt_summary(s.camera_roll_deg, 1)),
        ('yaw of long axis (mod 180°)', ''),
    ]
    edges, total = s.yaw_bin_edges_deg, sum(s.yaw_counts)
    for i, n in enumerate(s.yaw_counts):
        rows.append(
            (f'  {edges[i]:5.1f}-{edges[i + 1]:5.1f}°', f'{n / total:.2f} ({n})' if total else '-')
        )
    rows.append(('resting on a large object', ''))
    rows.extend((f'  {name}', _fmt_support(s.support.get(name))) for name in small)
    for name in categories:
        c = s.categories.get(name)
        rows.append((f'[{name}] count', str(c.count if c else 0)))
        if c is None:
            rows.extend(
                (f'  {k}', '-')
                for k in ('length m', 'width m', 'height m', 'visible points median')
            )
        else:
            rows.extend(
                [
                    ('  length m', _fmt_summary(c.length_m, 2)),
                    ('  width m', _fmt_summary(c.width_m, 2)),
                    ('  height m', _fmt_summary(c.height_m, 2)),
                    ('  visible points median', f'{c.visible_points.median:.0f}'),
                ]
            )
    return rows


def format_stats_table(
    stats: IndoorStats,
    reference: IndoorStats | None = None,
    *,
    max_categories: int = 25,
) -> str:
    """A text table of ``stats`` with the ``reference`` numbers in a column next to them.

    Categories: the ``max_categories`` most frequent of ``stats``, then those of the reference
    that are missing from ``stats`` (up to the same limit). Summaries read
    ``mean ± std [min, max]``.
    """
    if max_categories < 0:
        raise InputError(f'max_categories: expected >= 0, got {max_categories}')
    names = list(stats.categories)[:max_categories]
    if reference is not None:
        names += [n for n in list(reference.categories)[:max_categories] if n not in names]
    small = list(
        dict.fromkeys(
            [*SMALL_CATEGORIES, *stats.support, *(reference.support if reference else ())]
        )
    )
    left = _rows(stats, names, small)
    columns = [[label for label, _ in left], [value for _, value in left]]
    header = ['quantity', 'dataset']
    if reference is not None:
        right = _rows(reference, names, small)
        assert [label for label, _ in right] == columns[0]
        columns.append([value for _, value in right])
        header.append('reference')
    widths = [max(len(h), *(len(x) for x in col)) for h, col in zip(header, columns)]

    def line(cells: Sequence[str]) -> str:
        return '  '.join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()

    out = [line(header), line(['-' * w for w in widths])]
    out.extend(line(cells) for cells in zip(*columns))
    return '\n'.join(out)

"""Benchmark of ``cuboids_to_marker_array`` (not a test: prints numbers).

Prints the median milliseconds to build the MarkerArray of 50 labelled cuboids with the batched
builder, with the same builder taking its blank markers from the generated ``Marker()``
constructor instead of ``blank_factory`` (the builder before blanks), and with a
straightforward per-box reference (one scipy ``Rotation`` per box, new sub-messages per marker:
the builder before it was batched), all measured in this process, and the ratios; once with no
frame rotation and once with a tilted camera frame (as ``cog_detector`` publishes). It also
checks that the batched builder and the reference give the same markers.

    .venv/bin/python benchmarks/bench_markers.py [--boxes 50] [--repeats 200]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict
from collections.abc import Callable, Sequence

import numpy as np
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from scipy.spatial.transform import Rotation
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

import msg_adapters.markers
from cog_ros.core.scene3d import Cuboid
from msg_adapters.header import make_header, resolve_header
from msg_adapters.markers import (
    CUBOID_NS_PREFIX,
    LABEL_NS_PREFIX,
    category_colour,
    cuboids_to_marker_array,
)

CATEGORIES = ('bed', 'chair', 'table', 'sofa', 'night_stand', 'lamp', 'desk')


def reference_marker_array(
    cuboids: Sequence[Cuboid],
    header: object,
    r_frame_box: np.ndarray | None,
    text_height_m: float = 0.15,
    alpha: float = 0.5,
) -> MarkerArray:
    """The per-box builder: one scipy composition and fresh sub-messages for every marker."""
    rotation = np.eye(3) if r_frame_box is None else r_frame_box
    markers = [Marker(header=resolve_header(header), type=Marker.CUBE, action=Marker.DELETEALL)]
    next_id: defaultdict[str, int] = defaultdict(int)
    for cuboid in cuboids:
        category = cuboid.category
        marker_id = next_id[category]
        next_id[category] += 1
        r, g, b = category_colour(category)
        x, y, z = (float(c) for c in rotation @ cuboid.center_m)
        cube = Marker(
            header=resolve_header(header),
            ns=CUBOID_NS_PREFIX + category,
            id=marker_id,
            type=Marker.CUBE,
            action=Marker.ADD,
        )
        qx, qy, qz, qw = (
            Rotation.from_matrix(rotation) * Rotation.from_euler('z', cuboid.yaw_rad)
        ).as_quat()
        cube.pose = Pose(
            position=Point(x=x, y=y, z=z),
            orientation=Quaternion(x=float(qx), y=float(qy), z=float(qz), w=float(qw)),
        )
        sx, sy, sz = (float(s) for s in cuboid.size_m)
        cube.scale = Vector3(x=sx, y=sy, z=sz)
        cube.color = ColorRGBA(r=r, g=g, b=b, a=float(alpha))
        markers.append(cube)
        label = Marker(
            header=resolve_header(header),
            ns=LABEL_NS_PREFIX + category,
            id=marker_id,
            type=Marker.TEXT_VIEW_FACING,
            action=Marker.ADD,
        )
        above = rotation @ (cuboid.center_m + np.array([0.0, 0.0, sz / 2 + text_height_m]))
        label.pose.position = Point(x=float(above[0]), y=float(above[1]), z=float(above[2]))
        label.scale.z = float(text_height_m)
        label.color = ColorRGBA(r=r, g=g, b=b, a=1.0)
        label.text = f'{category} {cuboid.score:.2f}'
        markers.append(label)
    return MarkerArray(markers=markers)


def random_cuboids(count: int, rng: np.random.Generator) -> list[Cuboid]:
    return [
        Cuboid(
            category=CATEGORIES[i % len(CATEGORIES)],
            center_m=rng.uniform(-4, 4, 3),
            size_m=rng.uniform(0.2, 2.0, 3),
            yaw_rad=float(rng.uniform(-np.pi, np.pi)),
            score=float(rng.uniform(0, 1)),
        )
        for i in range(count)
    ]


def median_ms(run: Callable[[], object], repeats: int) -> float:
    for _ in range(min(repeats, 20)):  # warm-up
        run()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return 1e3 * statistics.median(times)


def max_pose_difference(a: MarkerArray, b: MarkerArray) -> float:
    """Largest difference of any pose/scale number; raises if anything else differs."""
    if len(a.markers) != len(b.markers):
        raise RuntimeError(f'{len(a.markers)} markers vs {len(b.markers)}')
    worst = 0.0
    for ma, mb in zip(a.markers, b.markers):
        same = (ma.ns, ma.id, ma.type, ma.action, ma.text, ma.header, ma.color, ma.lifetime)
        if same != (mb.ns, mb.id, mb.type, mb.action, mb.text, mb.header, mb.color, mb.lifetime):
            raise RuntimeError(f'marker {ma.ns}/{ma.id} differs from the reference')
        for get in (
            lambda m: (m.pose.position.x, m.pose.position.y, m.pose.position.z),
            lambda m: (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z),
            lambda m: (m.pose.orientation.w, m.scale.x, m.scale.y, m.scale.z),
        ):
            worst = max(worst, float(np.max(np.abs(np.subtract(get(ma), get(mb))))))
    return worst


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--boxes', type=int, default=50)
    parser.add_argument('--repeats', type=int, default=200)
    args = parser.parse_args()
    cuboids = random_cuboids(args.boxes, np.random.default_rng(0))
    header = make_header(1_000_000_000, 'camera_color_optical_frame')
    frames = {
        'no frame rotation': None,
        'tilted camera frame': Rotation.from_euler('xz', [-110.0, 3.0], degrees=True).as_matrix(),
    }
    print(f'{args.boxes} boxes with labels, median of {args.repeats} runs\n')
    print(
        f'{"case":22s} {"batched ms":>11s} {"Marker() ms":>12s} {"per-box ms":>11s} '
        f'{"vs Marker()":>12s} {"vs per-box":>11s} {"max diff":>9s}'
    )
    blank = msg_adapters.markers.new_marker
    for name, rotation in frames.items():

        def batched(r: np.ndarray | None = rotation) -> MarkerArray:
            return cuboids_to_marker_array(cuboids, header=header, r_frame_box=r)

        new = median_ms(batched, args.repeats)
        msg_adapters.markers.new_marker = Marker
        try:
            constructed = median_ms(batched, args.repeats)
        finally:
            msg_adapters.markers.new_marker = blank
        ref = median_ms(
            lambda r=rotation: reference_marker_array(cuboids, header, r), args.repeats
        )
        diff = max_pose_difference(
            cuboids_to_marker_array(cuboids, header=header, r_frame_box=rotation),
            reference_marker_array(cuboids, header, rotation),
        )
        print(
            f'{name:22s} {new:11.3f} {constructed:12.3f} {ref:11.3f} '
            f'{constructed / new:11.1f}x {ref / new:10.1f}x {diff:9.1e}'
        )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

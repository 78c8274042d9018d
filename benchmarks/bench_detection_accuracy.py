"""Accuracy guard of the packaged detectors (not a test: prints numbers, exits 1 on a drop).

Synthesizes ``--frames`` held-out indoor frames (seed 202, never used for training), runs
``cog-ros eval detection`` on them (the node's pipeline and defaults) and on the real SUN RGB-D
frames when ``../shared/data/sunrgbd`` exists, and prints each category's AP next to the value
recorded in ``benchmarks/detection_accuracy.json`` (measured when the models were packaged, on
the same frames). A category more than ``--tolerance`` AP points below its record fails.

    .venv/bin/python benchmarks/bench_detection_accuracy.py [--frames 40] [--record]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.tools.eval_detection import eval_cog_command

REPO = Path(__file__).resolve().parents[1]
RECORD = REPO / 'benchmarks' / 'detection_accuracy.json'
REAL = REPO.parent / 'shared' / 'data' / 'sunrgbd'


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--frames', type=int, default=40)
    parser.add_argument('--tolerance', type=float, default=5.0, help='AP points')
    parser.add_argument('--record', action='store_true', help='store these numbers as the record')
    args = parser.parse_args()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for index in range(args.frames):
            write_synthetic_indoor_frame(Path(tmp), synthesize_indoor_frame(202, index))
        results[f'synthetic_seed202_{args.frames}'] = eval_cog_command(Path(tmp), progress=True)
    if REAL.is_dir():
        results['real_sunrgbd'] = eval_cog_command(REAL, progress=True)
    record = json.loads(RECORD.read_text()) if RECORD.exists() else {}
    failed = False
    for name, report in results.items():
        before = record.get(name, {})
        print(f'{name}: {report["frames"]} frames')
        print(f'  {"category":14s} {"AP":>6s} {"record":>7s} {"ratio":>6s}')
        for category, ap in report['AP'].items():
            old = before.get(category)
            ratio = '-' if not (ap is not None and old) else f'{ap / old:.2f}'
            print(
                f'  {category:14s} {"-" if ap is None else f"{ap:.1f}":>6s} '
                f'{"-" if old is None else f"{old:.1f}":>7s} {ratio:>6s}'
            )
            if ap is not None and old is not None and ap < old - args.tolerance:
                failed = True
        print(f'  mAP {report["mAP"]}')
    if args.record:
        RECORD.write_text(json.dumps({k: v['AP'] for k, v in results.items()}, indent=2) + '\n')
        print(f'recorded in {RECORD}')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())

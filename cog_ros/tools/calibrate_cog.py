"""``cog-ros calibrate cog``: fit the score -> confidence maps on held-out frames.

Runs exactly the node's pipeline (``cog-ros eval detection``'s runner) with every box it keeps
(``min_confidence`` 0, the node's box count), labels each box true / false positive with the
SUN RGB-D matching at IoU 0.25 and fits the logistic map of :mod:`cog_ros.core.cog.calibration`
per category. ``stage`` 'first': the maps of the first-stage models' S-SVM scores ``z``,
written back into each model (format 2 JSON, ``calibration`` plus a ``calibration_fit`` entry in
the metadata); 'full': the maps of the cascade's ``z + z'``, written into ``cog_context``. Use
frames that were not used for training (another synthesis seed).
"""

from __future__ import annotations

from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from cog_ros.core.cog.calibration import fit_platt
from cog_ros.core.cog.cascade_io import CASCADE_STEM, save_cascade_model
from cog_ros.core.cog.model_io import model_paths, save_cog_model
from cog_ros.core.errors import DatasetError
from cog_ros.tools.eval_detection import (
    ap_summary,
    frame_loaders,
    load_models,
    load_stage_cascade,
    node_detection_params,
    packaged_model_dir,
    run_detection,
)
from cog_ros.tools.executor import ExecutorSpec, open_executor


def calibrate_cog_command(
    data: Path,
    model: Path | None = None,
    *,
    out: Path | None = None,
    max_frames: int | None = None,
    progress: bool = False,
    iou_threshold: float = 0.25,
    stage: str | None = None,
    executor: ExecutorSpec | None = None,
) -> dict[str, dict[str, Any]]:
    """Calibrate the models (a file or folder; None = packaged) of ``stage`` (None: the
    node's) on the frames under ``data`` (on ``executor``, default this process; an unreadable
    frame stops it); write them to ``out`` (None: in place). Returns the fit per category.
    With the cascade (stage 'full') the maps of the categories it rescores go into it (they
    calibrate its final score); the other models (small objects, large ones it was not trained
    for), whose scores it passes through, keep theirs."""
    source = packaged_model_dir() if model is None else Path(model)
    models = load_models(source)
    base = node_detection_params()
    # no time budget: a fit must not depend on how loaded the machine was
    detection = replace(base, min_confidence=0.0, stage=stage or base.stage, time_budget_s=0.0)
    cascade = load_stage_cascade(source, detection, models)
    loaders = frame_loaders(data, max_frames)
    with open_executor(executor or ExecutorSpec(workers=1)) as pool:
        detections, truth, _ = run_detection(
            loaders,
            models,
            detection=detection,
            progress=progress,
            confidence=False,
            cascade=cascade,
            pool=pool,
        )
    _, _, results = ap_summary(detections, truth, [m.category for m in models], iou_threshold)
    fits, maps = {}, {}
    for m in models:
        result = results[m.category]
        true, false = int(result.is_tp.sum()), int((~result.is_tp).sum())
        if not true or not false:
            raise DatasetError(
                f'{data}: {m.category}: {true} true and {false} false detections in '
                f'{len(detections)} annotated frames; calibration needs both'
            )
        where = f'{Path(data).resolve()} ({len(detections)} frames)'
        calibration = fit_platt(result.scores, result.is_tp, source=f'Platt fit on {where}')
        fit = {
            'slope': calibration.slope,
            'offset': calibration.offset,
            'data': str(Path(data).resolve()),
            'frames': len(detections),
            'true_positives': true,
            'false_positives': false,
            'iou_threshold': iou_threshold,
            'score_at_confidence_0.5': calibration.score_at(0.5),
            'fitted_utc': datetime.now(UTC).isoformat(timespec='seconds'),
            'stage': detection.stage,
        }
        fits[m.category] = fit
        if cascade is not None and m.category in cascade.categories:  # its final score's map
            maps[m.category] = calibration
            continue
        calibrated = replace(
            m, calibration=calibration, metadata={**m.metadata, 'calibration_fit': fit}
        )
        target = Path(out) / f'cog_{m.category}' if out is not None else None
        if target is None:
            target = model_paths(source / f'cog_{m.category}' if source.is_dir() else source)[0]
        save_cog_model(target, calibrated)
    if cascade is not None:
        large = {c: fit for c, fit in fits.items() if c in maps}
        metadata = {**cascade.metadata, 'calibration_fit': large}
        calibrated_cascade = replace(cascade, calibration=maps, metadata=metadata)
        target = (Path(out) if out is not None else source) / CASCADE_STEM
        save_cascade_model(target, calibrated_cascade)
    return fits

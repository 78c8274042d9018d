"""sensor_msgs/CameraInfo <-> PinholeCamera / StereoCamera (the parts of image_geometry we need).

The read side is duck-typed on the CameraInfo field names (``k``, ``p``, ``r``, ``d``,
``binning_x``, ``binning_y``, ``roi``...), so rosbags dataclasses work as well as rclpy messages.
A PinholeCamera describes the image *as published*: binning and ROI are folded into its
matrices and size, so writing it back gives an equivalent CameraInfo with no binning or ROI.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sensor_msgs.msg import CameraInfo

from cog_ros.core.camera import PinholeCamera, StereoCamera
from cog_ros.core.errors import InputError
from msg_adapters.errors import MessageContentError, MessageSizeError
from msg_adapters.header import resolve_header

# A rectified pair shares fx and cy; these tolerances absorb float rounding of calibrations.
_FOCAL_RTOL = 1e-3
_CY_ATOL_PX = 0.5


def _field(msg: Any, name: str, size: int | None) -> np.ndarray:
    values = np.asarray(getattr(msg, name), dtype=np.float64).reshape(-1)
    if size is not None and values.size != size:
        raise MessageSizeError(
            f'CameraInfo.{name}: expected {size} values, got {values.size}',
            reason='bad_camera_info',
        )
    if not np.all(np.isfinite(values)):
        raise MessageContentError(
            f'CameraInfo.{name} has non-finite values: {values.tolist()}', reason='bad_camera_info'
        )
    return values


def _crop_and_bin(
    matrix: np.ndarray, x_offset: int, y_offset: int, bx: int, by: int
) -> np.ndarray:
    """Re-express a 3xN projection for pixels ``u' = (u - x_offset) / bx`` (same for v)."""
    out = matrix.copy()
    out[0] = (out[0] - x_offset * out[2]) / bx
    out[1] = (out[1] - y_offset * out[2]) / by
    return out


def camera_info_to_pinhole(msg: Any) -> PinholeCamera:
    """The camera of the published image described by a CameraInfo.

    Applies the ROI offset then the binning to K and P as image_geometry does
    (``cx' = (cx - roi.x_offset) / binning_x``, ``fx' = fx / binning_x``, ``Tx' = Tx / binning_x``;
    binning 0 means 1; an all-zero ROI means the full image), and sets the size to the ROI
    size (or ``width``/``height``) divided by the binning. An all-zero P is read as ``[K | 0]``
    and an all-zero R as the identity; an empty ``distortion_model`` as ``plumb_bob``.

    Raises:
        MessageContentError: K is all zeros ("uncalibrated camera"), the size is zero, or the
            matrices are not a valid camera.
        MessageSizeError: K, R or P do not have 9, 9, 12 values.
    """
    frame = getattr(getattr(msg, 'header', None), 'frame_id', '')
    k = _field(msg, 'k', 9).reshape(3, 3)
    if not np.any(k):
        raise MessageContentError(
            f'uncalibrated camera: CameraInfo K is all zeros (frame {frame!r})',
            reason='bad_camera_info',
        )
    p = _field(msg, 'p', 12).reshape(3, 4)
    if not np.any(p):
        p = np.hstack([k, np.zeros((3, 1))])
    r = _field(msg, 'r', 9).reshape(3, 3)
    if not np.any(r):
        r = np.eye(3)
    d = _field(msg, 'd', None)
    bx, by = max(1, int(msg.binning_x)), max(1, int(msg.binning_y))
    roi = msg.roi
    x_off, y_off = int(roi.x_offset), int(roi.y_offset)
    roi_w, roi_h = int(roi.width), int(roi.height)
    if x_off == y_off == roi_w == roi_h == 0:
        roi_w, roi_h = int(msg.width), int(msg.height)
    if roi_w // bx <= 0 or roi_h // by <= 0:
        raise MessageContentError(
            f'CameraInfo image size is empty: {roi_w}x{roi_h} px with binning {bx}x{by} '
            f'(frame {frame!r})',
            reason='bad_camera_info',
        )
    try:
        return PinholeCamera(
            width_px=roi_w // bx,
            height_px=roi_h // by,
            k=_crop_and_bin(k, x_off, y_off, bx, by),
            p=_crop_and_bin(p, x_off, y_off, bx, by),
            r=r,
            d=d,
            distortion_model=str(msg.distortion_model) or 'plumb_bob',
        )
    except InputError as error:
        raise MessageContentError(
            f'CameraInfo (frame {frame!r}): {error}', reason='bad_camera_info'
        ) from error


def pinhole_to_camera_info(
    camera: PinholeCamera,
    *,
    header: Any | None = None,
    frame_id: str = '',
    stamp_ns: int = 0,
) -> CameraInfo:
    """A CameraInfo (binning 0, empty ROI) describing ``camera`` exactly."""
    msg = CameraInfo(
        header=resolve_header(header, frame_id, stamp_ns),
        height=camera.height_px,
        width=camera.width_px,
        distortion_model=camera.distortion_model,
    )
    msg.d = camera.d.tolist()
    msg.k = camera.k.reshape(-1).tolist()
    msg.r = camera.r.reshape(-1).tolist()
    msg.p = camera.p.reshape(-1).tolist()
    return msg


def camera_infos_to_stereo(left_msg: Any, right_msg: Any) -> StereoCamera:
    """A rectified StereoCamera from the left and right CameraInfo of a pair.

    The baseline comes from the projections: ``B = -(P_right[3] - P_left[3]) / fx``.

    Raises:
        MessageContentError: the baseline is not positive (both P with the same Tx, or left and
            right swapped), or the two cameras are not a rectified pair (size, fx, fy, cy).
    """
    left, right = camera_info_to_pinhole(left_msg), camera_info_to_pinhole(right_msg)
    if (left.width_px, left.height_px) != (right.width_px, right.height_px):
        raise MessageContentError(
            f'stereo CameraInfo sizes differ: left {left.width_px}x{left.height_px}, '
            f'right {right.width_px}x{right.height_px}',
            reason='bad_stereo_pair',
        )
    for name, lv, rv in (('fx', left.fx, right.fx), ('fy', left.fy, right.fy)):
        if not np.isclose(lv, rv, rtol=_FOCAL_RTOL, atol=0):
            raise MessageContentError(
                f'not a rectified stereo pair: P {name} differs, left {lv:.6g}, right {rv:.6g}',
                reason='bad_stereo_pair',
            )
    if abs(left.cy - right.cy) > _CY_ATOL_PX:
        raise MessageContentError(
            f'not a rectified stereo pair: P cy differs, left {left.cy:.6g}, right {right.cy:.6g}',
            reason='bad_stereo_pair',
        )
    baseline_m = -(right.tx - left.tx) / right.fx
    if not baseline_m > 0:
        if right.tx == left.tx:
            hint = (
                'both P have the same Tx; the right CameraInfo must have P[3] = -fx * '
                'baseline (is the left CameraInfo published on both topics?)'
            )
        else:
            hint = 'the right P[3] is larger than the left one (are left and right swapped?)'
        raise MessageContentError(
            f'stereo baseline must be positive, got {baseline_m:.6g} m from left P[3]='
            f'{left.tx:.6g} and right P[3]={right.tx:.6g}: {hint}',
            reason='bad_stereo_pair',
        )
    return StereoCamera(left=left, right=right)

"""Dataset readers (ROS-free): files on disk -> numpy arrays and core value types.

* :mod:`.sunrgbd`: SUN RGB-D raw per-frame folders (image, bit-rotated depth, K, Rtilt, 3D boxes,
  room layout), the toolbox's upright-frame geometry, and a writer for the same layout.
* :mod:`.sunrgbd_processed`: the VoteNet / mmdetection3d ``sunrgbd_trainval`` form (upright
  point clouds + label files).
* :mod:`.kitti`: KITTI 2015 scene flow frames (stereo pairs at t=10/11, calibration, GT).
* :mod:`.kitti_png`: the KITTI disparity / flow PNG codecs.

Every reader raises :class:`cog_ros.core.errors.DatasetError` naming the missing or malformed
file.
"""

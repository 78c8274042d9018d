"""Dataset readers (ROS-free): files on disk -> numpy arrays and core value types.

* :mod:`.sunrgbd`: SUN RGB-D raw per-frame folders (image, bit-rotated depth, K, Rtilt, 3D boxes,
  room layout), the toolbox's upright-frame geometry, and a writer for the same layout.
* :mod:`.sunrgbd_processed`: the VoteNet / mmdetection3d ``sunrgbd_trainval`` form (upright
  point clouds + label files).
* :mod:`.sunrgbd_votenet_rgbd`: frames of the VoteNet index as RGB-D images (``votenet_rgbd/``:
  image, raw and filled depth, calib, VoteNet v1 boxes).
* :mod:`.sunrgbd_sources`: every SUN RGB-D frame under a folder, whatever its form, by name.
* :mod:`.kitti`: KITTI 2015 scene flow frames (stereo pairs at t=10/11, calibration, GT).
* :mod:`.kitti_png`: the KITTI disparity / flow PNG codecs.

Every reader raises :class:`cog_ros.core.errors.DatasetError` naming the missing or malformed
file.
"""

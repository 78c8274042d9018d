"""Synthetic indoor RGB-D scenes in the SUN RGB-D raw per-frame layout, with exact ground truth.

Pipeline (one module each): ``priors`` (category size priors with sources) -> ``furniture*``
(objects built from box/cylinder parts) -> ``rooms`` (room types, Manhattan shells) ->
``placement`` (furniture on the floor, small objects on support surfaces) -> ``clutter``
(lights, windows, pictures, books, desk items) -> ``camera`` (SUN RGB-D sensors, poses) ->
``scene`` (the pure layout stage, :func:`plan_indoor_scene`) -> ``render`` (Open3D ray casting,
``textures``/``materials``) -> ``sensor`` (depth and RGB sensor models) -> ``generate``
(frames, the extra ground-truth files, writing).
"""

"""Tunables of the baseline scene-flow initializer (SGBM stereo + dense optical flow)."""

from __future__ import annotations

from dataclasses import dataclass

from cog_ros.core.config import param
from cog_ros.core.errors import InputError

SGBM_MODES = ('sgbm', 'hh', 'sgbm_3way', 'hh4')
MATCH_ON = ('grey', 'colour')
FLOW_METHODS = ('dis', 'deepflow', 'farneback')
DIS_PRESETS = ('ultrafast', 'fast', 'medium')


@dataclass(frozen=True, slots=True)
class StereoParams:
    """OpenCV semi-global block matching (Hirschmüller 2008) on the rectified pair.

    Defaults measured on the KITTI 2015 dev frames (``benchmarks/bench_scene_flow.py``): matching
    the grey pair with the classic penalties 8·3 and 32·3 per block pixel gives D1-all 10.0 %
    against 15.8 % for the colour pair with 8 and 32 per channel (denser too: 91 % vs 79 %).
    """

    min_disparity_px: int = param(0, 'smallest disparity searched', (-2048, 2048))
    num_disparities_px: int = param(192, 'disparity search range, multiple of 16', (16, 4096))
    block_size_px: int = param(5, 'matching block size (odd)', (1, 31))
    match_on: str = param(
        'grey', 'grey (the luma of colour images) or colour (costs summed over 3 channels)'
    )
    p1_px2: int = param(
        24, 'SGM penalty P1 = this * block_size^2 (disparity steps of 1 px)', (0, 10000)
    )
    p2_px2: int = param(
        96, 'SGM penalty P2 = this * block_size^2 (larger disparity jumps)', (0, 40000)
    )
    uniqueness_ratio_pct: int = param(10, 'best cost must beat the 2nd best by this %', (0, 100))
    disp12_max_diff_px: int = param(1, 'left-right check tolerance; negative disables', (-1, 128))
    speckle_window_px: int = param(100, 'max size of a speckle region to remove; 0 off', (0, 1000))
    speckle_range_px: int = param(2, 'max disparity variation inside a speckle region', (0, 64))
    pre_filter_cap: int = param(63, 'clip of the prefiltered image derivative', (1, 63))
    mode: str = param('sgbm_3way', 'one of sgbm, hh, sgbm_3way, hh4')
    pad_left: bool = param(
        True, 'pad the left border by the search range so the leftmost columns get estimates'
    )

    def __post_init__(self) -> None:
        if self.num_disparities_px % 16 != 0 or self.num_disparities_px <= 0:
            raise InputError(
                'num_disparities_px must be a positive multiple of 16, '
                f'got {self.num_disparities_px}'
            )
        if self.block_size_px % 2 == 0 or self.block_size_px < 1:
            raise InputError(f'block_size_px must be odd and >= 1, got {self.block_size_px}')
        if self.mode not in SGBM_MODES:
            raise InputError(f'mode must be one of {SGBM_MODES}, got {self.mode!r}')
        if self.p2_px2 < self.p1_px2:
            raise InputError(f'p2_px2 ({self.p2_px2}) must be >= p1_px2 ({self.p1_px2})')
        if self.match_on not in MATCH_ON:
            raise InputError(f'match_on must be one of {MATCH_ON}, got {self.match_on!r}')

    @property
    def max_disparity_px(self) -> int:
        return self.min_disparity_px + self.num_disparities_px - 1


@dataclass(frozen=True, slots=True)
class FlowParams:
    """Dense optical flow between consecutive left images."""

    method: str = param('dis', 'dis (Kroeger 2016), deepflow (Weinzaepfel 2013) or farneback')
    dis_preset: str = param('medium', 'DIS preset: ultrafast, fast or medium')
    dis_variational_iterations: int = param(
        5, 'DIS variational refinement iterations per scale', (0, 100)
    )
    dis_finest_scale: int = param(
        0,
        'finest pyramid level DIS estimates (0 = full resolution; the presets stop at 1 or 2); '
        "-1 keeps the preset's",
        (-1, 10),
    )

    def __post_init__(self) -> None:
        if self.method not in FLOW_METHODS:
            raise InputError(f'method must be one of {FLOW_METHODS}, got {self.method!r}')
        if self.dis_preset not in DIS_PRESETS:
            raise InputError(f'dis_preset must be one of {DIS_PRESETS}, got {self.dis_preset!r}')


@dataclass(frozen=True, slots=True)
class BaselineSceneFlowParams:
    """The non-semantic initializer that the cascade refines."""

    stereo: StereoParams = StereoParams()
    flow: FlowParams = FlowParams()

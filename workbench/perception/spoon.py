"""Where the spoon is in a crop, from the recorded joint angles.

The slave's forward kinematics (a UR5 in a PyBullet world of its own) through the camera calibration of
the episode file's `env_args`: no rendering, so it works on any recorded episode.

    spoon_pixels       per joint vector, the spoon head's (tool centre point's) pixel, the pixels the spoon
                       covers (the silhouettes of its handle and cup boxes, `UR5Arm.spoon_boxes`) and the share
                       of the spoon the camera sees past the arm (rays from the eye), in one pass
    episode_spoon_pixels  the same for every crop of a list of episodes, one PyBullet world per file: `eval dcae`'s
                       spoon-tip probe and spoon PSNR
    episode_spoon_masks   its masks alone: the DCAE's spoon-weighted loss (`train dcae --spoon-weight`)

The masks ignore occlusion (the spoon under the wrist is still marked): the spoon-weighted loss then
weights a few wrist pixels too, and the spoon PSNR counts what covers the spoon, which the crop shows. The
visible share says where the spoon is in view (`eval dcae`'s figure shows such crops).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from itertools import groupby

import numpy as np

# The box corners' signs: the 8 corners of a box are centre + R @ (signs * half extents).
_CORNER_SIGNS = np.array([(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)


@contextmanager
def _slave(env_args: dict) -> Iterator[tuple]:
    """The slave UR5 of the cell alone in a PyBullet world, and the camera calibration of `env_args`."""
    from workbench.data.env_args import camera_calibration_from_env_args
    from workbench.sim.arm import UR5Arm
    from workbench.sim.layout import SLAVE_BASE_XY
    from workbench.sim.quiet import connect

    calibration = camera_calibration_from_env_args(env_args)
    client = connect()
    try:
        yield UR5Arm(client, "slave", SLAVE_BASE_XY), calibration
    finally:
        client.disconnect()


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of 2-D points ``(P, 2)``, counter-clockwise in (u, v) (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.round(points, 9)))

    def half(seq):
        chain: list = []
        for p in seq:
            while len(chain) >= 2 and _cross(chain[-2], chain[-1], p) <= 0:
                chain.pop()
            chain.append(p)
        return chain

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def _cross(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def fill_convex(mask: np.ndarray, hull: np.ndarray) -> None:
    """Set the pixels of ``mask`` ``(H, W)`` whose centres lie inside the convex polygon ``hull`` (counter-
    clockwise ``(V, 2)`` in (u, v), as `_convex_hull` gives), in place; a hull outside the mask sets nothing."""
    if len(hull) < 3:
        return
    h, w = mask.shape
    u0, v0 = np.maximum(np.floor(hull.min(0)).astype(int), 0)
    u1, v1 = np.minimum(np.ceil(hull.max(0)).astype(int) + 1, (w, h))
    if u0 >= u1 or v0 >= v1:
        return
    vv, uu = np.mgrid[v0:v1, u0:u1] + 0.5  # pixel centres
    inside = np.ones(uu.shape, bool)
    for a, b in zip(hull, np.roll(hull, -1, axis=0), strict=True):
        inside &= (b[0] - a[0]) * (vv - a[1]) - (b[1] - a[1]) * (uu - a[0]) >= 0
    mask[v0:v1, u0:u1] |= inside


def _arm_spoon_mask(arm, calibration, side: int) -> np.ndarray:
    mask = np.zeros((side, side), bool)
    for centre, R, half in arm.spoon_boxes():
        corners = centre + (_CORNER_SIGNS * half) @ R.T
        fill_convex(mask, _convex_hull(calibration.crop_pixel(corners)))
    return mask


def spoon_pixels(joint_pos: np.ndarray, env_args: dict, side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each joint vector ``(N, 6)``: the crop pixel (u, v) of the spoon head ``(N, 2)``, the crop pixels the
    spoon covers, bool ``(N, 1, side, side)`` (occlusion ignored), and the share of the spoon the camera sees past
    the arm, ``(N,)`` in [0, 1] (`UR5Arm.spoon_visible_share`)."""
    tips, masks, visible = [], [], []
    with _slave(env_args) as (arm, calibration):
        for q in np.asarray(joint_pos, dtype=np.float64).reshape(-1, 6):
            arm.reset_q(q)
            tips.append(arm.tcp_pose()[0])
            masks.append(_arm_spoon_mask(arm, calibration, side))
            visible.append(arm.spoon_visible_share(calibration.config.eye))
        tip_pixels = calibration.crop_pixel(np.asarray(tips).reshape(-1, 3))
    return (tip_pixels.reshape(-1, 2), np.stack(masks)[:, None] if masks else np.zeros((0, 1, side, side), bool),
            np.asarray(visible, dtype=float))


def episode_spoon_pixels(infos: Sequence, side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`spoon_pixels` for every frame of ``infos`` (learners ``EpisodeInfo``), in their order: tips ``(sum of T, 2)``,
    masks ``(sum of T, 1, side, side)`` and visible shares ``(sum of T,)``, aligned with
    ``learners.data.load_images(infos, ...)``'s images."""
    from learners.data import file_env_args, read_joints

    parts = [spoon_pixels(np.concatenate([read_joints(info) for info in group]), file_env_args(file), side)
             for file, group in groupby(infos, key=lambda info: info.file)]  # a file's episodes share its camera
    if not parts:
        return np.zeros((0, 2)), np.zeros((0, 1, side, side), bool), np.zeros(0)
    return tuple(np.concatenate(arrays) for arrays in zip(*parts, strict=True))


def episode_spoon_masks(infos: Sequence, side: int) -> np.ndarray:
    """The masks of `episode_spoon_pixels`: ``train_dcae_job(..., spoon_masks=)``'s provider."""
    return episode_spoon_pixels(infos, side)[1]

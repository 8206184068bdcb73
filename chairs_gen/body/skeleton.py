"""The SMPL-X skeleton: joint names and kinematic tree (exactly SMPL-X's, 55 joints)."""

from __future__ import annotations

from smplx.joint_names import JOINT_NAMES

NUM_JOINTS = 55
SMPLX_JOINT_NAMES: tuple[str, ...] = tuple(JOINT_NAMES[:NUM_JOINTS])
# SMPL-X's kintree_table[0] (parent of each joint; -1 for the pelvis)
SMPLX_PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15,
    20, 25, 26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 20, 37, 38,
    21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50, 21, 52, 53,
)
NUM_BODY_JOINTS = 21  # after the pelvis: left_hip .. right_wrist
BODY_JOINTS = 1 + NUM_BODY_JOINTS  # the pelvis and the body joints: what the metrics and spheres use
NUM_HAND_JOINTS = 15
JAW, LEFT_EYE, RIGHT_EYE = 22, 23, 24
LEFT_HAND_START, RIGHT_HAND_START = 25, 40

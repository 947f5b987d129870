"""Named keypoint sets and the correspondence between them.

Two sets are named here: COCO-17 (what 2D pose datasets and metrics use) and MediaPipe's
33 pose landmarks (what the landmark detector of this project outputs). Names follow the
subject's own side: ``left_*`` is the subject's left, which is +X in the body frame and
appears on the RIGHT of a front-facing image.

A body backend provides every keypoint of a set as a fixed linear combination of its
vertices (a (K, V) regressor), so keypoints follow shape and pose and are differentiable.
"""

from __future__ import annotations

COCO17: tuple[str, ...] = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)  # fmt: skip

MEDIAPIPE33: tuple[str, ...] = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer",
    "right_eye_inner", "right_eye", "right_eye_outer", "left_ear", "right_ear",
    "mouth_left", "mouth_right", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_pinky", "right_pinky", "left_index", "right_index",
    "left_thumb", "right_thumb", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_heel", "right_heel", "left_foot_index", "right_foot_index",
)  # fmt: skip

KEYPOINT_SETS: dict[str, tuple[str, ...]] = {"coco17": COCO17, "mediapipe33": MEDIAPIPE33}

# MediaPipe landmarks that denote the same anatomical point as a COCO-17 keypoint.
# (MediaPipe's hips sit a little higher and wider than COCO's; they are still the
# hip joints, and fitting code may down-weight them.)
MEDIAPIPE_TO_COCO: dict[str, str] = {
    name: name
    for name in (
        "nose", "left_eye", "right_eye", "left_ear", "right_ear",
        "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
        "left_wrist", "right_wrist", "left_hip", "right_hip",
        "left_knee", "right_knee", "left_ankle", "right_ankle",
    )
}  # fmt: skip


def keypoint_names(set_name: str) -> tuple[str, ...]:
    """Names of a keypoint set, in order; a clear error for an unknown set."""
    try:
        return KEYPOINT_SETS[set_name]
    except KeyError:
        raise KeyError(
            f"unknown keypoint set {set_name!r}; known sets: {', '.join(KEYPOINT_SETS)}"
        ) from None


def correspondence(src: str, dst: str) -> list[tuple[int, int]]:
    """Index pairs ``(i_src, i_dst)`` of keypoints that denote the same point.

    Example: ``correspondence("mediapipe33", "coco17")`` pairs MediaPipe's 17 body
    landmarks with COCO's keypoints.
    """
    src_names = keypoint_names(src)
    keypoint_names(dst)  # clear error for an unknown set
    if src == dst:
        return [(i, i) for i in range(len(src_names))]
    if {src, dst} != {"mediapipe33", "coco17"}:
        raise KeyError(f"no correspondence defined between {src!r} and {dst!r}")
    pairs = []
    for mp_name, coco_name in MEDIAPIPE_TO_COCO.items():
        i_mp, i_coco = MEDIAPIPE33.index(mp_name), COCO17.index(coco_name)
        pairs.append((i_mp, i_coco) if src == "mediapipe33" else (i_coco, i_mp))
    return sorted(pairs)


def mirror_name(name: str) -> str:
    """The keypoint on the other side of the body (``left_knee`` <-> ``right_knee``)."""
    for a, b in (("left", "right"), ("right", "left")):
        if name.startswith(a + "_"):
            return b + name[len(a) :]
        if name.endswith("_" + a):
            return name[: -len(a)] + b
    return name

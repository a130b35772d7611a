"""The sample schema: every data source (embedded world, OpenUAV, precomputed features) and the closed loop
produce batches with these keys, so front-ends and heads never know where a sample came from.

Shapes are per batch (B samples). Frames: body = current pose, x forward, y right, z down, metres;
world = NED, metres; start = the body frame of the episode's first image frame (OpenUAV's ``trajectory`` frame).
Views are ordered as :data:`VIEWS`.
"""

from __future__ import annotations

#: camera order of every multi-view tensor (FOV 90 each).
VIEWS: tuple[str, ...] = ("front", "rear", "left", "right", "down")
#: each view's camera axes in the body frame, rows (optical axis, image right, image down): the one statement of
#: how the cameras are mounted, for the renderer that draws the views and the front-ends that lift them to 3-D
VIEW_AXES: dict[str, tuple[tuple[float, float, float], ...]] = {
    "front": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "rear": ((-1, 0, 0), (0, -1, 0), (0, 0, 1)),
    "left": ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
    "right": ((0, 1, 0), (-1, 0, 0), (0, 0, 1)),
    "down": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),  # image top = forward
}

# --- expert (supervision) ---------------------------------------------------------------------------------
WAYPOINTS = "waypoints"  # float32 [B, T, 3]  expert's next T waypoints (1 m apart), body frame
TARGET = "target"  # float32 [B, 3]  expert's local target = WAYPOINTS[:, r], r = min(4, T-1)

# --- observation ------------------------------------------------------------------------------------------
DEPTH = "depth"  # float32 [B, V, H, W]  metres, clipped at DEPTH_MAX
SEMANTIC = "semantic"  # uint8 [B, V, H, W]  class ids (see SEMANTIC_* below; embeddings cast them to long)
HISTORY = "history"  # float32 [B, K, 3]  past K image-frame positions in the current body frame, oldest first
HISTORY_MASK = "history_mask"  # bool [B, K]  which history entries exist (early frames have fewer)
# uint8 [B, K, V, H, W]: the depth views at those past frames as stored codes (metres * DEPTH_UINT8_SCALE, 0 if
# absent), a quarter of float32's bytes for the largest key; dynfly.front_ends.encoders.depth_code_metres converts
HISTORY_DEPTH = "history_depth"
INSTRUCTION = "instruction"  # int64 [B, L]  hashed word ids of the instruction, 0 = padding
# float32 [B, K]: the numbers written in the instruction, in order (e.g. the yaw angle to the trajectory end in
# degrees, positive right), K = INSTRUCTION_NUMBERS_K, 0-padded; INSTRUCTION_NUMBERS_MASK bool [B, K] marks them
INSTRUCTION_NUMBERS = "instruction_numbers"
INSTRUCTION_NUMBERS_MASK = "instruction_numbers_mask"
# float32 [B, 4]: odometry since the episode's first image frame: the current position in the start frame
# (dx, dy, dz, metres) and the yaw change since then (radians, wrapped to [-pi, pi), positive right)
ODOMETRY = "odometry"
POSE = "pose"  # float32 [B, 7]  world position (3) + quaternion [x, y, z, w] (4)
EPISODE = "episode"  # int64 [B]  index of the episode in its split
FRAME = "frame"  # int64 [B]  image-frame index within the episode

# --- precomputed front-end features (data=features) ---------------------------------------------------------
CONTEXT = "context"  # float32 [B, D] or [B, M, D]
PRED_TARGET = "pred_target"  # float32 [B, 3]  the front-end's own local target

INSTRUCTION_NUMBERS_K = 4  # numbers of the instruction kept per sample

DEPTH_MAX = 100.0  # metres; OpenUAV stores uint8 depth as metres * 2.55
DEPTH_UINT8_SCALE = 2.55

SEMANTIC_NONE = 0  # sky / nothing hit within DEPTH_MAX
SEMANTIC_GROUND = 1
SEMANTIC_BUILDING = 2
SEMANTIC_OBJECT0 = 3  # object category k has id SEMANTIC_OBJECT0 + k


def anchor_index(horizon: int) -> int:
    """The paper's target anchor ``r = min(4, T - 1)``."""
    return min(4, horizon - 1)

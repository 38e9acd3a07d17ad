"""LeRobot's names for this cell's data: the contract between `workbench export lerobot`
(`workbench.interop.lerobot_format` re-exports these) and a LeRobot policy run in the cell
(`workbench.execution.lerobot_policy`), kept here, below both, so that neither layer imports the other."""

from __future__ import annotations

# One follower arm (the slave UR5) whose 6 joint targets are the action, led by a master UR5 (its joints are
# observation.master_state): LeRobot names such a robot "<arm>_follower" (so101_follower, koch_follower); its
# "bi_" prefix means two follower arms. Exports before this said "bi_ur5".
ROBOT_TYPE = "ur5_follower"

# Feature names: LeRobot's conventions (observation.state, action, observation.images.<camera>).
STATE = "observation.state"            # obs/joint_pos, the slave's joints
ACTION = "action"                      # actions
MASTER_STATE = "observation.master_state"  # obs/master_joint_pos
FORCE = "observation.force"            # obs/ft, the slave wrist wrench
REFLECTED_FORCE = "observation.reflected_force"  # obs/reflected_force (teleoperation)
RGB_KEY = "observation.images.kinect"          # obs/rgb, a video
# obs/depth, a numeric float32 feature in metres, shape [H, W, 1] (0 = no reading): not a camera, which in
# LeRobot is an "image"/"video" feature of 3 channels, and no "image" in the name, which LeRobot's
# aggregate_stats takes for a camera's (3, 1, 1) stats.
DEPTH_KEY = "observation.depth"


def task_of(bowl: str, volume: str) -> str:
    """The episode's task string (meta/tasks.parquet; a LeRobot policy's language instruction): the bowl and the
    barley level."""
    return f"scoop barley from the {bowl} bowl, {volume} barley level"

# No goal list: the robot waits for goals from DDS (RViz's 2D Goal Pose on goal_pose, or
# `omniflow monitor goal X Z`). Run with mission.finish_when_done=false (docs/dds.md).
goals: []

"""What every layer shares: errors, frames, units and physics, the grasp score, GraspSet, and the stage hook."""

"""Pictures of planned grasps: a PNG (``render``) and a self-contained interactive HTML page (``view``)."""

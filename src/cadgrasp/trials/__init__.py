"""Simulated trials of planned grasps, part by part, through each family's simulation adapter."""

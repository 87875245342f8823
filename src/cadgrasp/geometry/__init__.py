"""Geometry on meshes: ray casting (Embree), height maps, resting poses."""

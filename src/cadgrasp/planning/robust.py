"""Robustness: the share of K perturbed placements of a grasp that still pass the planner's own
geometric and load tests, as Dex-Net's robust grasp metrics do, here with the exact tests the
families already have.

A robot misses a grasp's pose a little (calibration, the part's placement on the table). Each
perturbation moves the tool by a uniform offset within ``noise_mm`` across its approach axis and
tilts the axis by a uniform angle up to ``noise_deg`` about a random axis across it: the pose noise
``simulate`` puts on its noisy copies (``sim.baseline.jitter_poses``). The same K perturbations,
drawn once from a fixed seed in each grasp's own frame, serve every grasp, so that robustness
compares grasps on equal draws and a plan is deterministic. Each family re-tests the perturbed
placements itself (``Family.perturbed_pass``), vectorised over every grasp x perturbation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.core.frames import matrices_from_quaternions
from cadgrasp.families import family


@dataclass(frozen=True)
class Noise:
    """K placement errors in a grasp's own frame: offsets (K, 2) mm along its x and y axes, and
    tilts of its approach by ``tilt_rad`` (K,) about the in-plane direction at ``about_rad`` (K,)."""

    offsets: np.ndarray
    about_rad: np.ndarray
    tilt_rad: np.ndarray


def placement_noise(samples: int, noise_mm: float, noise_deg: float, seed: int = 0) -> Noise:
    """``samples`` placement errors: offsets uniform over a disk of ``noise_mm``, tilts uniform in
    [-noise_deg, noise_deg] about a uniformly random axis across the approach."""
    rng = np.random.default_rng(seed)
    phi = rng.uniform(0.0, 2.0 * np.pi, samples)
    radius = noise_mm * np.sqrt(rng.random(samples))
    about = rng.uniform(0.0, 2.0 * np.pi, samples)
    tilt = np.radians(rng.uniform(-noise_deg, noise_deg, samples))
    return Noise(offsets=np.column_stack([radius * np.cos(phi), radius * np.sin(phi)]), about_rad=about,
                 tilt_rad=tilt)


def perturbed_poses(grasps, noise: Noise) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every grasp of ``grasps`` under every error of ``noise``: positions (K, M, 3) mm, approach
    axes (K, M, 3) and tool x axes (K, M, 3), unit, part frame."""
    rotation = matrices_from_quaternions(grasps.quaternions)                     # (K, 3, 3)
    x, y, z = rotation[:, :, 0], rotation[:, :, 1], rotation[:, :, 2]
    offsets = noise.offsets
    positions = (np.asarray(grasps.positions, dtype=float)[:, None, :] + offsets[None, :, :1] * x[:, None, :]
                 + offsets[None, :, 1:] * y[:, None, :])
    # Rodrigues' rotation about ``about`` (across z, so perpendicular to it) by the tilt angle.
    c, s = np.cos(noise.about_rad)[None, :, None], np.sin(noise.about_rad)[None, :, None]
    about = c * x[:, None, :] + s * y[:, None, :]                                 # (K, M, 3)
    cos_t, sin_t = np.cos(noise.tilt_rad)[None, :, None], np.sin(noise.tilt_rad)[None, :, None]
    axes = cos_t * z[:, None, :] + sin_t * np.cross(about, z[:, None, :])
    # The x axis turns with the same rotation: v cos t + (k x v) sin t + k (k . v)(1 - cos t).
    along = np.einsum("kmi,ki->km", about, x)[..., None]
    x_axes = cos_t * x[:, None, :] + sin_t * np.cross(about, x[:, None, :]) + about * along * (1.0 - cos_t)
    return positions, axes, x_axes


def robustness(ctx, grasps, noise: Noise) -> np.ndarray | None:
    """(K,) share of the perturbed placements of each grasp that pass its family's own tests, or
    None when the family has no perturbed re-test."""
    if len(grasps) == 0:
        return np.zeros(0)
    positions, axes, x_axes = perturbed_poses(grasps, noise)
    passed = family(grasps.tool.family).perturbed_pass(ctx, grasps, positions, axes, x_axes)
    if passed is None:
        return None
    return np.asarray(passed, dtype=float).mean(axis=1)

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

import math
from dataclasses import dataclass

import numpy as np

from cadgrasp.core.frames import matrices_from_quaternions
from cadgrasp.families import family


#: One-sided level at which K draws decide a grasp's side of the threshold on their own.
SIDE_LEVEL = 0.05
#: Further draws, as a multiple of K, for a grasp the first K leave undecided.
REFINE_FACTOR = 4
#: Seed of the first K draws and of the refinement's draws.
SEED, REFINE_SEED = 0, 1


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


def undecided(passes: np.ndarray, draws: int, threshold: float) -> np.ndarray:
    """(M,) bool: grasps whose ``passes`` (M,) int of ``draws`` are likely, at ``SIDE_LEVEL`` each
    side, both for a true share at ``threshold`` or above and for one below it. A threshold of 0
    or 1 is decided by any count."""
    passes = np.asarray(passes, dtype=int)
    if not 0.0 < threshold < 1.0 or draws <= 0:
        return np.zeros(len(passes), dtype=bool)
    k = np.arange(draws + 1)
    log_pmf = (math.lgamma(draws + 1) - np.array([math.lgamma(i + 1) + math.lgamma(draws - i + 1) for i in k])
               + k * math.log(threshold) + (draws - k) * math.log1p(-threshold))
    pmf = np.exp(log_pmf)
    at_most = np.cumsum(pmf)                       # P(X <= x) at the threshold's share
    at_least = np.cumsum(pmf[::-1])[::-1]          # P(X >= x)
    return (at_least[passes] > SIDE_LEVEL) & (at_most[passes] > SIDE_LEVEL)


def refined_robustness(ctx, grasps, samples: int, noise_mm: float, noise_deg: float,
                       threshold: float) -> np.ndarray | None:
    """(M,) robustness of each grasp (``robustness`` over ``samples`` draws), refined with
    ``REFINE_FACTOR`` x ``samples`` further draws where the first leave ``threshold`` undecided
    (``undecided``); None when the family has no perturbed re-test."""
    share = robustness(ctx, grasps, placement_noise(samples, noise_mm, noise_deg, SEED))
    if share is None or len(share) == 0:
        return share
    open_ = np.flatnonzero(undecided(np.rint(share * samples), samples, threshold))
    if len(open_):
        more = REFINE_FACTOR * samples
        extra = robustness(ctx, grasps.take(open_), placement_noise(more, noise_mm, noise_deg, REFINE_SEED))
        share = share.copy()
        share[open_] = (share[open_] * samples + extra * more) / (samples + more)
    return share

"""The pipeline: load part -> sample surface -> evaluate per tool -> cluster -> rank -> grasp document.

Shared by the Python API, the CLI and batch runs. ``plan`` / ``plan_solids`` give the planned
grasps; ``plan_document`` / ``solid_documents`` add the tool selection and the grasp document, the
one definition of what ``cadgrasp plan`` writes. Writing the file is left to the caller.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from cadgrasp.core import scoring, stages
from cadgrasp.planning import cluster, rank, reach, robust
from cadgrasp.io.file_names import solid_file_names
from cadgrasp.core.grasps import GraspSet
from cadgrasp.families import FOOTPRINT, family
from cadgrasp.part.model import Part, load_part, load_solids
from cadgrasp.families.planning import PlanContext, PlanOptions
from cadgrasp.geometry.raycast import RayCaster
from cadgrasp.part.sampling import SurfaceSamples, sample_surface
from cadgrasp.tools import ToolSpec, load_tools


@dataclass
class PlanResult:
    part: Part
    samples: SurfaceSamples
    grasp_sets: list[GraspSet]   # one per tool, in the order the tools were given
    options: PlanOptions
    timings: dict = field(default_factory=dict)  # seconds per stage
    poses: list[reach.PoseReach] | None = None   # resting poses with their reachable grasps; None: not asked


#: ``beside(work)`` starts ``work()`` somewhere else (another process) and returns a function that
#: waits for what ``work`` returned, or raises what it raised; that function returns None when the
#: other place ended without an outcome (``work`` is then done here). ``beside`` itself returns
#: None when there is no such place now.
Beside = Callable[[Callable[[], dict]], "Callable[[], dict | None] | None"]


def plan_part(part: Part, tools: list[ToolSpec], spacing: float | None = None,
              options: PlanOptions | None = None, samples: "SurfaceSamples | Callable[[], SurfaceSamples] | None" = None,
              beside: Beside | None = None) -> PlanResult:
    """Plan ``part`` for every tool. ``samples``: the part's surface samples at ``spacing`` when
    they were made already (``sample_surface`` of the same part and spacing), or a function that
    gives them (a reader still sampling); None samples the part here. ``beside``: where some tool
    families may be planned at the same time (``_evaluate``); None plans them all here."""
    options = (options or PlanOptions()).validate()
    timings = {}
    t0 = time.perf_counter()
    samples, poses = _sampled(part, tools, spacing, options, samples)
    timings["sample"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    stages.mark("planning grasps", part.path)
    ctx, candidates = _evaluate(part, samples, options, tools, beside)
    timings["evaluate"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    eps = options.position_eps_mm or 1.5 * samples.spacing
    final = []
    for tool, grasp_set in zip(tools, candidates):
        fam = family(tool.family)
        if fam.verifies:
            grasp_set = _verified(ctx, grasp_set, fam.verify, options, eps)
        elif options.cluster:
            if fam.thinning == FOOTPRINT:
                # Grasps closer than one footprint width overlap on the part: keep the better one.
                grasp_set = cluster.thin_by_distance(grasp_set, max(eps, 2.0 * tool.footprint_radius_mm()))
            else:
                grasp_set = cluster.cluster_dbscan(grasp_set, options.normal_angle_deg, eps)
        final.append(grasp_set)
    timings["cluster_rank"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    final = [rank.rank(grasp_set) for grasp_set in _with_robustness(ctx, final, options)]
    timings["robustness"] = time.perf_counter() - t0

    if options.poses != "none":
        t0 = time.perf_counter()
        poses = reach.reach(part, final, options, poses)
        timings["poses"] = time.perf_counter() - t0
    else:
        poses = None
    return PlanResult(part=part, samples=samples, grasp_sets=final, options=options, timings=timings,
                      poses=poses)


def _sampled(part: Part, tools: list[ToolSpec], spacing: float | None, options: PlanOptions, samples):
    """Stage 2, sample the surface (``plan_part``'s ``samples``): the SurfaceSamples, and the
    part's resting poses when they were made while a reader sampled (else None)."""
    # The mesh's shared caches (bounding sphere: ray origins; convex hull: resting poses), made
    # while a reader may still sample the part rather than after, and before ``beside`` starts
    # planning elsewhere, which then has them too. No ray is cast when the early outs decide every
    # tool (``_decided_outright``): the sphere is then not made.
    _ = part.mesh.triangles
    if any(family(tool.family).rejects_outright(tool, part, options) is None for tool in tools):
        _ = part.mesh.bounding_sphere
    if options.poses != "none":
        _ = part.mesh.convex_hull
    stages.mark("sampling the surface", part.path)
    poses = None
    if callable(samples):
        # The resting poses depend on the mesh and the centre of mass alone: made while the reader
        # samples rather than after it.
        poses = reach.resting_poses(part, options)
        samples = samples()
    return (sample_surface(part, spacing) if samples is None else samples), poses


def _with_robustness(ctx, grasp_sets: list[GraspSet], options: PlanOptions) -> list[GraspSet]:
    """Each set's grasps with their robustness (``planning.robust``) as a score part, mixed into the
    score (``core.scoring.with_robustness``), refined where ``options.min_robustness`` is at stake
    (``robust.refined_robustness``); sets of a family without a perturbed re-test, or every
    set when ``options.robustness_samples`` is 0, are left as they are."""
    if not options.robustness_samples:
        return grasp_sets
    for grasp_set in grasp_sets:
        share = robust.refined_robustness(ctx, grasp_set, options.robustness_samples, options.noise_mm,
                                          options.noise_deg, options.min_robustness)
        if share is None:
            continue
        grasp_set.score_parts["robustness"] = share
        grasp_set.score = scoring.with_robustness(grasp_set.score, share)
    return grasp_sets


def _evaluate(part: Part, samples: SurfaceSamples, options: PlanOptions, tools: list[ToolSpec],
              beside: Beside | None = None):
    """Stage 3, evaluate per tool: the plan context and every tool's candidate grasps (in tool order).

    Families are planned independently, so with ``beside`` and two or more families the families
    are split into two shares of about equal ``Family.planning_weight`` and the lighter share is
    planned by ``beside`` while this process plans the other. ``beside`` is asked before anything
    here casts a ray. Families that ``beside`` could not finish are planned here, which meets the
    same failure (and reports it) or plans them."""
    decided = _decided_outright(part, samples, options, tools)
    by_family: dict[str, list[int]] = {}
    for i, tool in enumerate(tools):
        if i not in decided:
            by_family.setdefault(tool.family, []).append(i)
    names = list(by_family)
    elsewhere, waiting = [], None
    if beside is not None and len(names) >= 2:
        here, there = split_by_weight([family(n).planning_weight * len(by_family[n]) for n in names])
        elsewhere = [names[i] for i in there]
        waiting = beside(lambda: _plan_families(None, part, samples, options, tools, by_family, elsewhere))
        if waiting is not None:
            names = [names[i] for i in here]
    ctx = PlanContext(part=part, samples=samples, caster=RayCaster(part.mesh), options=options)
    candidates = _plan_families(ctx, part, samples, options, tools, by_family, names)
    candidates.update(decided)
    if waiting is not None:
        planned = waiting()
        candidates.update(planned if planned is not None
                          else _plan_families(ctx, part, samples, options, tools, by_family, elsewhere))
    return ctx, [candidates[i] for i in range(len(tools))]


def _decided_outright(part: Part, samples: SurfaceSamples, options: PlanOptions, tools: list[ToolSpec]) -> dict:
    """{tool index: empty GraspSet} of the tools whose family rejects the part before testing any
    sample (``Family.rejects_outright``: payload, a force rating, a part too small for the tool):
    every sample is that filter's, as the planner would count it, and no ray is cast for them."""
    if len(samples) == 0:
        return {}
    decided = {}
    for i, tool in enumerate(tools):
        verdict = family(tool.family).rejects_outright(tool, part, options)
        if verdict is not None:
            decided[i] = GraspSet.empty(tool, {verdict: len(samples)}, len(samples))
    return decided


def _plan_families(ctx, part, samples, options, tools, by_family: dict, names: list) -> dict[int, GraspSet]:
    """{tool index: candidate GraspSet} of the families ``names`` (a context is made when None)."""
    if ctx is None and names:
        ctx = PlanContext(part=part, samples=samples, caster=RayCaster(part.mesh), options=options)
    out = {}
    # Heaviest first: the foam pads' plane maps reach farthest, and a lighter family reads blocks
    # of them (``PlanContext.plane_maps``) instead of casting its own; the order changes no grasp.
    for name in sorted(names, key=lambda name: -family(name).planning_weight):
        members = by_family[name]
        out.update(zip(members, family(name).plan(ctx, [tools[i] for i in members])))
    ctx.plane_maps.clear()
    return out


def split_by_weight(weights: list[float]) -> tuple[list[int], list[int]]:
    """Indices of ``weights`` in two shares of about equal sum (heaviest first, each to the lighter
    share; ties keep the given order): (the share with the heaviest item, the other), each sorted."""
    shares, sums = ([], []), [0.0, 0.0]
    for i in sorted(range(len(weights)), key=lambda i: -weights[i]):
        side = 0 if sums[0] <= sums[1] else 1
        shares[side].append(i)
        sums[side] += weights[i]
    return sorted(shares[0]), sorted(shares[1])


def _verified(ctx, grasps: GraspSet, verify, options: PlanOptions, eps: float) -> GraspSet:
    """Cluster, re-test the representatives exactly, and let a failed one's cluster fall back to its
    next-best member (re-clustering without the failures), until every representative passes."""
    if not options.cluster:
        return grasps.take(np.flatnonzero(verify(ctx, grasps)))
    alive = np.arange(len(grasps))
    while True:
        subset = grasps.take(alive)
        chosen = cluster.dbscan_representatives(subset, options.normal_angle_deg, eps)
        representatives = subset.take(chosen)
        passed = verify(ctx, representatives)
        if passed.all():
            return representatives
        alive = np.delete(alive, chosen[~passed])


def plan(path, tools=None, spacing: float | None = None, options: PlanOptions | None = None,
         **load_options) -> PlanResult:
    """Plan grasps for a STEP file. ``tools``: a list of ToolSpec, a tool file/folder path, or None
    for the built-in catalogue. ``load_options`` go to ``load_part`` (density, material, unit...)."""
    tools = tool_list(tools)
    t0 = time.perf_counter()
    part = load_part(path, **load_options)
    load_time = time.perf_counter() - t0
    result = plan_part(part, tools, spacing=spacing, options=options)
    result.timings = {"load": load_time, **result.timings}
    return result


def prepare(tools: list[ToolSpec]) -> None:
    """Import and warm up what the stages after loading need for ``tools``: the mesh library and
    the parts of it that loading and resting poses use (by running them on a tetrahedron), the
    ray caster, the tools' planners, tool selection and the grasp document. A plan does this
    anyway; a caller that reads the part in another process does it first, meanwhile."""
    import trimesh

    from cadgrasp.export import thesis_json  # noqa: F401 - the grasp document, built after planning
    from cadgrasp.planning import selection  # noqa: F401

    tetrahedron = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
                                  [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], process=True, validate=False)
    # No ray is cast here: Embree's threads would then keep ``_evaluate``'s ``beside`` from forking.
    _ = tetrahedron.volume, tetrahedron.bounding_sphere, tetrahedron.convex_hull.volume
    try:
        import embreex.rtcore_scene  # noqa: F401
    except ImportError:  # pragma: no cover - the ray caster falls back to trimesh's own
        pass
    for name in sorted({tool.family for tool in tools}):
        family(name).prepare()


def plan_solids(path, tools=None, spacing: float | None = None, options: PlanOptions | None = None,
                **load_options) -> list[PlanResult]:
    """``plan`` for each solid of a STEP file as its own part (``load_solids``), in file order; each
    result's load time is its share of reading the file."""
    tools = tool_list(tools)
    t0 = time.perf_counter()
    parts = load_solids(path, **load_options)
    load_time = (time.perf_counter() - t0) / len(parts)
    results = []
    for part in parts:
        result = plan_part(part, tools, spacing=spacing, options=options)
        result.timings = {"load": load_time, **result.timings}
        results.append(result)
    return results


def tool_list(tools) -> list[ToolSpec]:
    """``tools`` as a list of ToolSpec: given so, or read from a tool file or folder, or the
    built-in catalogue for None."""
    if tools is None or isinstance(tools, (str, bytes)) or hasattr(tools, "__fspath__"):
        tools = load_tools(tools)
    return list(tools)


def plan_document(part_path, tools, spacing: float | None = None, options: PlanOptions | None = None,
                  **part_kwargs) -> tuple:
    """Plan one part and build its grasp file: ``(result, selection, document)``.

    The one definition of "what ``plan`` writes", shared by ``cadgrasp plan`` and the batch
    workers, so a batch file is byte-for-byte what ``plan`` would write (up to the export time).
    """
    return documented(plan(part_path, tools, spacing=spacing, options=options, **part_kwargs))


def solid_documents(part_path, tools, spacing: float | None = None, options: PlanOptions | None = None,
                    **part_kwargs) -> list:
    """``plan_document`` for each solid of a multi-solid file as its own part (``--per-solid``):
    ``[(name, result, selection, document)]`` in file order, ``name`` from ``file_names.solid_file_names``."""
    part_kwargs.pop("allow_assembly", None)  # each solid is a part of its own, never an assembly
    results = plan_solids(part_path, tools, spacing=spacing, options=options, **part_kwargs)
    names = solid_file_names([result.part.solid for result in results])
    return [(name, *documented(result)) for name, result in zip(names, results)]


def documented(result: PlanResult) -> tuple:
    """``(result, selection, document)``: the tool selection (overall and per resting pose) and the grasp file."""
    from cadgrasp.export import to_document
    from cadgrasp.planning.selection import select_tools

    selection = select_tools(result)
    pose_selections = [reach.select_in_pose(result, selection, entry) for entry in result.poses or []]
    return result, selection, to_document(result, selection=selection, pose_selections=pose_selections)

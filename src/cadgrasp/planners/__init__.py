"""The planners, one module per family: ``plan(ctx, tools) -> [GraspSet]`` (candidates, before
thinning). Each family (``cadgrasp.families``) says which planner, thinning rule and exact re-test
it uses; the pipeline asks the family."""

"""What every family's planner shares: its inputs (``base``: the part, samples, ray caster and
options) and the force, torque and payload checks (``loads``). Each planner lives in its family's
folder (``cadgrasp.families.<name>.planner``): ``plan(ctx, tools) -> [GraspSet]`` (candidates,
before thinning); the pipeline asks the family which planner, thinning rule and exact re-test it uses."""

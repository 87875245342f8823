"""Imported once by the service's fork server: every plan's child then starts with the planners
imported and their first-call set-up done (``pipeline.prepare`` for every family of the built-in
catalogue: the mesh library's lazy parts, the ray caster's module, tool selection, the grasp
document). It casts no ray and reads no file, so the fork server runs no native thread and its
forks are safe."""
from cadgrasp.planning import pipeline
from cadgrasp.tools import builtin_catalogue

pipeline.prepare(builtin_catalogue())

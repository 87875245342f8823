"""Child processes: crash isolation, time limits, forked helpers. Imports nothing of the domain."""

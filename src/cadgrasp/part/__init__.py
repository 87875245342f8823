"""The part: Part (mesh, mass, centre of mass, inertia, face ids) loaded from a STEP file, and its surface samples."""

"""Gallery of constrained and underactuated systems (issue 6), built on the public API."""

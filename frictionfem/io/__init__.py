"""Files, and nothing of the physics: run folders, atomic writers, VTK output, plots."""

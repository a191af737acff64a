"""The sheared 2D granular layer (DEM stick-slip): config, model, run, cli."""

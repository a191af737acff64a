"""Binary impacts of two grains (Schäfer, Dippel & Wolf 1996): config, model, run, cli."""

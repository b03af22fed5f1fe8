"""Learning teams and their parts: features, coordination graphs, constrained selection, trainers."""

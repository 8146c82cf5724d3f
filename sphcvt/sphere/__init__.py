"""The sphere: Voronoi diagram, cell moments, energy."""

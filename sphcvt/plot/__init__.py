"""Plots of spherical Voronoi diagrams (globes with pyvista, palettes with colour-science).

The heavy dependencies are imported inside the functions, so importing this package is cheap.
"""

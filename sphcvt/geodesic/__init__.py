"""Geodesic centroidal Voronoi tessellations and power diagrams from Hamilton-Jacobi equations
(Camilli & Festa 2023): a compiled semi-Lagrangian fast-marching eikonal solver on triangle
meshes, Hamiltonians, meshes of the paper's domains and manifolds, Algorithms 2-4."""

"""Geometry on plain arrays: surfaces, selectors, meshing, embedding, BVH, SDF, wrap."""

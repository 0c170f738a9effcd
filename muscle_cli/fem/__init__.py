"""The shared FEM core: numba kernels on plain arrays, assembly, integrators, linear solvers."""

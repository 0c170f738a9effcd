"""muscle_cli: simulation-ready FEM muscles from template meshes (Turchet, Romeo, Fryazinov).

Importing the package is cheap: numba, vtk and pyvista are imported only by the modules that
need them, so ``muscle --help`` starts fast.
"""

__version__ = "0.1.0"

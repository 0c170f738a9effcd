"""File formats and contracts: meshes (OBJ, VTU), constraints, activation, reports, atomic writes."""

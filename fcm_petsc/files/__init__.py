"""Files: the output layout (one schema for the writer and every reader), the parallel HDF5
writer and its sidecars, provenance, CSV rows."""

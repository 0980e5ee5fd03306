"""Controllers from FMUs (FMI 2.0 / 3.0 co-simulation, fmpy): the mapping and the
importer."""

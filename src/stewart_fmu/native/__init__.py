"""The plant as a native FMU: CasADi generated C and an FMI layer, no Python at run time."""

"""Layer 9: the application: run, the Dask runner, sweeps, studies, reproduce, CLI, bench."""

"""heli_control.campaigns: running a Monte Carlo campaign: its jobs on worker processes (this
process, a local process pool, Dask), the progress bar, and the run that writes the outputs."""

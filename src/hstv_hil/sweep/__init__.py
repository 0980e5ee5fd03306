"""Sweeps: thousands of closed-loop runs over vehicle, soil, speed and law on the dask
executor (``hstv-hil sweep``), their Parquet dataset, and their report."""

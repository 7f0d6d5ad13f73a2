"""Sweeps over object positions (cost maps), serial, batched or on Dask."""

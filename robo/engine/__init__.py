"""The compute engine: the formalism batched over families, run in resumable chunks on Dask, and cached."""

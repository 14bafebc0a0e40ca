"""Cross-validation and the paper's hyper-parameter search, local or on a Dask cluster."""

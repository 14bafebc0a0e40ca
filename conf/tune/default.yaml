backend: local
dask_address: ""

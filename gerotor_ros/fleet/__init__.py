"""Fleet replay: many bags on Dask distributed, one table across them (``gerotor fleet``)."""

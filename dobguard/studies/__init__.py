"""What-if studies on Dask: the study file and its runner, the analysis of the results and their
report.  Layer map: docs/development.md."""

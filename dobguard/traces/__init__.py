"""Recorded servo traces: reading them (any columns, units, CSV or Parquet, in chunks), replaying
them through the estimator and identifying the nominal model.  Layer map: docs/development.md."""

"""The two-FMU bench: scenarios, its wiring (one table), the FMPy master, the SSP and the
container FMU.  Layer map: docs/development.md."""

"""Single FMUs: building them (pythonfmu and native C, FMI 2.0 and 3.0), where they go, and
running them through FMPy.  Knows nothing of the bench.  Layer map: docs/development.md."""

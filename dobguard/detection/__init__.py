"""Detection on the bench's and the fast path's results: threshold calibration, the budget
calibration of detector 1, the detectors side by side, the fast path for long idle runs.
Layer map: docs/development.md."""

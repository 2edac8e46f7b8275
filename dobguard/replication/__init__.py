"""The paper replication, its figures, and the examples.  Layer map: docs/development.md."""

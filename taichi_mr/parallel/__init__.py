"""Runs over many processes (MPI): the ranks' world, rows routed between them, the
distributed free-space solve. See docs/parallel.md."""

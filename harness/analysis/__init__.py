"""Analysis: the report (figures, tables, writers), fidelity report, flight phases, statistics."""

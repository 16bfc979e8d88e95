"""nuPlan-format log databases (SQLite): the in-memory log model, writer, reader and scenario builder."""

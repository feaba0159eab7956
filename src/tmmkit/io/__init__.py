"""Readers and writers (tables, JSON, atomic output)."""

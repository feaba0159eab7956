"""GNSS + odometer fusion: pipeline, evaluation against a reference."""

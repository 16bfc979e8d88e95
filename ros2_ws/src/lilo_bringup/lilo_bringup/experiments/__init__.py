"""The paper's experiments as `lilo experiment NAME` (see cli.py)."""

"""Scene context tensors and motion descriptions; perception node."""

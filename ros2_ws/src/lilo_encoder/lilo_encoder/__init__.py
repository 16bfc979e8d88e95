"""Scene encoder (LSTM + polyline MLP + Transformer), prototype-loss training and evaluation; encoder node."""

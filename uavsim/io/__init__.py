"""The input/output layer, beside the engine: scenarios and their parameters,
results tables, atomic file writes, checkpoints and output folders."""

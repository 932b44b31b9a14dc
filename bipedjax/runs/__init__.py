"""A run on disk: its orbax checkpoints and `load_policy` (`checkpoint`), its metrics.jsonl and
TensorBoard log (`log`)."""

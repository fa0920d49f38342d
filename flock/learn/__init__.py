"""Learning: networks, losses, replay, checkpoints, the training drivers and one file per algorithm."""

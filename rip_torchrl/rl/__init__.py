"""The RL pipeline from TorchRL parts: networks, losses, collector, replay buffer, checkpoints."""

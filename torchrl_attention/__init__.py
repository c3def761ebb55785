"""TorchRL components that let a reinforcement-learning agent attend over its own past."""

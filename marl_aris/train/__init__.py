"""MO-PPO training: trainer, checkpoints."""

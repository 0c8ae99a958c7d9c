"""Training loops: `train()` (runner.py), PPO's on-policy runner and the off-policy one, checkpoints,
logging, interrupts and run directories."""

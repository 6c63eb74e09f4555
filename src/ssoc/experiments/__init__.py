"""Experiment tooling on top of the trainer: multi-seed sweeps, paper-style plots, the paper's experiments."""

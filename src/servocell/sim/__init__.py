"""Batched simulation of continuous and sampled-data loops."""

"""Tests of servocell.pipeline."""

"""Tests of servocell.scenarios."""

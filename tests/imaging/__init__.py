"""Tests of servocell.imaging."""

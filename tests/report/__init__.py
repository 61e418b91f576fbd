"""Tests of servocell.report."""

"""Tests of servocell.sweep."""

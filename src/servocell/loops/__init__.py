"""Closed loops of the paper's block diagrams, each a simulator block.

- :mod:`servocell.loops.joint`: the inner joint loop of Figure 10 (feedback
  linearization plus Youla joint controllers) on a true robot that may differ from
  the nominal model.
"""

"""Controllers: Youla parameterization, classical IBVS."""

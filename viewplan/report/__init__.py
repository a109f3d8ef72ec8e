"""Pictures and tables people look at: coverage renders, convergence plots, Table 1."""

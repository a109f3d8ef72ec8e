"""Learning which λ to use at each NBV step (section 4): SARSA, Watkins-Q (Alg. 2), TD (Alg. 3)."""

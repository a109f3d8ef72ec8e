"""gRPC service for viewplan: servicer, SQLite job store, worker processes, ``viewplan serve``."""

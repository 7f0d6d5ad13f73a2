"""The paper's experiments: task configs, simulated kinesthetic demonstrations, end-to-end runs."""

"""Evaluation: metrics of sampled interactions and of the interaction prior, comparison reports."""

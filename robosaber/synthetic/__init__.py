"""Synthetic data: judged recordings of scripted players and the embedded demo corpus."""

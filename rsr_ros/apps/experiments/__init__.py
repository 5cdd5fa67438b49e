"""Experiments of the paper (§V) beyond the service-robot loop."""

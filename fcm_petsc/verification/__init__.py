"""Oracles for the tests and the benchmark: exact solutions of the linearised model."""

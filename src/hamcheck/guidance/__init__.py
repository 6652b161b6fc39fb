"""Guidance strategies and the one-step Hamiltonian prediction energy of eq. 11-12."""

"""Campaigns: input space, search algorithms, results store, confirmation, minimisation, promotion, fidelity studies."""

"""The zoo's hyperparameters, package data: ``<algo>.yml`` keyed by env id, with a ``default`` entry."""

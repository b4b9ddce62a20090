"""Friction identification (Section II-C): the hanging-exo rig, chirp logs,
the fit and its checks."""

"""`cwstab sweep`: Monte Carlo ensembles over the identified uncertainty, noise and turbulence (docs/sweep.md)."""

"""Controllers of the platform: PID in joint space and NMPC (docs/contract.md section 5)."""

"""Controllers of the platform: PID in joint space and NMPC (SPEC.md section 5)."""

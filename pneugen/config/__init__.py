"""Model-file tables and what is derived from them alone (no other pneugen imports)."""

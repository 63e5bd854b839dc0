"""scc/sil."""

"""Episode review: rerun recordings and videos."""

"""Reduced-order (LIP + ballistic) push-recovery experiments of dissertation section 3.5."""

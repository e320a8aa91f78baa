"""Pictures: ``figures`` (distance matrices, fields on shapes) and ``camera`` (a fixed view)."""

"""detservo.export (see DESIGN.md)."""

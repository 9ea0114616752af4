"""detservo.geometry (see DESIGN.md)."""

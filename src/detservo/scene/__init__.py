"""detservo.scene (see DESIGN.md)."""

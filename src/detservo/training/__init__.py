"""detservo.training (see DESIGN.md)."""

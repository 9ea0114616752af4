"""detservo.evaluation (see DESIGN.md)."""

"""detservo.augment (see DESIGN.md)."""

"""detservo.servo (see DESIGN.md)."""

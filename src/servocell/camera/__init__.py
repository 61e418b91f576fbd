"""Camera models (placeholder: filled in by the camera module)."""

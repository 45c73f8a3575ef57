"""What a person sees of the rig: the scene's geometry and its marker messages (pure)."""

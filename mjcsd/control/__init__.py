"""Controllers: plant-agnostic numerical code; nothing here imports MuJoCo."""

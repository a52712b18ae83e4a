"""Studies: the glue from a plant, a controller and a task to the paper's experiments."""

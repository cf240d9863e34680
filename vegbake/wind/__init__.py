"""Wind data: weights, branch frames, leaf binding, noise, and the numpy animation oracle."""

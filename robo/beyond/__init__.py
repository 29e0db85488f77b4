"""Research past the paper: predictors of a good training world, extension by similarity, learning from experience."""

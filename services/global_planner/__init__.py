"""Global path planning: traditional A*, the paper's improved key-point A*, Theta*."""

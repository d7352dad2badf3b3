"""Local planning: the Dynamic Window Approach of the paper's Section 3."""

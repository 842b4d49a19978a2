"""Small numerical kernels shared by the blocks: linear algebra, rotations, constants."""

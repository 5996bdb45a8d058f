"""lsdp-studio: sparse, ranked movement primitives from teach-in demonstrations."""

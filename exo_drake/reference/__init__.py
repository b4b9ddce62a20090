"""Floor 4: the oracles the tests hold the compiled kernels to (Drake's own
plants for the planar recursion, the QP rebuilt every tick, the contact
pass over ContactResults); no controller or station imports them."""
